#pragma once
// The annotate tests' fisheye: an equidistant-like OCam lens, 180 degrees on a
// 1000 px circle, 1280x1024, valid to 95 degrees off axis; `centre_dx` moves the
// distortion centre along the image columns.

#include <cmath>

#include <Eigen/Dense>

#include "core/camera.h"
#include "core/geometry.h"

namespace egocap::test {

/// An equidistant fisheye rho = f * alpha in OCam form: invpol(theta) = f (theta + pi/2),
/// identity affine, distortion centre (xc row, yc column); pol z(rho) = -rho / tan(rho / f)
/// fitted by least squares in a0 + a2 rho^2 + a3 rho^3 + a4 rho^4 (a1 = 0) on 200 radii
/// 1, 1 + rho_step, ...; valid to 95 degrees off axis.
inline OCamCamera equidistant_ocam_lens(double f, double xc, double yc, double rho_step) {
  OCamCamera c;
  c.width = 1280;
  c.height = 1024;
  c.xc = xc;
  c.yc = yc;
  c.invpol = {f * kPi / 2, f};
  Eigen::MatrixXd A(200, 4);
  Eigen::VectorXd b(200);
  for (int i = 0; i < 200; ++i) {
    const double rho = 1 + i * rho_step;
    A.row(i) << 1, rho * rho, rho * rho * rho, rho * rho * rho * rho;
    b[i] = -rho / std::tan(rho / f);
  }
  const Eigen::VectorXd x = A.colPivHouseholderQr().solve(b);
  c.pol = {x[0], 0, x[1], x[2], x[3]};
  c.max_angle_rad = deg_to_rad(95);
  return c;
}

inline OCamCamera annotate_test_lens(double centre_dx = 0) {
  return equidistant_ocam_lens(500 / (kPi / 2), 511.5 + 3.2, 639.5 + centre_dx, 2.6);
}

}  // namespace egocap::test
