#pragma once
// The annotate tests' fisheye: an equidistant-like OCam lens, 180 degrees on a
// 1000 px circle, 1280x1024, valid to 95 degrees off axis; `centre_dx` moves the
// distortion centre along the image columns.

#include <cmath>

#include <Eigen/Dense>

#include "core/camera.h"
#include "core/geometry.h"

namespace egocap::test {

inline OCamCamera annotate_test_lens(double centre_dx = 0) {
  OCamCamera c;
  c.width = 1280;
  c.height = 1024;
  c.xc = 511.5 + 3.2;
  c.yc = 639.5 + centre_dx;
  const double f = 500 / (kPi / 2);
  c.invpol = {f * kPi / 2, f};
  Eigen::MatrixXd A(200, 4);
  Eigen::VectorXd b(200);
  for (int i = 0; i < 200; ++i) {
    const double rho = 1 + i * 2.6;
    A.row(i) << 1, rho * rho, rho * rho * rho, rho * rho * rho * rho;
    b[i] = -rho / std::tan(rho / f);
  }
  const Eigen::VectorXd x = A.colPivHouseholderQr().solve(b);
  c.pol = {x[0], 0, x[1], x[2], x[3]};
  c.max_angle_rad = deg_to_rad(95);
  return c;
}

}  // namespace egocap::test
