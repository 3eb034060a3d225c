#include "synth/random.h"

#include <cmath>

namespace egocap::synth {

double Random::normal() {
  // u1 in (0, 1] so the logarithm is finite.
  const double u1 = 1.0 - uniform();
  const double u2 = uniform();
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * 3.14159265358979323846 * u2);
}

uint64_t hash_name(std::string_view name) {
  uint64_t h = 0xcbf29ce484222325ULL;
  for (const char c : name) {
    h ^= static_cast<unsigned char>(c);
    h *= 0x100000001b3ULL;
  }
  return h;
}

uint64_t stream_seed(uint64_t seed, std::string_view purpose, uint64_t a, uint64_t b) {
  Random mix(seed ^ hash_name(purpose));
  uint64_t s = mix.next_u64();
  s = Random(s ^ (a * 0xD1B54A32D192ED03ULL)).next_u64();
  s = Random(s ^ (b * 0x8CB92BA72F3D8DD7ULL)).next_u64();
  return s;
}

}  // namespace egocap::synth
