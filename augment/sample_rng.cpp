#include "augment/sample_rng.h"

#include <cmath>

namespace egocap::augment {

uint64_t mix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

uint64_t hash_string(std::string_view s) {
  uint64_t h = 0xcbf29ce484222325ull;
  for (unsigned char c : s) {
    h ^= c;
    h *= 0x100000001b3ull;
  }
  return h;
}

uint64_t sample_seed(uint64_t job_seed, uint64_t sample_key) {
  return mix64(mix64(job_seed) ^ (sample_key * 0x9e3779b97f4a7c15ull + 0x632be59bd9b4e019ull));
}

double SampleRng::log_uniform(double lo, double hi) {
  return std::exp(uniform(std::log(lo), std::log(hi)));
}

uint64_t SampleRng::below(uint64_t n) {
  // Lemire-free simple rejection: discard the top partial bucket.
  const uint64_t limit = UINT64_MAX - (UINT64_MAX % n);
  uint64_t x;
  do {
    x = engine_();
  } while (x >= limit);
  return x % n;
}

}  // namespace egocap::augment
