#pragma once
// Transmittance of the Gaussian body along a segment, exactly: the closed
// form of render.h,
//   τ = Σ_i c̄_i σ_i √(π/2) [erf((L − μ̄_i)/(√2 σ_i)) + erf(μ̄_i/(√2 σ_i))],
//   c̄_i = c_i exp(−d_i² / 2σ_i²),  T = exp(−τ),
// for the segment origin + s·n, s ∈ [0, L] (n unit, μ̄_i the centre's position
// along it, d_i its distance from the ray), in double with std::erf.
//
// One function for every room that asks "how much of the body lies between
// these two points": synth's truth (the body in front of the board in the
// static views, label visibility), annotate's occlusion (camera → label) and
// the tracker's tests of its float march (render.cpp evaluates the same
// formula per quadrature node in float; see render.h). Truth and annotation
// therefore agree by construction.
//
// Culling: a Gaussian is skipped when the ray passes farther than
// cull_sigmas·σ from its centre, or when the segment ends more than
// cull_sigmas·σ before it or starts more than cull_sigmas·σ after it; what it
// would add there is below c σ √(2π) exp(−cull_sigmas²/2) (3.4e-4 · c σ at 4σ).

#include <cmath>

#include "core/geometry.h"
#include "tracker/gauss_legendre.h"

namespace egocap::tracker {

/// Optical depth (dimensionless) of one isotropic Gaussian — centre (metres,
/// the segment's frame), σ (metres), density c (per metre) — along
/// origin + s·unit_direction, s ∈ [0, length_m]. 0 where it is culled (see top).
inline double gaussian_segment_optical_depth(const Vec3& centre, double sigma_m, double density_per_m,
                                             const Vec3& origin, const Vec3& unit_direction, double length_m,
                                             double cull_sigmas) {
  const Vec3 d = centre - origin;
  const double mu_bar = d.dot(unit_direction);
  const double perp2 = d.squaredNorm() - mu_bar * mu_bar;
  const double cull = cull_sigmas * sigma_m;
  if (perp2 > cull * cull) return 0;
  if (mu_bar < -cull || mu_bar > length_m + cull) return 0;
  const double peak = density_per_m * std::exp(-perp2 / (2 * sigma_m * sigma_m));
  const double k = kInvSqrt2 / sigma_m;
  return peak * sigma_m * kSqrtHalfPi * (std::erf((length_m - mu_bar) * k) + std::erf(mu_bar * k));
}

/// Optical depth of a set of Gaussians along origin + s·unit_direction,
/// s ∈ [0, length_m] (the Gaussians' frame, metres). `gaussians` is any range
/// of elements with centre_in_world, sigma_m and density_per_m
/// (tracker::PosedGaussian, annotate's OcclusionGaussian); `skip(g)` leaves
/// one out (a label's own segments).
/// One Gaussian's terms along a ray origin + s·n (n unit), for the marches of
/// the renderer and the energy, which integrate T along the ray: with b its
/// centre's position along the ray, d² its squared distance from it, and
/// k = 1/(√2 σ), the optical depth from the origin to s is
///   τ(s) = a [erf((s − b) k) + e0],  a = peak σ √(π/2),  peak = c exp(−d² / 2σ²),  e0 = erf(b k):
/// the segment formula above with L = s. `inv_2s2` = 1/(2σ²) and `k` come
/// precomputed per Gaussian (the callers' hot loops). e0 = 1 where b k > 4
/// (erf(4) = 1 − 1.5e-8): Gaussians in front of the origin skip the libm call.
struct RayGaussianTerms {
  double peak = 0, a = 0, e0 = 0;
};
inline RayGaussianTerms ray_gaussian_terms(double b, double d2, double sigma_m, double k, double inv_2s2,
                                           double density_per_m) {
  RayGaussianTerms t;
  t.peak = density_per_m * std::exp(-d2 * inv_2s2);
  t.a = t.peak * sigma_m * kSqrtHalfPi;
  const double bk = b * k;
  t.e0 = bk > 4.0 ? 1.0 : std::erf(bk);
  return t;
}

template <typename Range, typename Skip>
double segment_optical_depth(const Range& gaussians, const Vec3& origin, const Vec3& unit_direction, double length_m,
                             double cull_sigmas, Skip&& skip) {
  double depth = 0;
  for (const auto& g : gaussians) {
    if (skip(g)) continue;
    depth += gaussian_segment_optical_depth(g.centre_in_world, g.sigma_m, g.density_per_m, origin, unit_direction,
                                            length_m, cull_sigmas);
  }
  return depth;
}

}  // namespace egocap::tracker
