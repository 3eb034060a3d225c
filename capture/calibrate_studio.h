#pragma once
// Calibration of the studio's static (pinhole, OpenCV model) cameras.
//
// One camera's intrinsics from board images: detection (capture/detect.h) +
// cv::calibrateCamera (Levenberg–Marquardt on all reprojections). Images where
// the board is not found (or with fewer than min_corners corners) are skipped
// and listed.
//
// The whole ring from a studio_calibration sequence (a board carried through
// the volume, every static camera recording): calibrate_studio(). As MC-Calib
// and Kalibr do, it bootstraps and then refines jointly:
//   1. the board is detected in every view of every frame;
//   2. each camera's intrinsics and its board poses from its own views
//      (cv::calibrateCamera);
//   3. the world frame is the board's pose in the reference frame (default the
//      take's first: the board flat on the floor, StudioCalibrationOptions::
//      world_from_reference_board). Cameras that see it are placed from it;
//      the others through the frames they share with placed cameras, and each
//      frame's board from the placed camera that sees most of it, until no
//      camera or frame is left;
//   4. one Ceres bundle adjustment over every corner of every view: per camera
//      its intrinsics and cam_from_world, per frame world_from_board (the
//      reference frame's is held: the gauge), Huber loss. Views whose RMS is
//      above outlier_view_rms_px and 3x the median are dropped, reported, and
//      the problem solved again. Covariance gives each camera's pose sigma.
// Frames: world (the studio's, z up, metres), board (capture/board.h), cam
// (OpenCV axes); a_from_b maps points of b into a.

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "capture/board.h"
#include "capture/detect.h"
#include "capture/session.h"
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

/// The reference placement of a board laid flat on the floor, printed side up:
/// its pattern's centre at the world origin, its columns (board x) along world
/// x, its rows (board y) along world -y, so board z (into the board) points
/// down. The convention a studio follows for the first frame of its
/// calibration take (the origin mark, the x axis along the floor tape).
Rigid3 floor_world_from_board(const Board& board);

struct StudioCalibrationOptions {
  /// Model terms, min_corners, detector. Radial terms k1, k2 (k3 held at 0):
  /// a studio lens sees ~60 degrees and the take stays in the volume, which
  /// leaves k3 unobservable. Free, it changes the poses little but bends the
  /// model where no board went (synth checkerboard take, seed 2, 60 frames:
  /// worst camera centre 1.28 mm with k3, 1.29 mm without; projections of
  /// the volume's points up to 3.0 px off the true camera's with it, 0.97 px
  /// without).
  IntrinsicsOptions intrinsics = [] {
    IntrinsicsOptions o;
    o.radial_terms = 2;
    return o;
  }();
  /// The frame whose board defines the world, and where that board is in it.
  int reference_frame = 0;
  /// nullopt: floor_world_from_board(the sequence's board).
  std::optional<Rigid3> world_from_reference_board;
  double huber_px = 1.0;            ///< Huber loss scale of the bundle adjustment, pixels
  double outlier_view_rms_px = 1.5; ///< a view above this RMS (and 3x the median) is dropped
  int max_iterations = 200;         ///< Ceres iterations per solve
  int detection_threads = 2;
  int solver_threads = 2;

  void validate(const std::string& where = "studio calibration options") const;
};

/// One camera of the ring, calibrated.
struct StudioCameraResult {
  CameraCalibration calibration;  ///< name, intrinsics, cam_from_world
  PinholeCamera initial;          ///< cv::calibrateCamera on its own views
  double initial_rms_px = 0;      ///< that calibration's RMS
  int views_detected = 0;         ///< frames where the board was found (>= min_corners)
  int views_used = 0;             ///< of those, kept by the bundle adjustment
  int corners_used = 0;
  double rms_px = 0;              ///< reprojection RMS over the used corners
  double sigma_rotation_deg = 0;     ///< 1-sigma of cam_from_world's rotation (largest axis)
  double sigma_translation_mm = 0;   ///< 1-sigma of the camera centre (largest axis)
  struct View {
    int frame = 0, corners = 0;
    double rms_px = 0;
    bool outlier = false;
  };
  std::vector<View> views;  ///< every detected view, frame order
};

struct StudioCalibrationResult {
  std::string sequence;
  int frames_total = 0;
  int frames_posed = 0;  ///< frames whose board the solve placed (seen by a used view)
  int reference_frame = 0;
  Rigid3 world_from_reference_board;
  std::vector<StudioCameraResult> cameras;  ///< the session's static cameras, in order
  std::vector<std::optional<Rigid3>> world_from_board;  ///< per frame; nullopt where unposed
  double rms_px = 0;                         ///< all used corners
  int corners_used = 0;
  int ceres_iterations = 0;
  int outlier_views = 0;

  /// The report (schemas/studio-calibration.schema.json).
  nlohmann::json to_json() const;
  /// A few lines: the take, then one per camera.
  std::string brief() const;
};

/// Calibrates every static camera of `session` from its studio_calibration
/// sequence `sequence` (empty: the session's first). InputError naming the
/// sequence or the camera when: there is no such sequence; a static camera
/// has no view in it or never sees the board; a camera sees it in fewer than
/// 3 frames (its intrinsics); the reference frame's board is seen by no
/// camera; a camera shares no frame with the cameras placed from it.
StudioCalibrationResult calibrate_studio(const Session& session, const std::string& sequence = {},
                                         const StudioCalibrationOptions& options = {});

struct StudioCalibrationFiles {
  std::vector<std::filesystem::path> cameras;  ///< <out>/<camera>.yml, session order
  std::filesystem::path report;                ///< <out>/studio_calibration.json
};

/// Writes each camera's OpenCV FileStorage file (intrinsics and
/// cam_from_world, core/camera_io.h) and the report into `out_dir`; with
/// `update_manifest`, rewrites the session's session.json so that its static
/// cameras name these files.
StudioCalibrationFiles write_studio_calibration(const Session& session, const StudioCalibrationResult& result,
                                                const std::filesystem::path& out_dir, bool update_manifest);

}  // namespace egocap::capture
