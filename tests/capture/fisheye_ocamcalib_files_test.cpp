// Real calib_results.txt files written by Scaramuzza's OCamCalib toolbox load
// and project exactly as OCamCalib's C reference (ocam_functions.c: world2cam,
// cam2world), re-implemented here in OCamCalib's native frame.
//
// Files (public GitHub repositories, numbers copied unchanged):
//   renmengqisheng/calib_fisheye  calib_results.txt  (1920×1208, strong affine d/e)
//   vivekmudgal/fisheye-localization  calib_results.txt  (640×480, 11-term invpol)

#include <cmath>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "capture/ocam_calibration.h"
#include "core/camera_io.h"

namespace egocap {
namespace {
namespace fs = std::filesystem;

constexpr const char* kRenmengqisheng = R"(#polynomial coefficients for the DIRECT mapping function (ocam_model.ss in MATLAB). These are used by cam2world

5 -7.463674e+02 0.000000e+00 8.872435e-04 -1.024379e-06 9.406640e-10 

#polynomial coefficients for the inverse mapping function (ocam_model.invpol in MATLAB). These are used by world2cam

13 976.011496 423.799439 -71.005688 109.822387 14.864652 -10.577479 -103.634310 -135.380427 365.628459 832.263016 646.459114 228.199663 31.134605 

#center: "row" and "column", starting from 0 (C convention)

630.102940 958.314910

#affine parameters "c", "d", "e"

0.996974 -0.014257 0.013102

#image size: "height" and "width"

1208 1920

)";

constexpr const char* kVivekmudgal = R"(#polynomial coefficients for the DIRECT mapping function (ocam_model.ss in MATLAB). These are used by cam2world

5 -3.258881e+02 0.000000e+00 8.612196e-04 -3.553896e-08 6.737619e-09 

#polynomial coefficients for the inverse mapping function (ocam_model.invpol in MATLAB). These are used by world2cam

11 407.216320 159.672870 -53.191585 -211.811262 -963.324864 -2189.874282 -3125.470126 -2753.680698 -1427.890554 -398.461428 -46.187761 

#center: "row" and "column", starting from 0 (C convention)

261.744395 326.939156

#affine parameters "c", "d", "e"

1.001968 0.001400 0.000113

#image size: "height" and "width"

480 640

)";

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

OCamCamera load_text(const std::string& name, const char* text) {
  const auto dir = fs::path(EGOCAP_TEST_TMP) / "fisheye_calibration" / "ocamcalib_files";
  fs::create_directories(dir);
  const auto path = dir / name;
  std::ofstream(path) << text;
  return load_ocam_txt(path);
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
  const OCamCamera cam = load_text("renmengqisheng_calib_results.txt", kRenmengqisheng);
  EXPECT_EQ(cam.width, 1920);
  EXPECT_EQ(cam.height, 1208);
  EXPECT_EQ(cam.pol.size(), 5u);
  EXPECT_EQ(cam.invpol.size(), 13u);
  EXPECT_DOUBLE_EQ(cam.xc, 630.102940);
  EXPECT_DOUBLE_EQ(cam.d, -0.014257);
  check_against_reference(cam);
}

TEST(OCamCalibFiles, Vivekmudgal640x480LoadsAndProjectsAsOcamFunctions) {
  const OCamCamera cam = load_text("vivekmudgal_calib_results.txt", kVivekmudgal);
  EXPECT_EQ(cam.width, 640);
  EXPECT_EQ(cam.height, 480);
  EXPECT_EQ(cam.invpol.size(), 11u);
  EXPECT_DOUBLE_EQ(cam.yc, 326.939156);
  check_against_reference(cam);
}

// Our own inverse-polynomial fit reproduces a toolbox file's direct mapping:
// refitting invpol on the same range stays within 0.01 px of the exact projection.
TEST(OCamCalibFiles, RefittedInversePolynomialMatchesDirectMapping) {
  OCamCamera cam = load_text("renmengqisheng_refit.txt", kRenmengqisheng);
  const double range = cam.max_angle_rad;
  const double err = fit_inverse_polynomial(cam, range, 0.01);
  EXPECT_LE(err, 0.01);
  for (double a = 0; a < range; a += deg_to_rad(0.25)) {
    const Vec3 p(std::sin(a) * 0.6, std::sin(a) * 0.8, std::cos(a));
    EXPECT_LT((*cam.project(p) - *project_direct(cam, p)).norm(), 0.0102);
  }
}

}  // namespace
}  // namespace egocap
