#pragma once
// Fisheye calibration from images: read a folder of images or a video, detect
// the board in each frame, calibrate (capture/ocam_calibration.h).
//
// Detection (checkerboards): OpenCV's classic cv::findChessboardCorners
// (adaptive threshold, normalised image) refined by cv::cornerSubPix with a
// window sized to the local corner spacing (fisheye rims shrink squares), then
// cv::findChessboardCornersSB as the fallback (plain, with a normalised image,
// then on the image upscaled 2x). Corner k of OpenCV's row-major
// order is board corner id k (capture/board.h: id = r·inner_cols + c); a
// half-turn ambiguity of the order is a rigid motion of the board and does not
// change the intrinsics (so symmetric boards, Board::symmetric, are fine here). AprilTag grids need the capture detector.
// Pixels are OpenCV's (centre of the top-left pixel at (0, 0)).

#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "capture/board.h"
#include "capture/ocam_calibration.h"
#include "core/image_circle.h"

namespace egocap::capture {

/// One frame to calibrate from.
struct CalibrationFrame {
  std::string name;  ///< file name, or "<video>#<frame index>"
  cv::Mat gray;      ///< CV_8UC1
};

/// Reads a folder (every .png .jpg .jpeg .bmp .tif .tiff, sorted by name) or a
/// video file (every `video_stride`-th frame). InputError when the path does not
/// exist, holds no images, or the images differ in size.
std::vector<CalibrationFrame> read_calibration_frames(const std::filesystem::path& source, int video_stride = 1);

struct FisheyeDetectionOptions {
  int num_threads = 2;    ///< frames detected in parallel
  bool try_sb = true;     ///< fall back to findChessboardCornersSB when the classic detector fails

  /// Throws InputError("<where>: <field>: ...") when a value makes no sense.
  void validate(const std::string& where = "fisheye detection options") const;
};

/// Detects the board in one frame; empty corners when not found.
BoardObservation detect_calibration_board(const CalibrationFrame& frame, const Board& board,
                                          const FisheyeDetectionOptions& options = {});

struct FisheyeCalibrationResult {
  OCamCalibrationResult result;
  double detection_time_s = 0;
  int num_frames = 0;
  int num_detected = 0;
  /// The lens's image circle as the calibration images show it (core/image_circle.h),
  /// and the angles from the axis the calibrated model gives its rim (when one was seen).
  ImageCircleMeasurement image_circle;
  std::optional<ImageCircleAngles> image_circle_angles;

  /// {"centre_px", "radius_px", "frames", "rim_points", ..., "rim_angle_deg": [min, max],
  ///  "rim_points_beyond_valid_fov"} or {"frames", "why"} when no circle was seen.
  nlohmann::json image_circle_json() const;
  /// The calibration report (OCamCalibrationResult::to_json) with
  /// "detection_time_s" and "image_circle" (image_circle_json) added.
  nlohmann::json to_json() const;
  /// "rms_px … used_images … of … observed_fov_deg …", one line, no newline.
  std::string brief() const;
};

/// Detects the board in every frame and calibrates. Frames without a board are
/// reported with rejection "board not found". The image circle is measured in
/// all the frames (their lit union) and, when one is seen, recorded in the
/// result's camera (OCamCamera::image_circle: saved as a comment in
/// calib_results.txt and in the JSON form). InputError when no frame shows
/// the board, when the board type cannot be detected, or as calibrate_ocam.
FisheyeCalibrationResult calibrate_fisheye_frames(const std::vector<CalibrationFrame>& frames, const Board& board,
                                               const OCamCalibrationOptions& options = {},
                                               const FisheyeDetectionOptions& detection = {});

}  // namespace egocap::capture
