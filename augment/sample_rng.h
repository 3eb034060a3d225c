#pragma once
// Random numbers of one augmented sample. Every random choice of a sample is
// drawn from a generator seeded by (job seed, sample key) only, so a sample can
// be drawn again — and re-rendered bit for bit — from its stored row.
//
// Engine: std::mt19937_64 (its output sequence is fixed by the C++ standard).
// The distributions are written here, not taken from <random>, because the
// standard leaves std::uniform_real_distribution & co. implementation-defined:
// the same seed must give the same sample with any standard library.

#include <cstdint>
#include <random>
#include <string_view>

namespace egocap::augment {

/// SplitMix64 finaliser: a bijective 64-bit mix (Steele et al. 2014).
uint64_t mix64(uint64_t x);
/// FNV-1a 64 of a string (stable across platforms), for textual sample keys.
uint64_t hash_string(std::string_view s);
/// Seed of one sample from the job seed and the sample's stable key.
uint64_t sample_seed(uint64_t job_seed, uint64_t sample_key);

class SampleRng {
 public:
  explicit SampleRng(uint64_t seed) : engine_(seed) {}

  uint64_t next_u64() { return engine_(); }
  /// Uniform in [0, 1) with 53 random bits.
  double uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
  /// Uniform in [lo, hi).
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  /// log-uniform in [lo, hi) (lo, hi > 0): log x uniform.
  double log_uniform(double lo, double hi);
  bool bernoulli(double p) { return uniform() < p; }
  /// Uniform integer in [0, n) (n > 0), unbiased (rejection).
  uint64_t below(uint64_t n);

 private:
  std::mt19937_64 engine_;
};

}  // namespace egocap::augment
