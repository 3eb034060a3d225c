// Fisheye calibration on images rendered by the software studio: `egocap synth`
// writes a fisheye_calibration sequence (the calibration board seen by each rig
// fisheye through the studio's lens, synth/lens.h, anti-aliased, image noise) and
// the true lens as calib_results.txt; detection (AprilTag grid through capture's
// BoardDetector) and calibration run here on those PNGs, and the recovered model
// is compared with the true file on a dense ray grid. The detected corners are
// also compared with truth/fisheye_calibration/board_corners.json (the corners
// projected through the true lens).
//
// The session is rendered once per renderer source state (tests/capture/fisheye_synth_util.h).

#include <filesystem>

#include <gtest/gtest.h>

#include "capture/board.h"
#include "capture/detect.h"
#include "capture/fisheye_images.h"
#include "core/camera_io.h"
#include "tests/capture/fisheye_synth_util.h"
#include "tests/capture/ocam_test_lens.h"

namespace egocap::capture {
namespace {
namespace fs = std::filesystem;

// synth's fisheye_calibration sequence at the studio's resolution: 40 frames
// (the board staged for each lens in turn; most frames show it to both).
constexpr int kImagesCalibFrames = test::kFisheyeFixtureFrames;
constexpr const char* kImagesResolution = "1280x1024";

fs::path session() { return test::fisheye_synth_session(1, kImagesResolution); }

std::vector<double> corner_errors(const std::vector<CalibrationFrame>& frames, const std::vector<test::TrueCorners>& truth,
                                  BoardDetector& det, int* unmatched) {
  std::vector<double> err;
  for (size_t f = 0; f < frames.size(); ++f)
    for (const CornerObservation& c : det.detect(frames[f].gray).corners) {
      const auto it = truth[f].find(c.corner_id);
      if (it == truth[f].end()) ++*unmatched;
      else err.push_back((c.uv_px - it->second).norm());
    }
  return err;
}

TEST(FisheyeSynthImages, DetectedCornersMatchTheTrueProjections) {
  const fs::path root = session();
  ASSERT_TRUE(fs::exists(root / "session.json"));
  const Board board = Board::load(root / "boards/calib_board.json");
  const std::string cam = "fisheye_left";
  const auto frames = read_calibration_frames(root / "sequences/fisheye_calibration/fisheye" / cam);
  const auto truth = test::truth_board_corners(root, "fisheye_calibration", "fisheye_views", cam);
  ASSERT_EQ(frames.size(), truth.size());
  DetectorOptions raw_opt;
  raw_opt.refine_tag_edges = false;
  raw_opt.refine_tag_model = false;
  DetectorOptions ref_opt;
  ref_opt.refine_tag_edges = true;
  ref_opt.refine_tag_model = false;  // fisheye: curved edges (fisheye calibration's settings, capture/aprilgrid_detector.cpp)
  BoardDetector raw(board, raw_opt), refined(board, ref_opt);
  int unmatched_raw = 0, unmatched = 0;
  const auto before = test::percentiles(corner_errors(frames, truth, raw, &unmatched_raw));
  const auto after = test::percentiles(corner_errors(frames, truth, refined, &unmatched));
  std::printf("%s corners vs truth: AprilTag median %.3f p95 %.3f max %.3f px (%zu); edge-refined median %.3f p95 %.3f "
              "max %.3f px (%zu)\n",
              cam.c_str(), before.median, before.p95, before.max, before.count, after.median, after.p95, after.max,
              after.count);
  EXPECT_EQ(unmatched, 0);  // every reported corner is a visible true corner
  EXPECT_GT(after.count, 3000u);
  EXPECT_EQ(after.count, before.count);  // refinement never drops a corner
  // Measured (fisheye_left, 36 views, 5492 corners): AprilTag median 0.268 p95 1.02 px;
  // edge-refined median 0.042 p95 0.177 px. Bounds with ~1.7-2× margin.
  EXPECT_LT(after.median, 0.1);
  EXPECT_LT(after.p95, 0.3);
  EXPECT_LT(after.median, 0.7 * before.median);
}

TEST(FisheyeSynthImages, CalibratesTheStudioLensFromRenderedAprilGrids) {
  const fs::path root = session();
  ASSERT_TRUE(fs::exists(root / "session.json"));
  const Board board = Board::load(root / "boards/calib_board.json");
  for (const std::string cam : {"fisheye_left", "fisheye_right"}) {
    SCOPED_TRACE(cam);
    const auto frames = read_calibration_frames(root / "sequences/fisheye_calibration/fisheye" / cam);
    ASSERT_EQ(frames.size(), static_cast<size_t>(kImagesCalibFrames));
    OCamCalibrationOptions opt;
    opt.num_threads = 2;
    const FisheyeCalibrationResult run = calibrate_fisheye_frames(frames, board, opt);
    const auto& rep = run.result;
    const OCamCamera truth = load_ocam_txt(root / "calibration/fisheye" / (cam + ".txt"));
    // Measured 36 / 37 of the 40 frames detected and used (left / right): a
    // loss of three or more frames is a regression.
    EXPECT_GE(run.num_detected, 34);
    EXPECT_GE(rep.num_used_images, 34);
    EXPECT_LT(rep.rms_per_axis_px, 0.25) << rep.brief();
    EXPECT_GT(rep.observed_max_angle_rad, deg_to_rad(80.0));  // boards reach the rim
    EXPECT_EQ(run.result.camera.width, 1280);
    const double diff = test::aligned_difference(truth, run.result.camera, rep.observed_max_angle_rad);
    const double diff60 = test::aligned_difference(truth, run.result.camera, deg_to_rad(60.0));
    // Measured with the edge-refined corners: 0.089 px over 102° (left), 0.053 px
    // over 102° (right); RMS 0.18 / 0.16 px (2-D). Issue 5's 0.1 px is for
    // σ = 0.2 px corners (fisheye_synth_calibration_test.cpp); here the detector's
    // own error (outliers to 5 px at the rim) is in the data: 0.15 px bound.
    EXPECT_LT(diff, 0.15) << rep.brief();
    EXPECT_LT(diff60, 0.15) << rep.brief();
    // What the images show of the lens (issue 15, item 11): synth renders no ray
    // beyond the true lens's valid field of view, so they are lit out to the
    // circle of radius max_rho_px about its distortion centre (the affine terms,
    // < 6e-4, make that rim an ellipse to within 0.4 px; the circle is clipped
    // by the image's top and bottom). Recorded with the calibrated camera.
    ASSERT_TRUE(run.image_circle.circle) << run.image_circle.why;
    EXPECT_NEAR(run.image_circle.circle->radius_px, truth.max_rho_px(), 1.5);
    EXPECT_NEAR(run.image_circle.circle->centre_px.x(), truth.yc, 1.5);
    EXPECT_NEAR(run.image_circle.circle->centre_px.y(), truth.xc, 1.5);
    ASSERT_TRUE(run.result.camera.image_circle);
    EXPECT_EQ(run.result.camera.image_circle->radius_px, run.image_circle.circle->radius_px);
    std::printf("%s: %d of %d detected; %s; model vs truth max %.3f px over %.1f deg, %.3f px to 60 deg; %s (true "
                "rim %.2f px)\n",
                cam.c_str(), run.num_detected, run.num_frames, rep.brief().c_str(), diff,
                rad_to_deg(rep.observed_max_angle_rad), diff60, run.image_circle.brief().c_str(), truth.max_rho_px());
  }
}

}  // namespace
}  // namespace egocap::capture
