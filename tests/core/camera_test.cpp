// Camera models against their references:
//  - PinholeCamera against cv::projectPoints (OpenCV is the definition of the model);
//  - OCamCamera against OCamCalib's published C reference (ocam_functions.c,
//    world2cam/cam2world, re-implemented below in the toolbox's native frame)
//    on real calib_results.txt files from public repositories.

#include <cmath>
#include <random>

#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>

#include "core/camera.h"
#include "core/camera_io.h"
#include "test_support.h"

namespace egocap {
namespace {

/// The analytic projection Jacobian of `cam` at `p` against central
/// differences (h = 1e-6 m: exact to O(h^2) times the third derivative,
/// about 1e-7 px/m at these scales, so 1e-4 relative leaves room only for a
/// wrong derivative).
template <typename Camera>
void expect_jacobian_matches_central_differences(const Camera& cam, const Vec3& p) {
  Mat23 j;
  ASSERT_TRUE(cam.project(p, &j));
  for (int k = 0; k < 3; ++k) {
    const double h = 1e-6;
    Vec3 dp = Vec3::Zero();
    dp[k] = h;
    const Vec2 num = (*cam.project(p + dp) - *cam.project(p - dp)) / (2 * h);
    EXPECT_NEAR(j(0, k), num.x(), 1e-4 * (1 + std::abs(num.x()))) << "point " << p.transpose() << " axis " << k;
    EXPECT_NEAR(j(1, k), num.y(), 1e-4 * (1 + std::abs(num.y()))) << "point " << p.transpose() << " axis " << k;
  }
}

PinholeCamera studio_pinhole() {
  PinholeCamera cam;
  cam.width = 1280;
  cam.height = 1024;
  cam.fx = 1105.3;
  cam.fy = 1098.7;
  cam.cx = 641.2;
  cam.cy = 509.6;
  cam.distortion = {-0.21, 0.08, 0.0012, -0.0007, -0.015, 0.02, -0.01, 0.004};
  return cam;
}

TEST(Pinhole, AgreesWithCvProjectPointsTo1e9Px) {
  const PinholeCamera cam = studio_pinhole();
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> xy(-0.6, 0.6), z(0.5, 8.0);
  std::vector<cv::Point3d> pts;
  for (int i = 0; i < 2000; ++i) {
    const double zz = z(rng);
    pts.emplace_back(xy(rng) * zz, xy(rng) * zz * 0.8, zz);
  }
  const cv::Mat k = (cv::Mat_<double>(3, 3) << cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1);
  const cv::Mat dist(1, 8, CV_64F, const_cast<double*>(cam.distortion.data()));
  std::vector<cv::Point2d> ref;
  cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), k, dist, ref);
  double worst = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    const auto uv = cam.project(Vec3(pts[i].x, pts[i].y, pts[i].z));
    ASSERT_TRUE(uv);
    worst = std::max(worst, (*uv - Vec2(ref[i].x, ref[i].y)).norm());
  }
  EXPECT_LT(worst, 1e-9);
}

TEST(Pinhole, JacobianMatchesCentralDifferences) {
  expect_jacobian_matches_central_differences(studio_pinhole(), Vec3(0.4, -0.3, 2.5));
}

TEST(Pinhole, UnprojectInvertsProject) {
  const PinholeCamera cam = studio_pinhole();
  double worst = 0;
  for (int v = 0; v < cam.height; v += 64)
    for (int u = 0; u < cam.width; u += 64) {
      const auto ray = cam.unproject(Vec2(u, v));
      ASSERT_TRUE(ray) << u << "," << v;
      EXPECT_NEAR(ray->norm(), 1.0, 1e-12);
      const auto back = cam.project(*ray * 3.0);
      ASSERT_TRUE(back);
      worst = std::max(worst, (*back - Vec2(u, v)).norm());
    }
  EXPECT_LT(worst, 1e-6);
  EXPECT_FALSE(cam.project(Vec3(0.1, 0.1, -1.0)));  // behind the camera
}

// ---- OCamCalib reference (ocam_functions.c), native frame, verbatim maths ----
struct RefModel {
  std::vector<double> pol, invpol;
  double xc, yc, c, d, e;
};
RefModel ref_from(const OCamCamera& m) { return {m.pol, m.invpol, m.xc, m.yc, m.c, m.d, m.e}; }

void ref_world2cam(double point2D[2], const double point3D[3], const RefModel& m) {
  const double norm = std::sqrt(point3D[0] * point3D[0] + point3D[1] * point3D[1]);
  const double theta = std::atan(point3D[2] / norm);
  if (norm != 0) {
    const double invnorm = 1 / norm;
    const double t = theta;
    double rho = m.invpol[0], t_i = 1;
    for (size_t i = 1; i < m.invpol.size(); i++) {
      t_i *= t;
      rho += t_i * m.invpol[i];
    }
    const double x = point3D[0] * invnorm * rho;
    const double y = point3D[1] * invnorm * rho;
    point2D[0] = x * m.c + y * m.d + m.xc;
    point2D[1] = x * m.e + y + m.yc;
  } else {
    point2D[0] = m.xc;
    point2D[1] = m.yc;
  }
}

void ref_cam2world(double point3D[3], const double point2D[2], const RefModel& m) {
  const double invdet = 1 / (m.c - m.d * m.e);
  const double xp = invdet * ((point2D[0] - m.xc) - m.d * (point2D[1] - m.yc));
  const double yp = invdet * (-m.e * (point2D[0] - m.xc) + m.c * (point2D[1] - m.yc));
  const double r = std::sqrt(xp * xp + yp * yp);
  double zp = m.pol[0], r_i = 1;
  for (size_t i = 1; i < m.pol.size(); i++) {
    r_i *= r;
    zp += r_i * m.pol[i];
  }
  const double invnorm = 1 / std::sqrt(xp * xp + yp * yp + zp * zp);
  point3D[0] = invnorm * xp;
  point3D[1] = invnorm * yp;
  point3D[2] = invnorm * zp;
}

class RealOCamFile : public ::testing::TestWithParam<std::string> {};

TEST_P(RealOCamFile, WorldToCamMatchesReferenceTo1e6Px) {
  const OCamCamera cam = load_ocam_txt(test::data_path(GetParam()));
  const RefModel ref = ref_from(cam);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> angle(0.0, cam.max_angle_rad), azimuth(-kPi, kPi), dist(0.2, 5.0);
  double worst = 0;
  for (int i = 0; i < 5000; ++i) {
    const double a = angle(rng), phi = azimuth(rng), r = dist(rng);
    const Vec3 p(r * std::sin(a) * std::cos(phi), r * std::sin(a) * std::sin(phi), r * std::cos(a));
    const auto uv = cam.project(p);
    ASSERT_TRUE(uv) << "angle " << a;
    // The one axis mapping, applied here by hand: native = (Y, X, -Z); pixel (u,v) = (col,row).
    const double native[3] = {p.y(), p.x(), -p.z()};
    double rc[2];
    ref_world2cam(rc, native, ref);
    worst = std::max(worst, (*uv - Vec2(rc[1], rc[0])).norm());
  }
  EXPECT_LT(worst, 1e-6);
}

TEST_P(RealOCamFile, CamToWorldMatchesReference) {
  const OCamCamera cam = load_ocam_txt(test::data_path(GetParam()));
  const RefModel ref = ref_from(cam);
  const double rho_max = cam.max_rho_px();
  double worst = 0;
  for (int v = 0; v < cam.height; v += 16)
    for (int u = 0; u < cam.width; u += 16) {
      const auto ray = cam.unproject(Vec2(u, v));
      const double rc[2] = {double(v), double(u)};
      double q[3];
      ref_cam2world(q, rc, ref);
      if (!ray) continue;  // outside the valid field of view
      worst = std::max(worst, (*ray - Vec3(q[1], q[0], -q[2])).norm());
    }
  EXPECT_LT(worst, 1e-12);
  EXPECT_GT(rho_max, 0.25 * std::min(cam.width, cam.height));
}

TEST_P(RealOCamFile, RoundTripWithin0p01PxOverValidFov) {
  const OCamCamera cam = load_ocam_txt(test::data_path(GetParam()));
  double worst = 0;
  int tested = 0;
  for (int v = 0; v < cam.height; v += 8)
    for (int u = 0; u < cam.width; u += 8) {
      const auto ray = cam.unproject(Vec2(u, v));
      if (!ray) continue;
      const auto back = cam.project(*ray);
      ASSERT_TRUE(back) << u << "," << v;
      worst = std::max(worst, (*back - Vec2(u, v)).norm());
      ++tested;
    }
  EXPECT_GT(tested, 1000);
  EXPECT_LT(worst, 0.01);
}

TEST_P(RealOCamFile, AxisBehindAndBeyondTheFovAreHandled) {
  const OCamCamera cam = load_ocam_txt(test::data_path(GetParam()));
  const auto centre = cam.project(Vec3(0, 0, 2));
  ASSERT_TRUE(centre);
  EXPECT_DOUBLE_EQ(centre->x(), cam.yc);
  EXPECT_DOUBLE_EQ(centre->y(), cam.xc);
  EXPECT_FALSE(cam.project(Vec3(0, 0, -2)));  // C's world2cam would return the centre here
  // Straight behind-ish: 150° off-axis. The raw inverse polynomial puts such
  // points somewhere in the image (a mirrored pixel); the model must refuse.
  const double a = deg_to_rad(150);
  EXPECT_FALSE(cam.project(Vec3(std::sin(a), 0, std::cos(a))));
  // Just inside the valid field of view is visible.
  const double inside = cam.max_angle_rad - 1e-3;
  EXPECT_TRUE(cam.project(Vec3(std::sin(inside), 0, std::cos(inside))));
  const double outside = cam.max_angle_rad + 1e-3;
  EXPECT_FALSE(cam.project(Vec3(std::sin(outside), 0, std::cos(outside))));
}

TEST_P(RealOCamFile, JacobianMatchesCentralDifferences) {
  const OCamCamera cam = load_ocam_txt(test::data_path(GetParam()));
  for (const Vec3& p : {Vec3(0.3, -0.2, 1.0), Vec3(1.0, 0.5, 0.2), Vec3(-0.05, 0.02, 1.5)})
    expect_jacobian_matches_central_differences(cam, p);
}

TEST_P(RealOCamFile, TextAndJsonFormsLoadBackExactly) {
  const auto dir = test::scratch_dir();
  const OCamCamera cam = load_ocam_txt(test::data_path(GetParam()));
  save_ocam_txt(cam, dir / "calib_results.txt");
  const OCamCamera back = load_ocam_txt(dir / "calib_results.txt");
  EXPECT_EQ(back.pol, cam.pol);
  EXPECT_EQ(back.invpol, cam.invpol);
  EXPECT_EQ(back.xc, cam.xc);
  EXPECT_EQ(back.yc, cam.yc);
  EXPECT_EQ(back.c, cam.c);
  EXPECT_EQ(back.d, cam.d);
  EXPECT_EQ(back.e, cam.e);
  EXPECT_EQ(back.width, cam.width);
  EXPECT_EQ(back.height, cam.height);
  EXPECT_EQ(back.max_angle_rad, cam.max_angle_rad);

  CameraCalibration cal{"fisheye_left", cam, std::nullopt};
  save_camera_file(cal, dir / "fisheye.json");
  const auto json_back = std::get<OCamCamera>(load_camera_file(dir / "fisheye.json").model);
  EXPECT_EQ(json_back.pol, cam.pol);
  EXPECT_EQ(json_back.invpol, cam.invpol);
  EXPECT_EQ(json_back.max_angle_rad, cam.max_angle_rad);
}

INSTANTIATE_TEST_SUITE_P(PublicFiles, RealOCamFile,
                         ::testing::Values("ocam_kodak_1440.txt", "ocam_752x480.txt"));

TEST(OCam, ValidFovOfRealFilesIsPlausible) {
  // Kodak PixPro-like 1440x1440 lens (a ~235° lens, but invpol is only fitted up
  // to θ = 1.2 rad, i.e. 158.8° off-axis); the 752x480 lens is a ~180° lens.
  const OCamCamera kodak = load_ocam_txt(test::data_path("ocam_kodak_1440.txt"));
  const OCamCamera small = load_ocam_txt(test::data_path("ocam_752x480.txt"));
  EXPECT_GT(rad_to_deg(kodak.max_angle_rad), 90.0);
  EXPECT_LE(rad_to_deg(kodak.max_angle_rad), 90.0 + rad_to_deg(1.2) + 1e-9);
  EXPECT_GT(rad_to_deg(small.max_angle_rad), 80.0);
  EXPECT_LE(rad_to_deg(small.max_angle_rad), 90.0 + rad_to_deg(1.2) + 1e-9);
}

TEST(CameraFiles, PinholeYamlRoundTripWithExtrinsics) {
  const auto dir = test::scratch_dir();
  CameraCalibration cal{"cam03", studio_pinhole(),
                        Rigid3::from_rotation_vector(Vec3(0.1, -0.4, 0.2), Vec3(0.3, 1.2, 3.9))};
  for (const char* name : {"cam.yml", "cam.xml", "cam.json"}) {
    save_camera_file(cal, dir / name);
    const CameraCalibration back = load_camera_file(dir / name);
    const auto& m = std::get<PinholeCamera>(back.model);
    EXPECT_EQ(back.name, "cam03") << name;
    EXPECT_DOUBLE_EQ(m.fx, 1105.3) << name;
    EXPECT_EQ(m.distortion, studio_pinhole().distortion) << name;
    ASSERT_TRUE(back.cam_from_world) << name;
    EXPECT_LT(rotation_distance_rad(*back.cam_from_world, *cal.cam_from_world), 1e-12) << name;
    EXPECT_LT(translation_distance_m(*back.cam_from_world, *cal.cam_from_world), 1e-12) << name;
  }
}

TEST(CameraFiles, ReadsOpenCvSampleCalibration) {
  const CameraCalibration cal = load_camera_file("/usr/share/doc/opencv-doc/examples/data/left_intrinsics.yml");
  const auto& m = std::get<PinholeCamera>(cal.model);
  EXPECT_EQ(m.width, 640);
  EXPECT_EQ(m.height, 480);
  EXPECT_NEAR(m.fx, 535.9157, 1e-3);
  EXPECT_NEAR(m.distortion[0], -0.26637, 1e-5);
}

}  // namespace
}  // namespace egocap
