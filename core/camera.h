#pragma once
// Camera models shared by every stage.
//
// Conventions (the whole workbench):
//   camera frame  OpenCV's: x right, y down, z forward; metres.
//   pixels        OpenCV's: u = column (right), v = row (down); the centre of
//                 the top-left pixel is (0, 0).
//
// Two models, as a closed set (std::variant) rather than a class hierarchy:
//
// PinholeCamera — OpenCV's pinhole with Brown–Conrady + rational distortion,
//   coefficients (k1 k2 p1 p2 k3 k4 k5 k6), exactly cv::projectPoints:
//     x = X/Z, y = Y/Z, r2 = x²+y²
//     radial = (1 + k1 r2 + k2 r2² + k3 r2³) / (1 + k4 r2 + k5 r2² + k6 r2³)
//     x' = x·radial + 2 p1 x y + p2 (r2 + 2x²)
//     y' = y·radial + p1 (r2 + 2y²) + 2 p2 x y
//     u = fx x' + cx,  v = fy y' + cy
//   Projectable: Z > 0.
//
// OCamCamera — Scaramuzza's omnidirectional model as OCamCalib stores it
//   (calib_results.txt). Parameters are kept native so files load and save
//   unchanged; OCamCalib's own frame (x along rows, y along columns, z < 0 in
//   front of the lens) is mapped to the OpenCV frame in exactly one place,
//   camera.cpp, as X = y_oc, Y = x_oc, Z = -z_oc and (u, v) = (col, row).
//   cam2world  (pixel -> ray):  with (r, c) = (v, u),
//     x' = [(r - xc) - d (c - yc)] / (c_aff - d e)
//     y' = [-e (r - xc) + c_aff (c - yc)] / (c_aff - d e)
//     z' = pol(ρ), ρ = |(x', y')|, pol ascending (a0, a1 = 0, a2, ...)
//   world2cam  (point -> pixel):
//     θ = atan(z_oc / |(x_oc, y_oc)|)  (−π/2 on the forward axis)
//     ρ = invpol(θ) (ascending), x = x_oc ρ/n, y = y_oc ρ/n
//     row = c_aff x + d y + xc,  col = e x + y + yc
//   Valid field of view: the inverse polynomial is only meaningful where it was
//   fitted. `max_angle_rad` (angle from the optical axis) bounds it; beyond it,
//   projection reports "not visible" instead of extrapolating (which can put
//   points behind the lens inside the image). derive_valid_fov() computes the
//   bound from the polynomials when a file does not carry it.
//   Image circle: the polynomials say nothing about where the lens stops
//   gathering light (a calib_results.txt has no field of view, and the range
//   derived from its polynomials is often wider than the lens). `image_circle`,
//   when known (measured in the lens's frames: core/image_circle.h), is the
//   disc of the sensor the lens lights; project()/unproject() do not use it —
//   they are the model's maths — but whoever decides whether a point is seen
//   does (in_image_circle below; annotate's visibility).
//
// Projectable points: finite, not the camera centre (0, 0, 0) — it has no
// direction — and inside the model's domain (above). Anything else gives
// nullopt, never a pixel.

#include <array>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include <Eigen/Core>

#include "core/geometry.h"

namespace egocap {

using Mat23 = Eigen::Matrix<double, 2, 3>;

/// A fisheye lens's image circle: the disc of the sensor its light reaches
/// (outside it a frame is black). OpenCV pixels; the rim is where lit pixels
/// meet dark ones (between pixel centres).
struct ImageCircle {
  Vec2 centre_px = Vec2::Zero();  ///< (u, v)
  double radius_px = 0;
  bool contains(const Vec2& uv) const { return (uv - centre_px).squaredNorm() <= radius_px * radius_px; }
};

struct PinholeCamera {
  int width = 0;   ///< pixels
  int height = 0;  ///< pixels
  double fx = 0, fy = 0, cx = 0, cy = 0;  ///< pixels
  /// k1 k2 p1 p2 k3 k4 k5 k6 (OpenCV order); unused trailing entries are 0.
  std::array<double, 8> distortion{};

  /// Pixel of a camera-frame point; nullopt when Z <= 0. `jacobian` (d(u,v)/d(X,Y,Z))
  /// is filled only when given.
  std::optional<Vec2> project(const Vec3& p_in_cam, Mat23* jacobian = nullptr) const;
  /// Unit ray through a pixel (undistorted by Newton iterations); nullopt when
  /// the undistortion does not converge (pixel far outside the model's domain).
  std::optional<Vec3> unproject(const Vec2& uv) const;
  /// Normalised, distorted image coordinates -> (x', y'). Exposed for tests.
  Vec2 distort(const Vec2& xy, Eigen::Matrix2d* jacobian = nullptr) const;
};

/// PinholeCamera's distortion (the formula at the top of this file) on any
/// scalar: double, or ceres::Jet for autodiff (the coefficients too, where a
/// calibration estimates them), so that Ceres residuals and
/// PinholeCamera share one formula. Normalised (x, y) -> distorted (x', y');
/// `radial_terms`, when given, receives r², the radial factor's numerator and
/// its denominator (for Jacobians).
template <typename T, typename C>
void pinhole_distort(const std::array<C, 8>& distortion, const T& x, const T& y, T* xd, T* yd,
                     T* radial_terms = nullptr) {
  const auto& [k1, k2, p1, p2, k3, k4, k5, k6] = distortion;
  const T r2 = x * x + y * y;
  const T a = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
  const T b = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6));
  const T radial = a / b;
  *xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
  *yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
  if (radial_terms) {
    radial_terms[0] = r2;
    radial_terms[1] = a;
    radial_terms[2] = b;
  }
}

/// PinholeCamera::project on any scalar (see pinhole_distort). Writes (u, v)
/// and returns true for Z > 0; false otherwise (nothing written).
template <typename T>
bool project_pinhole(const PinholeCamera& cam, const T p_in_cam[3], T uv[2]) {
  if (!(p_in_cam[2] > T(0))) return false;
  const T inv_z = 1.0 / p_in_cam[2];
  T xd, yd;
  pinhole_distort(cam.distortion, T(p_in_cam[0] * inv_z), T(p_in_cam[1] * inv_z), &xd, &yd);
  uv[0] = cam.fx * xd + cam.cx;
  uv[1] = cam.fy * yd + cam.cy;
  return true;
}

/// How OCamCamera::derive_valid_fov found the valid field of view: what it
/// compared, and where and why it stopped.
struct ValidFovDerivation {
  double max_angle_rad = 0;          ///< the result (angle from the optical axis)
  double half_diagonal_px = 0;       ///< ρ walked up to this
  double tolerance_px = 0;           ///< the fixed part of the allowed disagreement
  double rounding_at_axis_px = 0;    ///< the coefficient-rounding part on the axis (θ = −π/2)
  double stop_rho_px = 0;            ///< first ρ that failed a condition (or the half-diagonal)
  double stop_angle_rad = 0;         ///< its angle from the axis (NaN when the direct mapping has none)
  std::string stop_reason;           ///< which condition failed there
  double max_disagreement_px = 0;    ///< largest |invpol(θ(ρ)) − ρ| inside the valid range …
  double max_disagreement_angle_rad = 0;  ///< … and its angle from the axis
  /// One sentence: what was compared, over which range, and where it stopped.
  std::string describe() const;
};

struct OCamCamera {
  int width = 0;   ///< pixels (columns)
  int height = 0;  ///< pixels (rows)
  std::vector<double> pol;     ///< cam2world polynomial a0..aN, ascending (a1 = 0)
  std::vector<double> invpol;  ///< world2cam polynomial in θ, ascending
  double xc = 0;  ///< distortion centre, row (0-based)
  double yc = 0;  ///< distortion centre, column (0-based)
  double c = 1, d = 0, e = 0;  ///< affine parameters (sensor misalignment)
  /// Largest angle from the optical axis (radians) on which invpol is valid.
  double max_angle_rad = 0;
  /// The lens's image circle when it has been measured (or stated); empty: unknown.
  std::optional<ImageCircle> image_circle;

  std::optional<Vec2> project(const Vec3& p_in_cam, Mat23* jacobian = nullptr) const;
  std::optional<Vec3> unproject(const Vec2& uv) const;

  /// Radius ρ (pixels, before the affine map) of the valid field of view's edge.
  double max_rho_px() const;
  /// Computes max_angle_rad from pol/invpol and returns how it was found. The
  /// range is the one the toolbox fitted invpol on (findinvpoly.m: elevations
  /// θ ≤ 1.2 rad wherever pol has one root ρ inside the image's half-diagonal):
  /// ρ is walked outwards from the centre in 0.25 px steps while the direct
  /// mapping θ(ρ) = atan2(pol(ρ), ρ) increases, θ ≤ 1.2 rad, ρ ≤ half-diagonal,
  /// invpol(θ(ρ)) increases and agrees with ρ to
  ///     tolerance_px + Σ_i invpol_rounding[i] · |θ|^i,
  /// the second term bounding what printing the coefficients with few decimals
  /// does to invpol (invpol_rounding[i]: half the last printed digit of
  /// coefficient i; empty: exact coefficients). That term matters near the
  /// axis (|θ| ≈ π/2), where a long polynomial's rounding adds up: a real
  /// 33-term file printed with 6 decimals is 0.62 px off there and within
  /// 0.002 px from 15° to 132° off the axis.
  ValidFovDerivation derive_valid_fov(double tolerance_px = 0.05, const std::vector<double>& invpol_rounding = {});
};

using CameraModel = std::variant<PinholeCamera, OCamCamera>;

inline std::optional<Vec2> project(const CameraModel& cam, const Vec3& p_in_cam,
                                   Mat23* jacobian = nullptr) {
  return std::visit([&](const auto& m) { return m.project(p_in_cam, jacobian); }, cam);
}
inline std::optional<Vec3> unproject(const CameraModel& cam, const Vec2& uv) {
  return std::visit([&](const auto& m) { return m.unproject(uv); }, cam);
}
inline int image_width(const CameraModel& cam) {
  return std::visit([](const auto& m) { return m.width; }, cam);
}
inline int image_height(const CameraModel& cam) {
  return std::visit([](const auto& m) { return m.height; }, cam);
}
/// True when (u, v) lies on the sensor: -0.5 <= u < width - 0.5, same for v.
bool in_image(const CameraModel& cam, const Vec2& uv);
/// True when (u, v) lies inside the model's image circle, or the model has none
/// (a pinhole camera, or a fisheye lens whose circle is not known).
bool in_image_circle(const CameraModel& cam, const Vec2& uv);

/// A calibrated camera as a studio delivers it: the model and, for static
/// cameras, where it is (cam_from_world).
struct CameraCalibration {
  std::string name;
  CameraModel model;
  std::optional<Rigid3> cam_from_world;
};

}  // namespace egocap
