#include "core/camera.h"

#include <cmath>
#include <limits>

#include <fmt/format.h>

#include "core/ocam_polynomial.h"

namespace egocap {

bool in_image(const CameraModel& cam, const Vec2& uv) {
  const int w = image_width(cam), h = image_height(cam);
  return uv.x() >= -0.5 && uv.y() >= -0.5 && uv.x() < w - 0.5 && uv.y() < h - 0.5;
}

bool in_image_circle(const CameraModel& cam, const Vec2& uv) {
  const auto* ocam = std::get_if<OCamCamera>(&cam);
  return !ocam || !ocam->image_circle || ocam->image_circle->contains(uv);
}

namespace {
/// A point with a direction: finite and not the camera centre.
bool has_direction(const Vec3& p) { return p.allFinite() && p.cwiseAbs().maxCoeff() > 0.0; }
}  // namespace

// ---------------------------------------------------------------- pinhole --

Vec2 PinholeCamera::distort(const Vec2& xy, Eigen::Matrix2d* jacobian) const {
  Vec2 out;
  double terms[3];
  pinhole_distort(distortion, xy.x(), xy.y(), &out.x(), &out.y(), terms);
  if (jacobian) {
    const auto& [k1, k2, p1, p2, k3, k4, k5, k6] = distortion;
    const double x = xy.x(), y = xy.y();
    const double r2 = terms[0], a = terms[1], b = terms[2];
    const double radial = a / b;
    const double da = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
    const double db = k4 + r2 * (2.0 * k5 + 3.0 * k6 * r2);
    const double dradial = (da * b - a * db) / (b * b);  // d radial / d r2
    (*jacobian)(0, 0) = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x;
    (*jacobian)(0, 1) = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y;
    (*jacobian)(1, 0) = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y;
    (*jacobian)(1, 1) = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x;
  }
  return out;
}

std::optional<Vec2> PinholeCamera::project(const Vec3& p, Mat23* jacobian) const {
  if (!(p.z() > 0.0) || !has_direction(p)) return std::nullopt;
  const double inv_z = 1.0 / p.z();
  const Vec2 xy(p.x() * inv_z, p.y() * inv_z);
  Eigen::Matrix2d jd;
  const Vec2 xyd = distort(xy, jacobian ? &jd : nullptr);
  if (jacobian) {
    Mat23 jxy;
    jxy << inv_z, 0.0, -xy.x() * inv_z, 0.0, inv_z, -xy.y() * inv_z;
    const Eigen::Matrix2d f = Eigen::Vector2d(fx, fy).asDiagonal();
    *jacobian = f * jd * jxy;
  }
  return Vec2(fx * xyd.x() + cx, fy * xyd.y() + cy);
}

std::optional<Vec3> PinholeCamera::unproject(const Vec2& uv) const {
  const Vec2 target((uv.x() - cx) / fx, (uv.y() - cy) / fy);
  Vec2 xy = target;
  // Newton on distort(xy) = target; the distortion of real lenses is mild
  // enough inside the image that this converges in a handful of steps.
  for (int it = 0; it < 50; ++it) {
    Eigen::Matrix2d j;
    const Vec2 residual = distort(xy, &j) - target;
    if (residual.norm() < 1e-14) break;
    const Vec2 step = j.partialPivLu().solve(residual);
    if (!step.allFinite()) return std::nullopt;
    xy -= step;
  }
  if (!xy.allFinite() || (distort(xy) - target).norm() > 1e-9) return std::nullopt;
  return Vec3(xy.x(), xy.y(), 1.0).normalized();
}

// ---------------------------------------------------------------- OCamCalib --

std::optional<Vec2> OCamCamera::project(const Vec3& p_in_cam, Mat23* jacobian) const {
  // (0, 0, 0) would pass the angle test (atan2(0, 0) = 0: 90° off the axis,
  // inside a wide lens's range) and land on the centre below.
  if (!has_direction(p_in_cam)) return std::nullopt;
  const Vec3 q = native_from_opencv(p_in_cam);
  const double n = std::hypot(q.x(), q.y());
  const double theta = std::atan2(q.z(), n);  // = atan(z/n) for n > 0; -pi/2 on the forward axis
  if (theta + kPi / 2.0 > max_angle_rad) return std::nullopt;
  const Mat3& dq_dp = native_opencv_swap();
  Eigen::Matrix2d affine;
  affine << c, d, e, 1.0;  // (row, col) = affine * (x, y) + (xc, yc)

  if (n < 1e-300) {
    // On the axis: OCamCalib returns the centre (for both z signs; we only get
    // here in front of the lens because of the angle test above).
    if (jacobian) {
      double slope = 0.0;
      horner(invpol, -kPi / 2.0, &slope);  // ρ ≈ slope · n / |z| near the axis
      const double k = slope / std::abs(q.z());
      Eigen::Matrix<double, 2, 3> dxy_dq = Eigen::Matrix<double, 2, 3>::Zero();
      dxy_dq(0, 0) = k;
      dxy_dq(1, 1) = k;
      const Mat23 drc_dp = affine * dxy_dq * dq_dp;
      jacobian->row(0) = drc_dp.row(1);  // u = col
      jacobian->row(1) = drc_dp.row(0);  // v = row
    }
    return Vec2(yc, xc);
  }

  double drho_dtheta = 0.0;
  const double rho = horner(invpol, theta, jacobian ? &drho_dtheta : nullptr);
  const double s = rho / n;
  const double x = q.x() * s, y = q.y() * s;
  const double row = c * x + d * y + xc;
  const double col = e * x + y + yc;

  if (jacobian) {
    const double denom = n * n + q.z() * q.z();
    const Eigen::RowVector3d dn_dq(q.x() / n, q.y() / n, 0.0);
    const Eigen::RowVector3d dtheta_dq = Eigen::RowVector3d(0, 0, n / denom) - (q.z() / denom) * dn_dq;
    const Eigen::RowVector3d ds_dq = (drho_dtheta / n) * dtheta_dq - (rho / (n * n)) * dn_dq;
    Eigen::Matrix<double, 2, 3> dxy_dq;
    dxy_dq.row(0) = q.x() * ds_dq + Eigen::RowVector3d(s, 0, 0);
    dxy_dq.row(1) = q.y() * ds_dq + Eigen::RowVector3d(0, s, 0);
    const Mat23 drc_dp = affine * dxy_dq * dq_dp;
    jacobian->row(0) = drc_dp.row(1);
    jacobian->row(1) = drc_dp.row(0);
  }
  return Vec2(col, row);
}

std::optional<Vec3> OCamCamera::unproject(const Vec2& uv) const {
  const double r = uv.y() - xc, col = uv.x() - yc;
  const double inv_det = 1.0 / (c - d * e);
  const double xp = inv_det * (r - d * col);
  const double yp = inv_det * (-e * r + c * col);
  const double rho = std::hypot(xp, yp);
  if (rho > max_rho_px() * (1.0 + 1e-9) + 1e-9) return std::nullopt;
  const double zp = horner(pol, rho);
  return opencv_from_native(Vec3(xp, yp, zp)).normalized();
}

double OCamCamera::max_rho_px() const { return horner(invpol, max_angle_rad - kPi / 2.0); }

ValidFovDerivation OCamCamera::derive_valid_fov(double tolerance_px, const std::vector<double>& invpol_rounding) {
  // The toolbox (findinvpoly.m) fits invpol on θ ∈ [-π/2, 1.2] wherever the
  // direct polynomial has one root ρ in (0, half-diagonal). Walk ρ outwards
  // and stop where any of those conditions, or agreement with invpol, fails.
  ValidFovDerivation out;
  out.half_diagonal_px = std::hypot(width / 2.0, height / 2.0);
  out.tolerance_px = tolerance_px;
  auto allowed_px = [&](double theta) { return tolerance_px + horner(invpol_rounding, std::abs(theta)); };
  out.rounding_at_axis_px = allowed_px(-kPi / 2.0) - tolerance_px;
  const double step = 0.25;
  double theta_prev = -kPi / 2.0;
  double rho_inv_prev = horner(invpol, theta_prev);
  out.stop_rho_px = out.half_diagonal_px;
  out.stop_angle_rad = std::numeric_limits<double>::quiet_NaN();
  out.stop_reason = "reached the image's half-diagonal";
  for (double rho = step; rho <= out.half_diagonal_px; rho += step) {
    const double theta = pol_elevation_rad(pol, rho);
    const double angle_deg = rad_to_deg(theta + kPi / 2.0);
    auto stop = [&](std::string reason) {
      out.stop_rho_px = rho;
      out.stop_angle_rad = theta + kPi / 2.0;
      out.stop_reason = std::move(reason);
    };
    if (theta <= theta_prev) {
      stop(fmt::format("the direct polynomial stops being one-to-one (its angle falls back to {:.2f} deg)", angle_deg));
      break;
    }
    if (theta > kToolboxMaxElevationRad) {
      stop(fmt::format("left the toolbox's fitted range (elevation 1.2 rad, {:.2f} deg from the axis)",
                       rad_to_deg(kToolboxMaxElevationRad + kPi / 2.0)));
      break;
    }
    const double rho_inv = horner(invpol, theta);
    if (rho_inv <= rho_inv_prev) {
      stop(fmt::format("the inverse polynomial stops increasing (invpol = {:.4f} px after {:.4f} px)", rho_inv,
                       rho_inv_prev));
      break;
    }
    const double off = std::abs(rho_inv - rho), allowed = allowed_px(theta);
    if (off > allowed) {
      stop(fmt::format("the inverse polynomial gives {:.4f} px there, {:.4f} px off (allowed {:.4f} px)", rho_inv, off,
                       allowed));
      break;
    }
    if (off > out.max_disagreement_px) {
      out.max_disagreement_px = off;
      out.max_disagreement_angle_rad = theta + kPi / 2.0;
    }
    theta_prev = theta;
    rho_inv_prev = rho_inv;
  }
  max_angle_rad = theta_prev + kPi / 2.0;
  out.max_angle_rad = max_angle_rad;
  return out;
}

std::string ValidFovDerivation::describe() const {
  const std::string where = std::isnan(stop_angle_rad)
                                ? fmt::format("rho = {:.2f} px", stop_rho_px)
                                : fmt::format("rho = {:.2f} px ({:.2f} deg from the axis)", stop_rho_px,
                                              rad_to_deg(stop_angle_rad));
  return fmt::format(
      "compared rho with invpol(theta(rho)), theta(rho) = atan2(pol(rho), rho), walking rho outwards from the centre "
      "in 0.25 px steps up to the half-diagonal ({:.1f} px), allowing {:.3f} px plus the rounding of the printed "
      "inverse coefficients ({:.3f} px on the axis); stopped at {}: {}; valid to {:.2f} deg from the axis (largest "
      "disagreement inside: {:.4f} px at {:.2f} deg)",
      half_diagonal_px, tolerance_px, rounding_at_axis_px, where, stop_reason, rad_to_deg(max_angle_rad),
      max_disagreement_px, rad_to_deg(max_disagreement_angle_rad));
}

}  // namespace egocap
