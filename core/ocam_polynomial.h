#pragma once
// The OCamCalib model's polynomial maths, written once for every room (the
// model itself, its calibration, synth's lenses, Ceres residuals).
//
// Native frame (OCamCalib's, core/camera.h): x along image rows, y along
// columns, z < 0 in front of the lens. A ray with horizontal norm
// n = |(x, y)| and height z has elevation θ = atan2(z, n) (−π/2 on the forward
// axis); the angle from the optical axis is θ + π/2.
//   pol     cam2world, ascending in the pixel radius ρ: z'(ρ) = Σ a_i ρ^i (a1 = 0)
//   invpol  world2cam, ascending in θ: ρ(θ) = Σ b_i θ^i
// Radii are pixels, angles radians.

#include <cmath>
#include <optional>
#include <vector>

#include "core/camera.h"
#include "core/geometry.h"

namespace egocap {

/// An ascending polynomial Σ c_i x^i and, when asked, its derivative, by
/// Horner's rule. Templated on the scalar so Ceres' autodiff Jets and doubles
/// share one formula.
template <typename T>
T horner(const T* ascending, int n, const T& x, T* derivative = nullptr) {
  T value = T(0), slope = T(0);
  for (int i = n - 1; i >= 0; --i) {
    if (derivative) slope = slope * x + value;
    value = value * x + ascending[i];
  }
  if (derivative) *derivative = slope;
  return value;
}

inline double horner(const std::vector<double>& ascending, double x, double* derivative = nullptr) {
  return horner(ascending.data(), static_cast<int>(ascending.size()), x, derivative);
}

/// Elevation θ (radians) of the ray that the direct polynomial gives at pixel
/// radius ρ: atan2(pol(ρ), ρ).
inline double pol_elevation_rad(const std::vector<double>& pol, double rho_px) {
  return std::atan2(horner(pol, rho_px), rho_px);
}

/// OCamCalib's native axes ↔ OpenCV's camera frame: (x_oc, y_oc, z_oc) = (Y, X, −Z).
/// The same swap both ways.
inline Vec3 native_from_opencv(const Vec3& p) { return {p.y(), p.x(), -p.z()}; }
inline Vec3 opencv_from_native(const Vec3& q) { return {q.y(), q.x(), -q.z()}; }
/// The swap as a matrix (its own inverse), for Jacobians and rotations.
const Mat3& native_opencv_swap();

/// Pixel radius ρ > 0 of a native ray with horizontal norm n > 0 and height z:
/// the root of h(ρ) = pol(ρ)·n − z·ρ, the first sign change from
/// h(0) = a0·n < 0, refined by safeguarded Newton from rho_guess. False where
/// no root exists below rho_limit_px or where the elevation does not increase
/// at the root (h' ≤ 0).
bool pol_radius_of_ray(const std::vector<double>& pol, double n, double z, double rho_guess_px, double rho_limit_px,
                       double* rho_px);

/// Native (row, col) of a native-frame point q through the direct polynomial
/// (pol_radius_of_ray from rho_guess_px); the forward axis maps to the centre.
bool project_native_direct(const OCamCamera& cam, const Vec3& q, double rho_guess_px, double rho_limit_px,
                           Vec2* rowcol);

/// findinvpoly.m fits invpol on elevations θ ∈ [−π/2, 1.2] (radians): the
/// toolbox's bound on every valid field of view.
inline constexpr double kToolboxMaxElevationRad = 1.2;

/// Where root searches stop: 4 × the image diagonal (pixels).
inline double ocam_rho_limit_px(int width, int height) { return 4.0 * std::hypot(width, height); }

/// Exact projection through the direct polynomial (no inverse polynomial):
/// solves pol(ρ)·n = z·ρ on the increasing branch; OpenCV pixels (u, v).
/// nullopt where no root exists. For synthetic ground truth, the calibration
/// itself and checks of a fitted invpol.
std::optional<Vec2> project_direct(const OCamCamera& cam, const Vec3& p_in_cam);

/// Largest angle from the optical axis (radians) up to which the direct
/// polynomial's elevation increases with ρ (ρ searched up to rho_limit_px in
/// steps of 0.25 px), capped at the toolbox's θ ≤ 1.2 rad (findinvpoly.m).
double pol_monotone_max_angle_rad(const OCamCamera& cam, double rho_limit_px);

/// Fits cam.invpol to the direct polynomial on elevations θ ∈ [−π/2, max_angle − π/2]
/// as findinvpoly.m does (the degree grows until the max error ≤ max_error_px)
/// and sets cam.max_angle_rad = max_angle_rad. Returns the measured max error
/// (pixels). Throws JobError when the direct polynomial is not one-to-one on
/// that range or no degree up to max_degree reaches the tolerance.
double fit_inverse_polynomial(OCamCamera& cam, double max_angle_rad, double max_error_px = 0.01,
                              int max_degree = 30);

/// Largest |invpol(θ) − ρ_pol(θ)| (pixels) over elevations θ ∈ [−π/2, max_angle − π/2]
/// in 2000 steps, ρ_pol the exact radius of the direct polynomial
/// (pol_radius_of_ray): how well the two polynomials of a model agree.
/// +∞ where the direct polynomial has no radius for some θ of the range.
double inverse_polynomial_error_px(const OCamCamera& cam, double max_angle_rad);

}  // namespace egocap
