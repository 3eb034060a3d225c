// OCamCalib calibration (capture/ocam_calibration.h) on synthetic
// correspondences from a known 180° model: the acceptance figures on three
// seeds of 40 views each (tens of seconds: e2e tier, not rerun under the
// sanitizers). The rest of the calibration's tests: ocam_calibration_test.cpp.

#include <cmath>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "capture/ocam_calibration.h"
#include "tests/capture/ocam_test_lens.h"

namespace egocap::capture {
namespace {

using test::aligned_difference;
using test::make_views;
using test::max_projection_difference;
using test::SyntheticSet;
using test::true_fisheye;

// The acceptance numbers, on three seeds.
//
// Why the views matter more than the solver: the first session's design (10 × 7
// board, 0.35–0.8 m, each view 25–45° wide; ViewDesign::small_board()) gave a
// model error of 0.13–0.33 px on seeds 1–5 whatever the solver did — Huber or
// plain least squares (identical to 1e-4 px: at σ = 0.2 px no residual reaches
// the 1 px Huber knee), pol degree 4 or 5 (the true lens is degree 4), measuring
// only inside the convex hulls of the observed boards (within 0.01 px of the
// full grid): its Cramér–Rao bound (Fisher information of the 9 intrinsics with
// the 6 pose parameters of every board marginalised, propagated to a 1° ray grid
// after removing the unobservable rotation) is 0.126–0.142 px RMS with a worst
// ray at 0.20–0.25 px σ, and the fit sits on it (per-axis RMS = σ·sqrt(1 − p/n)).
// Each small board's pose absorbs what its narrow view says about the radial
// profile; 120 such views (8 000 corners) still gave 0.09–0.24 px. Boards that
// span a wide angle each pin it: 14 × 10 at 0.3–0.6 m has a bound of 0.056–0.059
// px RMS at 30 views (measured max 0.067–0.17 px, seeds 1–5; 50 views 0.043–0.10);
// ViewDesign's default 16 × 12 at 0.3–0.6 m, 40 views: measured 0.048 / 0.040 /
// 0.075 px (seeds 1–3) and 0.087 / 0.023 px (seeds 4–5).
constexpr int kViews = 40;
constexpr double kModelBoundPx = 0.1;
TEST(OCamCalibration, RecoversSyntheticFisheyeOnSeveralSeeds) {
  const OCamCamera truth = true_fisheye();
  for (unsigned seed : {1u, 2u, 3u}) {
    SCOPED_TRACE(fmt::format("seed {}", seed));
    const SyntheticSet set = make_views(truth, kViews, seed, 0.2);
    ASSERT_EQ(set.observations.size(), static_cast<size_t>(kViews));
    EXPECT_GT(set.max_angle_rad, deg_to_rad(88.0));  // boards reach the rim of the 180° view
    OCamCalibrationOptions opt;
    opt.num_threads = 2;
    const OCamCalibrationResult res = calibrate_ocam(set.observations, 1280, 1024, opt);
    EXPECT_EQ(res.num_used_images, kViews);
    // σ = 0.2 px per axis: the per-axis RMS of a converged fit is σ·sqrt(1 − params/obs) ≈ 0.2;
    // 0.25 px is the bound (the 2-D RMS, OpenCV's definition, is √2 larger).
    EXPECT_LE(res.rms_per_axis_px, 0.25);
    EXPECT_GT(res.rms_per_axis_px, 0.17);  // not over-fitted: close to the noise level
    EXPECT_NEAR(res.rms_px, res.rms_per_axis_px * std::sqrt(2.0), 1e-12);
    // The linear step alone is already in the right basin (toolbox: ~0.6 px on real data).
    EXPECT_LT(res.linear_rms_px, 5.0);
    EXPECT_NEAR(res.observed_max_angle_rad, set.max_angle_rad, deg_to_rad(0.5));
    EXPECT_GE(res.camera.max_angle_rad, res.observed_max_angle_rad);
    EXPECT_LE(res.invpol_max_error_px, 0.01);
    // The bound on the model itself over the observed field of view,
    // after the rotation of the camera frame that images cannot see (aligned_difference).
    double angle = 0;
    const double diff = aligned_difference(truth, res.camera, res.observed_max_angle_rad, &angle);
    EXPECT_LE(diff, kModelBoundPx) << res.brief();
    EXPECT_LT(angle, deg_to_rad(0.1));  // the unseen rotation is small (≈ 2e-4 rad from d, e ~ 5e-4)
    // Centre within a fraction of a pixel (6 500+ corners pin it down).
    EXPECT_NEAR(res.camera.xc, truth.xc, 0.2);
    EXPECT_NEAR(res.camera.yc, truth.yc, 0.2);
    RecordProperty(fmt::format("seed{}_rms_per_axis_px", seed), fmt::format("{:.4f}", res.rms_per_axis_px));
    RecordProperty(fmt::format("seed{}_max_model_diff_px", seed), fmt::format("{:.4f}", diff));
    std::printf("seed %u: %s; model difference max %.4f px over %.1f deg (aligning rotation %.2e rad, unaligned %.4f px)\n",
                seed, res.brief().c_str(), diff, rad_to_deg(res.observed_max_angle_rad), angle,
                max_projection_difference(truth, res.camera, res.observed_max_angle_rad));
  }
}

}  // namespace
}  // namespace egocap::capture
