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

#include <array>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include <Eigen/Core>

#include "core/geometry.h"

namespace egocap {

using Mat23 = Eigen::Matrix<double, 2, 3>;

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

  std::optional<Vec2> project(const Vec3& p_in_cam, Mat23* jacobian = nullptr) const;
  std::optional<Vec3> unproject(const Vec2& uv) const;

  /// Radius ρ (pixels, before the affine map) of the valid field of view's edge.
  double max_rho_px() const;
  /// Computes max_angle_rad from pol/invpol: the largest angle (capped at the
  /// toolbox's fitted range θ ≤ 1.2 rad) on which the direct mapping is
  /// one-to-one, ρ stays inside the image's half-diagonal, invpol increases and
  /// agrees with the direct mapping to `tolerance_px`.
  void derive_valid_fov(double tolerance_px = 0.05);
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

/// A calibrated camera as a studio delivers it: the model and, for static
/// cameras, where it is (cam_from_world).
struct CameraCalibration {
  std::string name;
  CameraModel model;
  std::optional<Rigid3> cam_from_world;
};

}  // namespace egocap
