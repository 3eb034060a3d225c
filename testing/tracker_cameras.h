#pragma once
// Camera models shared by the tracker tests and the benchmarks (bench/render.cpp,
// bench/tracker.cpp).

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>

#include "core/camera.h"

namespace egocap::tracker {

/// An OCamCalib model of an equidistant 180° lens at 1280×1024, made the way
/// the toolbox makes one: ρ(α) = f α with the 90° circle at 500 px; pol
/// (a0, 0, a2..a5) fitted by least squares to z(ρ) = −ρ / tan α(ρ) up to 95°,
/// invpol (degree 12 in θ = α − π/2) fitted to the inverse of the fitted pol.
/// `scale` < 1: the same lens on a smaller sensor (every length times scale).
inline OCamCamera equidistant_fisheye(double scale = 1.0) {
  OCamCamera cam;
  cam.width = static_cast<int>(std::lround(1280 * scale));
  cam.height = static_cast<int>(std::lround(1024 * scale));
  cam.xc = (511.5 + 3.0 + 0.5) * scale - 0.5;  // row
  cam.yc = (639.5 - 4.0 + 0.5) * scale - 0.5;  // column
  cam.c = 1.0;
  cam.d = 0.0;
  cam.e = 0.0;
  const double f = 500.0 * scale / (kPi / 2.0);
  const double alpha_max = deg_to_rad(95.0);
  const int n = 400;
  // pol: unknowns a0, a2, a3, a4, a5.
  Eigen::MatrixXd a(n, 5);
  Eigen::VectorXd b(n);
  for (int i = 0; i < n; ++i) {
    const double rho = (i + 0.5) / n * f * alpha_max;
    const double alpha = rho / f;
    a.row(i) << 1.0, rho * rho, std::pow(rho, 3), std::pow(rho, 4), std::pow(rho, 5);
    b(i) = -rho / std::tan(alpha);
  }
  const Eigen::VectorXd p = a.colPivHouseholderQr().solve(b);
  cam.pol = {p(0), 0.0, p(1), p(2), p(3), p(4)};
  // invpol: θ(ρ) from the fitted pol, then ρ(θ) by least squares.
  const int deg = 12;
  Eigen::MatrixXd ai(n, deg + 1);
  Eigen::VectorXd bi(n);
  for (int i = 0; i < n; ++i) {
    const double rho = (i + 0.5) / n * f * alpha_max;
    double z = 0.0;
    for (int k = static_cast<int>(cam.pol.size()) - 1; k >= 0; --k) z = z * rho + cam.pol[static_cast<std::size_t>(k)];
    const double theta = std::atan2(z, rho);
    for (int k = 0; k <= deg; ++k) ai(i, k) = std::pow(theta, k);
    bi(i) = rho;
  }
  const Eigen::VectorXd ip = ai.colPivHouseholderQr().solve(bi);
  cam.invpol.assign(ip.data(), ip.data() + ip.size());
  cam.derive_valid_fov();
  // The polynomials extrapolate smoothly beyond the fitted 95°, so the
  // derived bound can exceed it; a real 180° lens stops at its image circle.
  cam.max_angle_rad = std::min(cam.max_angle_rad, alpha_max);
  return cam;
}

inline PinholeCamera studio_pinhole() {
  PinholeCamera cam;
  cam.width = 1280;
  cam.height = 1024;
  cam.fx = cam.fy = 1100.0;
  cam.cx = 643.2;
  cam.cy = 509.7;
  cam.distortion = {-0.12, 0.05, 0.0004, -0.0003, 0.0, 0.0, 0.0, 0.0};
  return cam;
}

}  // namespace egocap::tracker
