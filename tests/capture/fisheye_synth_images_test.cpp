// Fisheye calibration on images rendered by the software studio: `egocap synth`
// writes a fisheye_calibration sequence (the calibration board seen by each rig
// fisheye through the studio's lens, synth/lens.h, anti-aliased, image noise) and
// the true lens as calib_results.txt; detection (AprilTag grid through capture's
// BoardDetector) and calibration run here on those PNGs, and the recovered model
// is compared with the true file on a dense ray grid.
//
// The session is rendered once per egocap binary (tests/capture/synth_util.h).

#include <filesystem>

#include <gtest/gtest.h>

#include "capture/board.h"
#include "capture/fisheye_images.h"
#include "core/camera_io.h"
#include "tests/capture/ocam_test_lens.h"
#include "tests/capture/synth_util.h"

namespace egocap {
namespace {
namespace fs = std::filesystem;

TEST(FisheyeSynthImages, CalibratesTheStudioLensFromRenderedAprilGrids) {
  // 1 capture frame (unused here), 12 calibration frames per fisheye, 640×512:
  // the sequence the demo calibrates from, at half resolution to keep the render short.
  const fs::path root = test::synth_session("aprilgrid", 1, 1, 12, "640x512");
  ASSERT_TRUE(fs::exists(root / "session.json"));
  const Board board = Board::load(root / "boards/calib_board.json");
  for (const std::string cam : {"fisheye_left", "fisheye_right"}) {
    SCOPED_TRACE(cam);
    const auto frames = read_calibration_frames(root / "sequences/fisheye_calibration/fisheye" / cam);
    ASSERT_EQ(frames.size(), 12u);
    const FisheyeCalibrationRun run = calibrate_fisheye_frames(frames, board);
    const auto& rep = run.result.report;
    const OCamCamera truth = load_ocam_txt(root / "calibration/fisheye" / (cam + ".txt"));
    // Detection: views where the board leaves the image circle or is seen edge-on
    // are lost (the detector wants each tag whole); measured 10 of 12 (left), 8 of 12 (right).
    EXPECT_GE(run.num_detected, 7);
    EXPECT_GE(rep.num_used_images, 7);
    // Rendered corners carry detector error (2×2 supersampled edges, noise σ = 2
    // grey levels, AprilTag quads fitted with straight edges on curved images):
    // measured 2-D RMS 0.27 px (left), 0.25 px (right).
    EXPECT_LT(rep.rms_px, 0.4) << rep.brief();
    EXPECT_GT(rep.observed_max_angle_rad, deg_to_rad(80.0));  // boards reach the rim
    EXPECT_EQ(truth.width, 640);
    EXPECT_EQ(run.result.camera.width, 640);
    // Model vs truth over the observed field of view. 12 views of a 0.42 × 0.35 m
    // board at 0.45–0.85 m carry far less information than the 50 wide views of
    // ocam_calibration_test (the bound there is the data's, not the solver's;
    // see RecoversSyntheticFisheyeOnSeveralSeeds): measured 0.52 px over the 96°
    // observed (0.31 px to 60°) left, 0.65 px over 95° (0.63 px to 60°) right, from
    // 420 / 404 corners. The bound is 1.5× the worst measured: this checks the
    // image path end to end, the 0.1 px accuracy needs the richer views.
    const double diff = test::aligned_difference(truth, run.result.camera, rep.observed_max_angle_rad);
    const double diff60 = test::aligned_difference(truth, run.result.camera, deg_to_rad(60.0));
    EXPECT_LT(diff, 1.0) << rep.brief();
    EXPECT_LT(diff60, 1.0) << rep.brief();
    std::printf("%s: %s; model vs truth max %.3f px over %.1f deg, %.3f px to 60 deg\n", cam.c_str(),
                rep.brief().c_str(), diff, rad_to_deg(rep.observed_max_angle_rad), diff60);
  }
}

}  // namespace
}  // namespace egocap
