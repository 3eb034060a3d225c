#pragma once
// Reading and writing camera models in the formats labs actually have.
//
//   *.txt             OCamCalib's calib_results.txt (Scaramuzza toolbox export):
//                     comment lines start with '#'; then the blocks
//                     "N a0 .. aN-1", "M p0 .. pM-1", "xc yc" (row, col, 0-based),
//                     "c d e", "height width" (height first). The valid field of
//                     view is derived on load (OCamCamera::derive_valid_fov,
//                     allowing for the printed precision of the inverse
//                     coefficients). Files written here end with comment lines,
//                     after the last block (where OCamCalib's own reader stops):
//                     "# egocap:max_angle_rad A" (the valid field of view) and,
//                     when known, "# egocap:image_circle_px U V R" (the lens's
//                     image circle, core/camera.h); both are read back.
//   *.json            the workbench's JSON form of either model
//                     (schemas/camera-model.schema.json), optional cam_from_world.
//   *.yml/.yaml/.xml  OpenCV FileStorage, as cv::calibrateCamera users save it:
//                     camera_matrix (3x3), distortion_coefficients (4, 5, 8, 12 or
//                     14 values; only the first 8 may be non-zero), image_width,
//                     image_height; optional extrinsics rvec/tvec or R/T
//                     (cam_from_world, metres).
// Every failure is an InputError naming the file and what was wrong.

#include <filesystem>
#include <string>

#include <nlohmann/json.hpp>

#include "core/camera.h"

namespace egocap {

OCamCamera load_ocam_txt(const std::filesystem::path& path);
/// Writes the toolbox layout with full double precision (loads back exactly).
void save_ocam_txt(const OCamCamera& cam, const std::filesystem::path& path);

nlohmann::json camera_model_to_json(const CameraModel& model);
/// `where` names the source in error messages (file and JSON path).
CameraModel camera_model_from_json(const nlohmann::json& j, const std::string& where);

nlohmann::json rigid_to_json(const Rigid3& t);  ///< {"rotation_wxyz": [...], "translation_m": [...]}
Rigid3 rigid_from_json(const nlohmann::json& j, const std::string& where);

/// Loads any supported camera file (dispatch on the extension).
CameraCalibration load_camera_file(const std::filesystem::path& path);
/// Saves by extension: .txt (OCam only, no extrinsics), .json, .yml/.yaml/.xml (pinhole only).
void save_camera_file(const CameraCalibration& cal, const std::filesystem::path& path);

}  // namespace egocap
