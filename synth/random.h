#pragma once
// Deterministic random numbers for the software studio.
//
// Every random choice of `egocap synth` is drawn from a stream named by
// (job seed, purpose, indices), e.g. stream(seed, "image-noise", frame, camera),
// so one frame or one camera can be regenerated bit for bit without replaying
// the others. The generator is SplitMix64 and the distributions are written
// here (not std::normal_distribution, whose output differs between standard
// libraries), so the same seed gives the same files on every platform.

#include <cstdint>
#include <string_view>

namespace egocap::synth {

class Random {
 public:
  explicit Random(uint64_t state) : state_(state) {}

  /// Next 64 random bits (SplitMix64).
  uint64_t next_u64() {
    uint64_t z = (state_ += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
  }
  /// Uniform in [0, 1).
  double uniform() { return static_cast<double>(next_u64() >> 11) * 0x1.0p-53; }
  /// Uniform in [lo, hi).
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  /// Standard normal (Box–Muller, one value per call).
  double normal();
  /// Normal with mean and standard deviation.
  double normal(double mean, double sigma) { return mean + sigma * normal(); }

 private:
  uint64_t state_;
};

/// FNV-1a hash of a purpose name.
uint64_t hash_name(std::string_view name);
/// Seed of the stream (seed, purpose, a, b): a well-mixed 64-bit value.
uint64_t stream_seed(uint64_t seed, std::string_view purpose, uint64_t a = 0, uint64_t b = 0);
inline Random stream(uint64_t seed, std::string_view purpose, uint64_t a = 0, uint64_t b = 0) {
  return Random(stream_seed(seed, purpose, a, b));
}

}  // namespace egocap::synth
