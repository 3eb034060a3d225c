// Camera models against their references:
//  - PinholeCamera against cv::projectPoints (OpenCV is the definition of the model);
//  - OCamCamera against OCamCalib's published C reference (ocam_functions.c,
//    world2cam/cam2world, re-implemented below in the toolbox's native frame)
//    on real calib_results.txt files from public repositories.

#include <cmath>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>

#include "core/camera.h"
#include "core/camera_io.h"
#include "core/error.h"
#include "test_support.h"

namespace egocap {
namespace {

/// The analytic projection Jacobian of `cam` at `p` against central
/// differences (h = 1e-6 m: exact to O(h^2) times the third derivative,
/// about 1e-7 px/m at these scales, so 1e-4 relative leaves room only for a
/// wrong derivative).
/// `noise_px`: how far rounding can move a projected pixel (a long inverse
/// polynomial evaluated in double, see invpol_evaluation_noise_px); central
/// differences then take a step of 1e-3 m (truncation ~1e-7 relative at 1 m)
/// and allow noise_px / h more.
template <typename Camera>
void expect_jacobian_matches_central_differences(const Camera& cam, const Vec3& p, double noise_px = 0) {
  Mat23 j;
  ASSERT_TRUE(cam.project(p, &j));
  const double h = noise_px > 1e-12 ? 1e-3 : 1e-6;
  for (int k = 0; k < 3; ++k) {
    Vec3 dp = Vec3::Zero();
    dp[k] = h;
    const Vec2 num = (*cam.project(p + dp) - *cam.project(p - dp)) / (2 * h);
    const double slack = noise_px / h;
    EXPECT_NEAR(j(0, k), num.x(), 1e-4 * (1 + std::abs(num.x())) + slack) << "point " << p.transpose() << " axis " << k;
    EXPECT_NEAR(j(1, k), num.y(), 1e-4 * (1 + std::abs(num.y())) + slack) << "point " << p.transpose() << " axis " << k;
  }
}

/// Rounding error of evaluating an ascending polynomial at x in double
/// (Horner or the power sum alike): of the order eps · Σ|a_i||x|^i; 8 × that
/// bounds what these evaluations differ by (measured: the 33-term file's
/// coefficients up to 2.5e7 make Σ up to 8e12, and its two evaluations differ
/// by up to 4e-4 px; exact rational arithmetic puts either within 3e-4 px).
double invpol_evaluation_noise_px(const std::vector<double>& coeffs, double x) {
  double sum = 0, xi = 1;
  for (double a : coeffs) {
    sum += std::abs(a) * xi;
    xi *= std::abs(x);
  }
  return 8 * std::numeric_limits<double>::epsilon() * sum;
}

/// Elevation θ (OCamCalib's, −π/2 on the axis) of a point in the OpenCV frame.
double elevation_of(const Vec3& p) { return std::atan2(-p.z(), std::hypot(p.x(), p.y())); }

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
    // Same formula; the evaluations differ by rounding only: 1e-6 px, plus what
    // a long polynomial's rounding allows (invpol_evaluation_noise_px).
    const double off = (*uv - Vec2(rc[1], rc[0])).norm();
    worst = std::max(worst, off - invpol_evaluation_noise_px(cam.invpol, elevation_of(p)));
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

/// The file's inverse coefficients as printed, and what rounding them to their
/// last printed digit can do to ρ at elevation θ: Σ_i ½·10^(−decimals_i)·|θ|^i
/// (the toolbox prints them with %f: 6 decimals). Read from the text here, not
/// through the loader.
double printed_invpol_rounding_px(const std::filesystem::path& file, double theta) {
  std::ifstream in(file);
  std::vector<std::string> tokens;
  for (std::string line; std::getline(in, line);) {
    if (line.find('#') != std::string::npos) continue;
    std::istringstream words(line);
    for (std::string w; words >> w;) tokens.push_back(w);
  }
  const size_t n_pol = std::stoul(tokens.at(0));
  const size_t n_inv = std::stoul(tokens.at(1 + n_pol));
  double bound = 0;
  for (size_t i = 0; i < n_inv; ++i) {
    const std::string& t = tokens.at(2 + n_pol + i);
    const auto point = t.find('.');
    const int decimals = point == std::string::npos ? 0 : static_cast<int>(t.size() - point - 1);
    bound += 0.5 * std::pow(10.0, -decimals) * std::pow(std::abs(theta), static_cast<double>(i));
  }
  return bound;
}

TEST_P(RealOCamFile, RoundTripWithinTheAcceptedAgreementOverValidFov) {
  // unproject (direct polynomial) then project (inverse polynomial): the toolbox
  // fitted one to the other to 0.01 px (findinvpoly); the files print pol with 7
  // digits and invpol with 6 decimals, and the loader accepts 0.05 px plus that
  // rounding (core/camera.h derive_valid_fov). Measured: at most 0.015 px, except
  // for the 33-term file at the edge of its range (0.044 px at 135.9°) and on
  // its axis, where its rounding adds up (0.625 px; the bound there: 2.6 px).
  const auto file = test::data_path(GetParam());
  const OCamCamera cam = load_ocam_txt(file);
  double worst_excess = -1, worst = 0;
  int tested = 0;
  for (int v = 0; v < cam.height; v += 8)
    for (int u = 0; u < cam.width; u += 8) {
      const auto ray = cam.unproject(Vec2(u, v));
      if (!ray) continue;
      const auto back = cam.project(*ray);
      ASSERT_TRUE(back) << u << "," << v;
      const double err = (*back - Vec2(u, v)).norm();
      const double elevation = std::acos(std::clamp(ray->z(), -1.0, 1.0)) - kPi / 2;
      worst_excess = std::max(worst_excess, err - (0.05 + printed_invpol_rounding_px(file, elevation)));
      worst = std::max(worst, err);
      ++tested;
    }
  EXPECT_GT(tested, 1000);
  EXPECT_LT(worst_excess, 0.0) << "worst round trip " << worst << " px";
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
    expect_jacobian_matches_central_differences(cam, p, invpol_evaluation_noise_px(cam.invpol, elevation_of(p)));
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

// Every file of tests/core/data (sources and licences: tests/core/data/README.md).
INSTANTIATE_TEST_SUITE_P(PublicFiles, RealOCamFile,
                         ::testing::Values("ocam_kodak_1440.txt", "ocam_752x480.txt", "ocam_homing_1024x768.txt",
                                           "ocam_uvss_1936x1216.txt", "ocam_viso2_640x480.txt",
                                           "ocam_imageconverter_2048x1536.txt", "ocam_renmengqisheng_1920x1208.txt",
                                           "ocam_vivekmudgal_640x480.txt"),
                         [](const auto& info) {
                           std::string name = info.param.substr(5, info.param.size() - 9);  // ocam_<name>.txt
                           for (auto& ch : name)
                             if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
                           return name;
                         });

TEST_P(RealOCamFile, ValidFovIsTheRangeTheToolboxFittedInvpolOn) {
  // findinvpoly.m fits invpol on elevations θ ∈ [−π/2, 1.2] where the direct
  // polynomial has one root ρ below the image's half-diagonal: for every file
  // here that ends at the half-diagonal. Computed here from pol alone (bisection
  // on the elevation atan2(pol(ρ), ρ), which increases on these lenses).
  const auto file = test::data_path(GetParam());
  const OCamCamera cam = load_ocam_txt(file);
  const RefModel ref = ref_from(cam);
  auto elevation = [&](double rho) {
    double z = 0;
    for (size_t i = ref.pol.size(); i-- > 0;) z = z * rho + ref.pol[i];
    return std::atan2(z, rho);
  };
  const double half_diagonal = std::hypot(cam.width / 2.0, cam.height / 2.0);
  const double fitted_to_deg = rad_to_deg(std::min(1.2, elevation(half_diagonal)) + kPi / 2);
  // The walk stops within a step of the half-diagonal; the 33-term file's
  // inverse polynomial leaves 0.05 px of the direct one 1.25 px before it
  // (0.04° short, measured).
  EXPECT_NEAR(rad_to_deg(cam.max_angle_rad), fitted_to_deg, 0.1) << GetParam();
}

TEST(OCam, ThirtyThreeTermInversePolynomialOffCentreLoads) {
  // The field report's file (issue 15, item 2): refused before with "inverse
  // polynomial disagrees with the direct one everywhere" (the walk allowed
  // 0.05 px and the printed coefficients put invpol 0.62 px off on the axis).
  const OCamCamera cam = load_ocam_txt(test::data_path("ocam_homing_1024x768.txt"));
  EXPECT_EQ(cam.invpol.size(), 33u);
  EXPECT_EQ(cam.width, 1024);
  EXPECT_EQ(cam.height, 768);
  // Its toolbox range: 135.96° at the half-diagonal (640 px); measured 135.92°.
  EXPECT_GT(rad_to_deg(cam.max_angle_rad), 135.5);
  EXPECT_LT(rad_to_deg(cam.max_angle_rad), 136.0);
  // world2cam of the point 60° off the axis towards +x (column), by hand:
  // θ = −30°, ρ = invpol(θ), col = yc + ρ (native y = X), row = xc + d·ρ.
  const double theta = deg_to_rad(-30.0);
  double rho = 0;
  for (size_t i = cam.invpol.size(); i-- > 0;) rho = rho * theta + cam.invpol[i];
  const auto uv = cam.project(Vec3(std::sin(deg_to_rad(60.0)), 0, std::cos(deg_to_rad(60.0))));
  ASSERT_TRUE(uv);
  EXPECT_NEAR(uv->x(), 456.345673 + rho, 1e-9);
  EXPECT_NEAR(uv->y(), 382.828814 + -0.000625 * rho, 1e-9);
}

TEST(OCam, UnusableFileSaysWhatWasCompared) {
  // The 33-term lens's direct polynomial with another lens's inverse polynomial
  // (the 640x480 viso2 file's): they disagree from the first step.
  const auto dir = test::scratch_dir();
  std::ifstream in(test::data_path("ocam_homing_1024x768.txt"));
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto inv_at = text.find("33 275.736226");
  const auto inv_end = text.find('\n', inv_at);
  text.replace(inv_at, inv_end - inv_at,
               "8 429.030106 210.073626 -47.103376 -69.021889 -208.158118 -229.001725 -107.244699 -18.561481 ");
  std::ofstream(dir / "mismatched.txt") << text;
  try {
    load_ocam_txt(dir / "mismatched.txt");
    FAIL() << "expected an InputError";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_THAT(msg, ::testing::HasSubstr("mismatched.txt"));
    EXPECT_THAT(msg, ::testing::HasSubstr("direct polynomial, 5 terms"));
    EXPECT_THAT(msg, ::testing::HasSubstr("inverse one, 8 terms"));
    EXPECT_THAT(msg, ::testing::HasSubstr("compared rho with invpol(theta(rho))"));
    EXPECT_THAT(msg, ::testing::HasSubstr("half-diagonal (640.0 px)"));
    EXPECT_THAT(msg, ::testing::HasSubstr("stopped at rho = 0.25 px"));
    EXPECT_THAT(msg, ::testing::HasSubstr("px off (allowed"));
  }
}

TEST(Camera, TheCameraCentreIsNotProjectable) {
  // (0, 0, 0) has no direction: OCamCalib's world2cam returns the centre for it
  // (norm 0), which is not a point the lens sees (issue 15, item 8).
  const OCamCamera ocam = load_ocam_txt(test::data_path("ocam_752x480.txt"));
  EXPECT_FALSE(ocam.project(Vec3::Zero()));
  Mat23 j;
  EXPECT_FALSE(ocam.project(Vec3::Zero(), &j));
  EXPECT_FALSE(studio_pinhole().project(Vec3::Zero()));
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  for (const Vec3& p : {Vec3(nan, 0, 1), Vec3(0, 0, inf), Vec3(inf, 0, 1)}) {
    EXPECT_FALSE(ocam.project(p)) << p.transpose();
    EXPECT_FALSE(studio_pinhole().project(p)) << p.transpose();
  }
  // Points on the axis still project to the centre; tiny ones too.
  ASSERT_TRUE(ocam.project(Vec3(0, 0, 1e-300)));
  EXPECT_DOUBLE_EQ(ocam.project(Vec3(0, 0, 1e-300))->x(), ocam.yc);
}

TEST(Camera, ImageCircleBoundsOnlyTheCircleTest) {
  OCamCamera cam = load_ocam_txt(test::data_path("ocam_752x480.txt"));
  const Vec2 inside(cam.yc + 100, cam.xc), outside(cam.yc + 230, cam.xc);
  EXPECT_TRUE(in_image_circle(cam, outside));  // no circle known: no bound
  cam.image_circle = ImageCircle{Vec2(cam.yc, cam.xc), 200.0};
  EXPECT_TRUE(in_image_circle(cam, inside));
  EXPECT_FALSE(in_image_circle(cam, outside));
  EXPECT_TRUE(in_image_circle(studio_pinhole(), outside));
  // The maths of the model is unchanged by it (projection, unprojection).
  EXPECT_TRUE(cam.unproject(outside));
}

TEST(CameraFiles, ImageCircleTravelsThroughTextAndJson) {
  const auto dir = test::scratch_dir();
  OCamCamera cam = load_ocam_txt(test::data_path("ocam_homing_1024x768.txt"));
  cam.image_circle = ImageCircle{Vec2(455.75, 383.25), 371.125};
  save_ocam_txt(cam, dir / "calib_results.txt");
  const OCamCamera back = load_ocam_txt(dir / "calib_results.txt");
  ASSERT_TRUE(back.image_circle);
  EXPECT_EQ(back.image_circle->centre_px, cam.image_circle->centre_px);
  EXPECT_EQ(back.image_circle->radius_px, cam.image_circle->radius_px);
  EXPECT_EQ(back.invpol, cam.invpol);
  save_camera_file({"fisheye", cam, std::nullopt}, dir / "fisheye.json");
  const auto json_back = std::get<OCamCamera>(load_camera_file(dir / "fisheye.json").model);
  ASSERT_TRUE(json_back.image_circle);
  EXPECT_EQ(json_back.image_circle->radius_px, 371.125);
  // A broken circle comment names the file and the line.
  std::ofstream(dir / "calib_results.txt", std::ios::app) << "# egocap:image_circle_px 1 2\n";
  try {
    load_ocam_txt(dir / "calib_results.txt");
    FAIL() << "expected an InputError";
  } catch (const InputError& e) {
    EXPECT_THAT(std::string(e.what()), ::testing::AllOf(::testing::HasSubstr("calib_results.txt: line"),
                                                        ::testing::HasSubstr("egocap:image_circle_px")));
  }
}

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
