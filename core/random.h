#pragma once
// Deterministic random numbers, for every room (DESIGN.md: every random choice
// takes its seed from the job's seed and the id of what it draws for, so one
// frame, camera or sample can be drawn again — and re-rendered bit for bit —
// without replaying the others).
//
// Seeds:
//   stream_seed(seed, purpose, a, b)  a named stream: synth's choices, e.g.
//                                     ("image-noise", frame, camera)
//   sample_seed(job_seed, key)        one augmented sample (key: fnv1a64 of the
//                                     sample's stable name), stored in its row
// Engines: SplitMix64 (Steele et al. 2014) for named streams; std::mt19937_64
// (its output sequence is fixed by the C++ standard) for augmented samples.
// Both rules and engines are kept because the bytes of every existing synth
// session and sample depend on them.
// Distributions are written here once, not taken from <random>: the standard
// leaves std::uniform_real_distribution, std::normal_distribution & co.
// implementation-defined, and the same seed must give the same files with
// any standard library.

#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <string_view>

namespace egocap {

/// SplitMix64's state increment (2^64 / the golden ratio, odd).
inline constexpr uint64_t kSplitMix64Gamma = 0x9e3779b97f4a7c15ull;

/// SplitMix64's finaliser: a bijective 64-bit mix (also a hash of a 64-bit key).
constexpr uint64_t mix64(uint64_t x) {
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

/// SplitMix64's output function of one state: the state stepped once, mixed.
constexpr uint64_t splitmix64(uint64_t x) { return mix64(x + kSplitMix64Gamma); }

/// The n-th output (from 0) of SplitMix64(seed) without stepping through the
/// first n: counter-based draws that any thread can take in any order.
constexpr uint64_t splitmix64_at(uint64_t seed, uint64_t n) { return splitmix64(seed + n * kSplitMix64Gamma); }

/// FNV-1a 64 of a string (stable across platforms), for textual keys.
constexpr uint64_t fnv1a64(std::string_view s) {
  uint64_t h = 0xcbf29ce484222325ull;
  for (const char c : s) {
    h ^= static_cast<unsigned char>(c);
    h *= 0x100000001b3ull;
  }
  return h;
}

/// A double in [0, 1) from the top 53 bits of 64 random bits.
constexpr double unit_interval(uint64_t bits) { return static_cast<double>(bits >> 11) * 0x1.0p-53; }

/// The SplitMix64 generator (a UniformRandomBitGenerator).
class SplitMix64 {
 public:
  using result_type = uint64_t;
  explicit SplitMix64(uint64_t state) : state_(state) {}
  static constexpr result_type min() { return 0; }
  static constexpr result_type max() { return std::numeric_limits<uint64_t>::max(); }
  result_type operator()() {
    const uint64_t z = splitmix64(state_);
    state_ += kSplitMix64Gamma;
    return z;
  }

 private:
  uint64_t state_;
};

/// The distributions every room draws from, over a 64-bit engine.
template <typename Engine>
class RandomStream {
 public:
  explicit RandomStream(uint64_t seed) : engine_(seed) {}

  /// Next 64 random bits.
  uint64_t next_u64() { return engine_(); }
  /// Uniform in [0, 1) with 53 random bits.
  double uniform() { return unit_interval(engine_()); }
  /// Uniform in [lo, hi).
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  /// Log-uniform in [lo, hi) (lo, hi > 0): log x uniform.
  double log_uniform(double lo, double hi) { return std::exp(uniform(std::log(lo), std::log(hi))); }
  bool bernoulli(double p) { return uniform() < p; }
  /// Uniform integer in [0, n) (n > 0), unbiased: the top partial bucket is rejected.
  uint64_t below(uint64_t n) {
    const uint64_t limit = UINT64_MAX - (UINT64_MAX % n);
    uint64_t x;
    do {
      x = engine_();
    } while (x >= limit);
    return x % n;
  }
  /// Standard normal (Box–Muller, one value per call: two draws).
  double normal() {
    const double u1 = 1.0 - uniform();  // (0, 1]: the logarithm is finite
    const double u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * 3.14159265358979323846 * u2);
  }
  /// Normal with mean and standard deviation.
  double normal(double mean, double sigma) { return mean + sigma * normal(); }

 private:
  Engine engine_;
};

/// A named stream (synth): SplitMix64 seeded by stream_seed.
using Random = RandomStream<SplitMix64>;
/// One augmented sample's generator: mt19937_64 seeded by sample_seed.
using SampleRng = RandomStream<std::mt19937_64>;

/// Seed of the stream (seed, purpose, a, b): a well-mixed 64-bit value.
constexpr uint64_t stream_seed(uint64_t seed, std::string_view purpose, uint64_t a = 0, uint64_t b = 0) {
  uint64_t s = splitmix64(seed ^ fnv1a64(purpose));
  s = splitmix64(s ^ (a * 0xD1B54A32D192ED03ull));
  s = splitmix64(s ^ (b * 0x8CB92BA72F3D8DD7ull));
  return s;
}
inline Random stream(uint64_t seed, std::string_view purpose, uint64_t a = 0, uint64_t b = 0) {
  return Random(stream_seed(seed, purpose, a, b));
}

/// Seed of one augmented sample from the job seed and the sample's stable key.
constexpr uint64_t sample_seed(uint64_t job_seed, uint64_t sample_key) {
  return splitmix64(splitmix64(job_seed) ^ (sample_key * 0x9e3779b97f4a7c15ull + 0x632be59bd9b4e019ull));
}

}  // namespace egocap
