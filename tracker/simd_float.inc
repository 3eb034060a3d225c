// 8-lane float helpers (GCC/Clang vector extensions) shared by the renderer's
// visibility march (render_integrate.inc) and the energy's march
// (energy_march.inc). Included inside each ISA's namespace: every build gets
// its own copy, compiled for its target; no include guard on purpose.
//
// 8-lane float arithmetic for the per-node loop (GCC/Clang vector
// extensions). Every lane does the same operations in the same order, so
// results do not depend on thread count or on which pixel a ray belongs to.
using v8f = float __attribute__((vector_size(32)));
using v8i = std::int32_t __attribute__((vector_size(32)));

template <class VF>
[[gnu::always_inline]] inline VF splat_n(float x) {
  VF v{};
  for (std::size_t i = 0; i < sizeof(VF) / sizeof(float); ++i) v[i] = x;
  return v;
}
[[gnu::always_inline]] inline v8f splat(float x) { return splat_n<v8f>(x); }
template <class VF, class VI>
[[gnu::always_inline]] inline VF select(VI mask, VF a, VF b) {
  VI ia, ib;
  std::memcpy(&ia, &a, sizeof ia);
  std::memcpy(&ib, &b, sizeof ib);
  const VI r = (mask & ia) | (~mask & ib);
  VF out;
  std::memcpy(&out, &r, sizeof out);
  return out;
}
/// Σ of the 8 lanes in the order ((x0 + x4) + (x1 + x5)) + ((x2 + x6) + (x3 + x7)).
[[gnu::always_inline]] inline float hsum(v8f x) {
  const float a = x[0] + x[4], b = x[1] + x[5], c = x[2] + x[6], d = x[3] + x[7];
  return (a + b) + (c + d);
}

/// exp(x) for x ≤ 0 (clamped below at −87, where it is < 1.7e-38): Cephes
/// expf, range reduction x = n ln 2 + r, |r| ≤ ln2/2, degree-5 polynomial;
/// relative error ≈ 1e-7 (float rounding dominates). Lane-wise, for 8 or 16 lanes.
template <class VF, class VI>
[[gnu::always_inline]] inline VF exp_nonpositive(VF x) {
  const auto c = [](float v) { return splat_n<VF>(v); };
  x = select<VF, VI>(x < c(-87.0f), c(-87.0f), x);
  const VF fx = x * c(1.44269504088896341f);
  // Round to nearest by the 1.5·2^23 trick (no -ffast-math here, so it is kept).
  const VF fn = (fx + c(12582912.0f)) - c(12582912.0f);
  const VF r = (x - fn * c(0.693359375f)) - fn * c(-2.12194440e-4f);
  VF p = c(1.9875691500e-4f);
  p = p * r + c(1.3981999507e-3f);
  p = p * r + c(8.3334519073e-3f);
  p = p * r + c(4.1665795894e-2f);
  p = p * r + c(1.6666665459e-1f);
  p = p * r + c(5.0000001201e-1f);
  const VF y = p * (r * r) + r + c(1.0f);
  const VI n = __builtin_convertvector(fn, VI);
  const VI bits = (n + 127) << 23;
  VF scale;
  std::memcpy(&scale, &bits, sizeof scale);
  return y * scale;
}

/// erf(u) by Abramowitz–Stegun 7.1.26 (|error| ≤ 1.5e-7) from e = exp(−u²).
template <class VF, class VI>
[[gnu::always_inline]] inline VF erf_from_exp(VF u, VF e) {
  const auto c = [](float v) { return splat_n<VF>(v); };
  VI ui;
  std::memcpy(&ui, &u, sizeof ui);
  const VI sign = ui & static_cast<std::int32_t>(0x80000000u);
  const VI abs_bits = ui & 0x7fffffff;
  VF au;
  std::memcpy(&au, &abs_bits, sizeof au);
  const VF t = c(1.0f) / (c(1.0f) + c(0.3275911f) * au);
  const VF poly =
      t * (c(0.254829592f) + t * (c(-0.284496736f) + t * (c(1.421413741f) + t * (c(-1.453152027f) + t * c(1.061405429f)))));
  const VF y = c(1.0f) - poly * e;
  VI yi;
  std::memcpy(&yi, &y, sizeof yi);
  yi ^= sign;
  VF out;
  std::memcpy(&out, &yi, sizeof out);
  return out;
}

