// OCamCalib's sample sets, with their original symmetric checkerboards,
// calibrated with `calibrate fisheye`'s entry point (calibrate_fisheye_frames)
// against OCamCalib's own results on the same photos. Photos and the
// reference figures: tests/capture/data/ocamcalib/README.md (the toolbox
// copy's CalibData_ALL1.mat: OCamCalib v3.0 run with its standard settings,
// 4th-degree polynomial, every image active).
#include <filesystem>

#include <gtest/gtest.h>

#include "capture/board.h"
#include "capture/fisheye_images.h"
#include "tests/test_paths.h"

using namespace egocap;
using namespace egocap::capture;
namespace fs = std::filesystem;

namespace {

struct SampleSet {
  const char* folder;
  int inner_cols, inner_rows;  // both even or both odd: symmetric
  double square_m;
  int images;                  // images OCamCalib used (all of the set)
  double ocam_rms_px;          // OCamCalib's refined RMS (sqrt of mean squared 2-D error)
  double ocam_xc, ocam_yc;     // its centre (row, column; MATLAB's 1-based pixels)
  double max_rms_px;           // ours as measured + 15 % (regression bound)
};

void check_set(const SampleSet& s) {
  const fs::path dir = fs::path(EGOCAP_SOURCE_DIR) / "tests/capture/data/ocamcalib" / s.folder;
  const std::vector<CalibrationFrame> frames = read_calibration_frames(dir);
  ASSERT_EQ(static_cast<int>(frames.size()), s.images) << s.folder;
  BoardSpec spec;
  spec.type = BoardType::checkerboard, spec.inner_cols = s.inner_cols, spec.inner_rows = s.inner_rows;
  spec.square_size_m = s.square_m;
  const Board board = Board::from_spec(spec, std::string(s.folder) + " board");
  ASSERT_TRUE(board.symmetric());
  const FisheyeCalibrationResult run = calibrate_fisheye_frames(frames, board);
  const OCamCalibrationResult& r = run.result;
  const OCamCamera& cam = run.result.camera;
  std::printf("%s (%dx%d inner corners, symmetric): board found in %d of %d images (%.1f s), %d used, RMS %.4f px "
              "(OCamCalib %.4f), centre row %.2f col %.2f (OCamCalib %.2f %.2f, 0-based)\n",
              s.folder, s.inner_cols, s.inner_rows, run.num_detected, run.num_frames, run.detection_time_s,
              r.num_used_images, r.rms_px, s.ocam_rms_px, cam.xc, cam.yc, s.ocam_xc - 1, s.ocam_yc - 1);
  for (const auto& im : r.images)
    if (!im.used) std::printf("  %s not used: %s %s\n", im.image_name.c_str(), im.rejection.c_str(), im.detail.c_str());
  EXPECT_EQ(run.num_detected, s.images) << s.folder << ": every image OCamCalib used must be detected";
  EXPECT_EQ(r.num_used_images, s.images) << s.folder;
  EXPECT_LE(r.rms_px, s.ocam_rms_px) << s.folder;  // no worse than OCamCalib on the same photos
  EXPECT_LE(r.rms_px, s.max_rms_px) << s.folder;
  // Same lens: the centre within a few pixels of OCamCalib's.
  EXPECT_NEAR(cam.xc, s.ocam_xc - 1, 5.0) << s.folder;
  EXPECT_NEAR(cam.yc, s.ocam_yc - 1, 5.0) << s.folder;
}

}  // namespace

// 6 x 8 inner corners (5 x 7 "squares" in OCamCalib's count), 32.5 mm, 1032 x 778 fisheye.
TEST(OCamCalibSamples, Fisheye1SymmetricSixByEight) {
  // Measured: 15 of 15 detected and used, RMS 0.401 px (OCamCalib 0.980; 0.842 with its sub-pixel
  // corners), centre within 3.1 px of OCamCalib's.
  check_set({"Fisheye1", 8, 6, 0.0325, 15, 0.9798, 379.251, 541.668, 0.46});
}

// 7 x 11 inner corners (6 x 10), 30 mm, 752 x 480 catadioptric (OCamCalib's MiniOmni).
TEST(OCamCalibSamples, MiniOmniSymmetricSevenByEleven) {
  // Measured: 15 of 15 detected (4 of them by the normalised / upscaled SB fallbacks) and used,
  // RMS 0.540 px (OCamCalib 0.716; 0.594 with its sub-pixel corners), centre within 0.4 px.
  check_set({"MiniOmni", 11, 7, 0.030, 15, 0.7161, 224.114, 364.722, 0.62});
}
