// OCamCalib calibration (capture/ocam_calibration.h) on synthetic correspondences
// from a known 180° model: accuracy, the report, bad input, save/load.

#include "capture/ocam_calibration.h"
#include "tests/test_paths.h"

#include <filesystem>
#include <random>

#include <gtest/gtest.h>

#include "core/camera_io.h"
#include "tests/capture/ocam_test_lens.h"
#include "core/error.h"

namespace egocap::capture {
namespace {

using test::aligned_difference;
using test::make_views;
using test::SyntheticSet;
using test::true_fisheye;

TEST(OCamCalibration, TrueModelIsA180DegreeLens) {
  const OCamCamera truth = true_fisheye();
  EXPECT_LT(truth.pol[0], 0);
  EXPECT_GT(truth.max_angle_rad, deg_to_rad(95.0));  // derive_valid_fov: valid beyond 90°
  const auto rim = project_direct(truth, Vec3(1, 0, 0));  // 90° off axis
  ASSERT_TRUE(rim);
  EXPECT_NEAR((*rim - Vec2(truth.yc, truth.xc)).norm(), 490, 15);
}

TEST(OCamCalibration, NoiseFreeDataIsRecoveredExactly) {
  const OCamCamera truth = true_fisheye();
  const SyntheticSet set = make_views(truth, 12, 7, 0.0);
  const OCamCalibrationResult res = calibrate_ocam(set.observations, 1280, 1024);
  // Exact data: the only error left is the inverse polynomial's ≤ 0.01 px.
  EXPECT_LT(res.rms_px, 0.012);
  EXPECT_LT(aligned_difference(truth, res.camera, res.observed_max_angle_rad), 0.02);
  // The roll gauge moves d and e along d − e; d + c·e is fixed to first order.
  EXPECT_NEAR(res.camera.d + res.camera.c * res.camera.e, truth.d + truth.c * truth.e, 2e-5);
  EXPECT_NEAR(res.camera.c, truth.c, 1e-4);
}

TEST(OCamCalibration, ReportsRejectedImagesAndWhy) {
  const OCamCamera truth = true_fisheye();
  SyntheticSet set = make_views(truth, 14, 11, 0.2);
  // Image 3: only 5 corners. Image 5: a wrong corner order (shuffled ids) — an outlier.
  set.observations[3].corners_px.resize(5);
  set.observations[3].points_in_board.resize(5);
  std::mt19937 rng(5);
  auto& bad = set.observations[5];
  std::shuffle(bad.points_in_board.begin(), bad.points_in_board.begin() + 6, rng);
  const OCamCalibrationResult res = calibrate_ocam(set.observations, 1280, 1024);
  ASSERT_EQ(res.images.size(), 14u);
  EXPECT_FALSE(res.images[3].used);
  EXPECT_EQ(res.images[3].rejection, "too few corners");
  EXPECT_FALSE(res.images[5].used);
  EXPECT_EQ(res.images[5].rejection, "outlier");
  EXPECT_EQ(res.num_used_images, 12);
  EXPECT_LE(res.rms_per_axis_px, 0.25);
  const nlohmann::json j = res.to_json();
  EXPECT_EQ(j["images"][3]["rejection"], "too few corners");
  EXPECT_EQ(j["images"][5]["rejection"], "outlier");
  EXPECT_TRUE(j["images"][0]["used"].get<bool>());
  EXPECT_NEAR(j["rms_px"].get<double>(), res.rms_px, 1e-12);
  EXPECT_GT(j["observed_max_angle_deg"].get<double>(), 80.0);
}

TEST(OCamCalibration, TooFewImagesSaysWhatIsNeeded) {
  const OCamCamera truth = true_fisheye();
  SyntheticSet set = make_views(truth, 2, 3, 0.2);
  try {
    calibrate_ocam(set.observations, 1280, 1024);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("need at least 3"), std::string::npos) << e.what();
  }
  EXPECT_THROW(calibrate_ocam({}, 1280, 1024), InputError);
}

TEST(OCamCalibration, FrontoParallelViewsAreDegenerate) {
  const OCamCamera truth = true_fisheye();
  const SyntheticSet set = make_views(truth, 10, 4, 0.2, /*fronto_parallel=*/true);
  ASSERT_EQ(set.observations.size(), 10u);
  try {
    calibrate_ocam(set.observations, 1280, 1024);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("fronto-parallel"), std::string::npos) << msg;
    EXPECT_NE(msg.find("tilted"), std::string::npos) << msg;
  }
}

TEST(OCamCalibration, BadCorrespondencesAreInputErrors) {
  const OCamCamera truth = true_fisheye();
  SyntheticSet set = make_views(truth, 4, 3, 0.2);
  set.observations[1].points_in_board.pop_back();
  EXPECT_THROW(calibrate_ocam(set.observations, 1280, 1024), InputError);
  set = make_views(truth, 4, 3, 0.2);
  set.observations[0].points_in_board[0].z() = 0.01;
  EXPECT_THROW(calibrate_ocam(set.observations, 1280, 1024), InputError);
  EXPECT_THROW(calibrate_ocam(set.observations, 0, 1024), InputError);
  OCamCalibrationOptions opt;
  opt.pol_degree = 1;
  EXPECT_THROW(opt.validate(), InputError);
}

TEST(OCamCalibration, WrittenFileLoadsBackExactly) {
  const OCamCamera truth = true_fisheye();
  const SyntheticSet set = make_views(truth, 12, 9, 0.2);
  const OCamCamera cam = calibrate_ocam(set.observations, 1280, 1024).camera;
  const auto dir = std::filesystem::path(EGOCAP_TEST_TMP) / "fisheye_calibration" / "save_load";
  std::filesystem::create_directories(dir);
  save_ocam_txt(cam, dir / "calib_results.txt");
  const OCamCamera back = load_ocam_txt(dir / "calib_results.txt");
  EXPECT_EQ(back.width, cam.width);
  EXPECT_EQ(back.height, cam.height);
  EXPECT_EQ(back.pol, cam.pol);
  EXPECT_EQ(back.invpol, cam.invpol);
  EXPECT_EQ(back.xc, cam.xc);
  EXPECT_EQ(back.yc, cam.yc);
  EXPECT_EQ(back.c, cam.c);
  EXPECT_EQ(back.d, cam.d);
  EXPECT_EQ(back.e, cam.e);
  // The file has no field-of-view line; the loader derives it from the
  // polynomials, which agree to 0.05 px at least as far as our fitted range.
  EXPECT_GE(back.max_angle_rad, cam.max_angle_rad - deg_to_rad(0.5));
}

TEST(OCamCalibration, InversePolynomialMeetsItsTolerance) {
  OCamCamera cam = true_fisheye();
  for (double tol : {0.01, 0.001}) {
    const double err = fit_inverse_polynomial(cam, deg_to_rad(100.0), tol);
    EXPECT_LE(err, tol);
    // Independent check through core's world2cam against the exact projection.
    double worst = 0;
    for (double a = 0; a <= deg_to_rad(100.0); a += deg_to_rad(0.05)) {
      const Vec3 ray(std::sin(a), 0.3 * std::sin(a), std::cos(a));
      worst = std::max(worst, (*cam.project(ray) - *project_direct(cam, ray)).norm());
    }
    EXPECT_LE(worst, tol * 1.1);  // the affine map scales ρ by up to ~1.001
  }
  EXPECT_NEAR(cam.max_angle_rad, deg_to_rad(100.0), 1e-12);
}

}  // namespace
}  // namespace egocap::capture
