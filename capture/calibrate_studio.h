#pragma once
// Intrinsic calibration of a static (pinhole) camera from board images:
// detection (capture/detect.h) + cv::calibrateCamera (Levenberg–Marquardt on
// all reprojections). Images where the board is not found (or with fewer than
// min_corners corners) are skipped and listed.

#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "capture/board.h"
#include "capture/detect.h"
#include "core/camera.h"

namespace egocap::capture {

struct IntrinsicsOptions {
  bool fix_aspect_ratio = false;  ///< CALIB_FIX_ASPECT_RATIO (fx = fy)
  bool zero_tangential = false;   ///< CALIB_ZERO_TANGENT_DIST
  int radial_terms = 3;           ///< k1..k3 (2: fix k3 = 0)
  int min_corners = 12;           ///< corners an image needs to be used
  DetectorOptions detector;

  /// Throws InputError("<where>: <field>: ...") when a value makes no sense.
  void validate(const std::string& where = "studio intrinsics options") const;
};

struct IntrinsicsResult {
  PinholeCamera camera;
  double rms_px = 0;  ///< cv::calibrateCamera's RMS over all corners
  std::vector<std::filesystem::path> images_used;
  std::vector<std::filesystem::path> images_skipped;  ///< board not found / unreadable
  std::vector<Rigid3> cam_from_board;                 ///< per used image

  /// {"camera": core camera_model_to_json form, "rms_px", "images_used", "images_skipped"}.
  nlohmann::json to_json() const;
  /// "rms_px … images … fx … fy … cx … cy …", one line, no newline.
  std::string brief() const;
};

/// `images`: stored frame paths, stills or "<video>#<frame>" (core/frame_source.h);
/// one that does not read is skipped. InputError when fewer than 3 images show
/// the board or the images disagree in size.
IntrinsicsResult calibrate_intrinsics(const Board& board, const std::vector<std::filesystem::path>& images,
                                      const IntrinsicsOptions& options = {});

}  // namespace egocap::capture
