// Real calib_results.txt files written by Scaramuzza's OCamCalib toolbox load
// and project exactly as OCamCalib's C reference (ocam_functions.c: world2cam,
// cam2world), re-implemented here in OCamCalib's native frame.
//
// Files (tests/core/data, copied unchanged from public GitHub repositories;
// sources and licences in tests/core/data/README.md):
//   ocam_renmengqisheng_1920x1208.txt  (renmengqisheng/calib_fisheye: strong affine d/e)
//   ocam_vivekmudgal_640x480.txt       (vivekmudgal/fisheye-localization: 11-term invpol)
// tests/core/camera_test.cpp checks every file there against the reference too.

#include <cmath>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "capture/ocam_calibration.h"
#include "core/camera_io.h"
#include "tests/test_paths.h"

namespace egocap::capture {
namespace {
namespace fs = std::filesystem;

/// OCamCalib's C reference, native frame (x along rows, y along columns).
struct Reference {
  std::vector<double> pol, invpol;
  double xc, yc, c, d, e;

  // ocam_functions.c world2cam: point2D = (row, col).
  Vec2 world2cam(const Vec3& p) const {
    const double norm = std::sqrt(p[0] * p[0] + p[1] * p[1]);
    if (norm == 0) return {xc, yc};
    const double theta = std::atan(p[2] / norm);
    double rho = invpol[0], t_i = 1;
    for (size_t i = 1; i < invpol.size(); ++i) {
      t_i *= theta;
      rho += t_i * invpol[i];
    }
    const double x = p[0] / norm * rho, y = p[1] / norm * rho;
    return {x * c + y * d + xc, x * e + y + yc};
  }
  // ocam_functions.c cam2world: unit ray from (row, col).
  Vec3 cam2world(const Vec2& rc) const {
    const double invdet = 1 / (c - d * e);
    const double xp = invdet * ((rc[0] - xc) - d * (rc[1] - yc));
    const double yp = invdet * (-e * (rc[0] - xc) + c * (rc[1] - yc));
    const double r = std::sqrt(xp * xp + yp * yp);
    double zp = pol[0], r_i = 1;
    for (size_t i = 1; i < pol.size(); ++i) {
      r_i *= r;
      zp += r_i * pol[i];
    }
    return Vec3(xp, yp, zp).normalized();
  }
};

/// A real file of tests/core/data (sources: tests/core/data/README.md).
OCamCamera load_data_file(const std::string& name) {
  return load_ocam_txt(fs::path(EGOCAP_SOURCE_DIR) / "tests/core/data" / name);
}

void check_against_reference(const OCamCamera& cam) {
  const Reference ref{cam.pol, cam.invpol, cam.xc, cam.yc, cam.c, cam.d, cam.e};
  ASSERT_GT(cam.max_angle_rad, deg_to_rad(45.0));
  int checked = 0;
  // Rays over the model's valid field of view: core (OpenCV frame) vs the C
  // reference (native frame), X = y_oc, Y = x_oc, Z = −z_oc, (u, v) = (col, row).
  for (double a = 0; a < cam.max_angle_rad; a += deg_to_rad(1.0)) {
    for (double phi = 0; phi < 2 * kPi; phi += deg_to_rad(7.5)) {
      const Vec3 p(std::sin(a) * std::cos(phi), std::sin(a) * std::sin(phi), std::cos(a));
      const auto uv = cam.project(p);
      ASSERT_TRUE(uv) << "angle " << rad_to_deg(a);
      const Vec2 rc = ref.world2cam(Vec3(p.y(), p.x(), -p.z()));
      // Same formula, same double arithmetic up to evaluation order: 1e-9 px.
      EXPECT_NEAR(uv->x(), rc.y(), 1e-9);
      EXPECT_NEAR(uv->y(), rc.x(), 1e-9);
      // cam2world back from that pixel agrees with core's unproject.
      const auto ray = cam.unproject(*uv);
      ASSERT_TRUE(ray);
      const Vec3 q = ref.cam2world(rc);
      EXPECT_LT((*ray - Vec3(q.y(), q.x(), -q.z())).norm(), 1e-12);
      // The toolbox fitted invpol to its direct polynomial to < 0.01 px (findinvpoly);
      // files print 6 decimals, so allow 0.05 px against the exact direct projection.
      const auto exact = project_direct(cam, p);
      ASSERT_TRUE(exact);
      EXPECT_LT((*exact - *uv).norm(), 0.05) << "angle " << rad_to_deg(a);
      ++checked;
    }
  }
  EXPECT_GT(checked, 1000);
}

TEST(OCamCalibFiles, Renmengqisheng1920x1208LoadsAndProjectsAsOcamFunctions) {
  const OCamCamera cam = load_data_file("ocam_renmengqisheng_1920x1208.txt");
  EXPECT_EQ(cam.width, 1920);
  EXPECT_EQ(cam.height, 1208);
  EXPECT_EQ(cam.pol.size(), 5u);
  EXPECT_EQ(cam.invpol.size(), 13u);
  EXPECT_DOUBLE_EQ(cam.xc, 630.102940);
  EXPECT_DOUBLE_EQ(cam.d, -0.014257);
  check_against_reference(cam);
}

TEST(OCamCalibFiles, Vivekmudgal640x480LoadsAndProjectsAsOcamFunctions) {
  const OCamCamera cam = load_data_file("ocam_vivekmudgal_640x480.txt");
  EXPECT_EQ(cam.width, 640);
  EXPECT_EQ(cam.height, 480);
  EXPECT_EQ(cam.invpol.size(), 11u);
  EXPECT_DOUBLE_EQ(cam.yc, 326.939156);
  check_against_reference(cam);
}

// Our own inverse-polynomial fit reproduces a toolbox file's direct mapping:
// refitting invpol on the same range stays within 0.01 px of the exact projection.
TEST(OCamCalibFiles, RefittedInversePolynomialMatchesDirectMapping) {
  OCamCamera cam = load_data_file("ocam_renmengqisheng_1920x1208.txt");
  const double range = cam.max_angle_rad;
  const double err = fit_inverse_polynomial(cam, range, 0.01);
  EXPECT_LE(err, 0.01);
  for (double a = 0; a < range; a += deg_to_rad(0.25)) {
    const Vec3 p(std::sin(a) * 0.6, std::sin(a) * 0.8, std::cos(a));
    EXPECT_LT((*cam.project(p) - *project_direct(cam, p)).norm(), 0.0102);
  }
}

}  // namespace
}  // namespace egocap::capture
