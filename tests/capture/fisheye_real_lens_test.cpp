// OCamCalib calibration on a real lens: Debian opencv-doc's left01..14.jpg
// (640×480, 9×6 inner corners, 25 mm squares; left10 is not shipped), the
// photos behind OpenCV's left_intrinsics.yml (RMS 0.393 px, 13 views, fixed
// aspect ratio). Licence: OpenCV's sample data (BSD/Apache, opencv-doc).

#include <filesystem>

#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "capture/fisheye_images.h"
#include "core/camera_io.h"
#include "core/error.h"
#include "tests/test_paths.h"

namespace egocap::capture {
namespace {
namespace fs = std::filesystem;

const fs::path kData = "/usr/share/doc/opencv-doc/examples/data";

std::vector<CalibrationFrame> left_frames() {
  std::vector<CalibrationFrame> frames;
  for (int i = 1; i <= 14; ++i) {
    const fs::path p = kData / fmt::format("left{:02d}.jpg", i);
    if (!fs::exists(p)) continue;
    frames.push_back({p.filename().string(), cv::imread(p.string(), cv::IMREAD_GRAYSCALE)});
  }
  return frames;
}

Board opencv_sample_board() {
  BoardSpec spec;
  spec.type = BoardType::checkerboard;
  spec.inner_cols = 9;
  spec.inner_rows = 6;
  spec.square_size_m = 0.025;
  return Board::from_spec(spec);
}

TEST(FisheyeRealLens, OpenCvLeftImagesCalibrateAsWellAsOpenCv) {
  const auto frames = left_frames();
  if (frames.size() < 13) GTEST_SKIP() << "opencv-doc sample images not installed in " << kData;
  const Board board = opencv_sample_board();
  const FisheyeCalibrationResult run = calibrate_fisheye_frames(frames, board);
  const auto& rep = run.result;
  EXPECT_EQ(run.num_detected, 13);
  EXPECT_EQ(rep.num_used_images, 13);
  // OpenCV's shipped calibration of these photos: RMS 0.393 px (2-D RMS, the
  // same definition as rep.rms_px). The OCam model must do no worse.
  EXPECT_LE(rep.rms_px, 0.393) << rep.brief();
  // A normal lens: roughly a 60° diagonal field of view, centre near the image centre.
  EXPECT_GT(rad_to_deg(rep.observed_max_angle_rad), 20.0);
  EXPECT_LT(rad_to_deg(rep.observed_max_angle_rad), 40.0);
  // OpenCV's own principal point (cx 342.3, cy 235.6) within a few pixels.
  EXPECT_NEAR(run.result.camera.yc, 342.3, 6.0);
  EXPECT_NEAR(run.result.camera.xc, 235.6, 6.0);
  // |a0| is the focal length in pixels on the axis (OpenCV: 535.9).
  EXPECT_NEAR(-run.result.camera.pol[0], 535.9, 10.0);

  // For context: OpenCV's pinhole fit on the very same corners (fixed aspect
  // ratio, 5 distortion terms, as left_intrinsics.yml).
  std::vector<std::vector<cv::Point3f>> obj;
  std::vector<std::vector<cv::Point2f>> img;
  for (const auto& f : frames) {
    const BoardObservation o = detect_calibration_board(f, board);
    if (o.corners_px.empty()) continue;
    obj.emplace_back();
    img.emplace_back();
    for (size_t i = 0; i < o.corners_px.size(); ++i) {
      obj.back().emplace_back(o.points_in_board[i].x(), o.points_in_board[i].y(), 0.f);
      img.back().emplace_back(o.corners_px[i].x(), o.corners_px[i].y());
    }
  }
  cv::Mat K = cv::Mat::eye(3, 3, CV_64F), dist;
  std::vector<cv::Mat> rv, tv;
  const double cv_rms = cv::calibrateCamera(obj, img, frames.front().gray.size(), K, dist, rv, tv,
                                            cv::CALIB_FIX_ASPECT_RATIO);
  std::printf("OCam model: %s\nOpenCV pinhole on the same corners: RMS %.4f px\n", rep.brief().c_str(), cv_rms);
  RecordProperty("ocam_rms_px", fmt::format("{:.4f}", rep.rms_px));
  RecordProperty("opencv_rms_px", fmt::format("{:.4f}", cv_rms));
  EXPECT_LE(rep.rms_px, cv_rms + 0.02);

  // Writes and loads back exactly.
  const auto dir = fs::path(EGOCAP_TEST_TMP) / "fisheye_calibration" / "real_lens";
  fs::create_directories(dir);
  save_ocam_txt(run.result.camera, dir / "calib_results.txt");
  const OCamCamera back = load_ocam_txt(dir / "calib_results.txt");
  EXPECT_EQ(back.pol, run.result.camera.pol);
  EXPECT_EQ(back.invpol, run.result.camera.invpol);
}

TEST(FisheyeRealLens, ABoardNeverFoundSaysWhatToCheck) {
  const auto frames = left_frames();
  if (frames.size() < 13) GTEST_SKIP() << "opencv-doc sample images not installed in " << kData;
  BoardSpec spec;
  spec.type = BoardType::checkerboard;
  spec.inner_cols = 7;  // wrong size: the printed board has 9 × 6 inner corners
  spec.inner_rows = 4;
  spec.square_size_m = 0.025;
  const std::vector<CalibrationFrame> some(frames.begin(), frames.begin() + 3);
  FisheyeDetectionOptions det;
  det.try_sb = false;
  try {
    calibrate_fisheye_frames(some, Board::from_spec(spec), {}, det);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("not found in any of the 3 images"), std::string::npos) << e.what();
  }
}

TEST(FisheyeRealLens, MissingFolderIsAnInputError) {
  EXPECT_THROW(read_calibration_frames("/nonexistent/fisheye/images"), InputError);
  const auto empty = fs::path(EGOCAP_TEST_TMP) / "fisheye_calibration" / "empty_dir";
  fs::create_directories(empty);
  EXPECT_THROW(read_calibration_frames(empty), InputError);
}

}  // namespace
}  // namespace egocap::capture
