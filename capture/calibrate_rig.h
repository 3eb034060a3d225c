#pragma once
// `egocap calibrate rig`: where each fisheye camera sits relative to the rig
// board (board_from_camera), from a hand–eye sequence — a static calibration
// board seen by the fisheye cameras while the static ring sees the rig board.
//
// Unknowns: X_c = board_from_camera for each fisheye c (what we want),
// Z = world_from_calibration_board (the static board's place in the studio),
// and W_i = world_from_board (the rig board) at every frame i used.
// Per frame i and camera c:   Z = W_i · X_c · camera_from_calibration_board_i.
//
//  1. Measurements: W_i from the rig-pose solver (capture/rig_pose.h) over the
//     static views; camera_from_calibration_board_i from the calibration
//     board's corners in fisheye c, by planar PnP on rays (core unproject; the
//     rays are rotated so their mean is the optical axis, then cv::solvePnP
//     IPPE on the normalised coordinates; of the two planar solutions the one
//     with the smaller reprojection error through the fisheye model wins).
//  2. Closed form: cv::calibrateRobotWorldHandEye (Shah's method) per camera,
//     with gripper = rig board, robot base = studio world, target = the
//     calibration board: cTw = camera_from_calib_i, gTb = W_i⁻¹; its outputs
//     are cTg = X_c⁻¹ and wTb = Z⁻¹. Z is averaged over the cameras.
//  3. One Ceres problem over raw reprojection errors, Huber loss:
//     every calibration-board corner in every fisheye (through its model —
//     OCamCalib or pinhole, core/camera.h, with core's analytic Jacobian), and
//     jointly every rig-board corner in every static view the rig-pose solver
//     kept (pinhole, core's project_pinhole); parameters X_c, Z and all
//     W_i (the rig poses are re-estimated, not fixed). The studio cameras fix
//     the world frame: no gauge freedom.
//  4. Outliers: a fisheye frame whose RMS exceeds outlier_frame_rms_px (and
//     3x the camera's median) is dropped and the problem solved again, worst
//     first, at most max_outlier_rounds times. Per-camera RMS, per-frame RMS
//     and the dropped frames are reported.
// Units: metres, radians, pixels (OpenCV convention).
//
// Bad input (InputError naming the sequence/camera): no hand_eye sequence, no
// static or fisheye views, no frame where the static ring sees the rig board
// and a fisheye sees the calibration board, fewer than min_frames such frames
// for a camera, rotations without two independent axes of at least
// min_rotation_spread_deg (a hand–eye needs turns about two axes).

#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "capture/board.h"
#include "capture/rig_pose.h"
#include "capture/session.h"
#include "capture/track.h"
#include "core/camera.h"

namespace egocap::capture {

/// One frame of a hand–eye sequence as measured.
struct HandEyeFrame {
  int frame = -1;
  /// Rig-board corners in the static views the rig-pose solver kept
  /// (ViewObservations::view indexes HandEyeProblem::static_views).
  std::vector<ViewObservations> static_observations;
  /// The rig-pose solver's world_from_board; nullopt when it found none.
  std::optional<Rigid3> world_from_board;
  storage::RigPoseStatus rig_status = storage::RigPoseStatus::kMissing;
  /// Calibration-board corners per fisheye camera name (empty: not found).
  std::map<std::string, std::vector<CornerObservation>> fisheye_corners;
};

struct HandEyeFisheye {
  std::string name;
  CameraModel model;
};

/// Everything the solver needs, independent of files (tests build it directly).
struct HandEyeProblem {
  HandEyeProblem(Board rig, Board calibration) : rig_board(std::move(rig)), calibration_board(std::move(calibration)) {}
  std::string sequence = "hand_eye";
  Board rig_board;
  Board calibration_board;
  std::vector<StaticView> static_views;
  std::vector<HandEyeFisheye> fisheyes;
  std::vector<HandEyeFrame> frames;
};

struct RigCalibrationOptions {
  TrackOptions track;    ///< rig-board detection and pose in the static views
  double huber_px = 1.0;
  /// A fisheye frame above this RMS (px) and above 3x its camera's median is
  /// an outlier. Good frames of synth's studio sit at 0.1-0.5 px.
  double outlier_frame_rms_px = 2.0;
  int max_outlier_rounds = 5;
  int min_frames = 3;               ///< usable frames per fisheye (the closed form needs 3)
  int min_fisheye_corners = 8;      ///< calibration-board corners for a fisheye frame to count
  /// Rotation diversity: the second-largest RMS spread (degrees) of the rig
  /// board's rotations about their principal axes.
  double min_rotation_spread_deg = 2.0;
  int max_iterations = 100;  ///< Ceres iterations per solve (step 3)
  int num_threads = 2;       ///< Ceres threads (step 3)

  /// Throws InputError("<where>: <field>: ...") when a value makes no sense
  /// (the tracking options as "<where>: track: ...").
  void validate(const std::string& where = "rig calibration options") const;
};

struct FisheyeFrameResidual {
  int frame = -1;
  int corners = 0;
  double rms_px = 0;
  bool outlier = false;
};

struct FisheyeRigCalibration {
  std::string camera;
  Rigid3 board_from_camera;          ///< refined
  Rigid3 board_from_camera_initial;  ///< closed form (calibrateRobotWorldHandEye)
  int frames_used = 0;
  int corners_used = 0;
  double rms_px = 0;   ///< over the corners of the frames used
  /// 1-sigma totals from the Ceres covariance of X_c (scaled by the residual
  /// variance): sqrt(trace Σ_rot), sqrt(trace Σ_t); 0 when unavailable.
  double sigma_rotation_rad = 0, sigma_translation_m = 0;
  std::vector<FisheyeFrameResidual> frames;  ///< every frame the camera saw the board in (with a rig pose)
};

struct RigCalibrationResult {
  std::string sequence;
  std::vector<FisheyeRigCalibration> cameras;
  Rigid3 world_from_calibration_board;
  int frames_total = 0;
  int frames_with_rig_pose = 0;
  double static_rms_px = 0;  ///< rig-board corners in the static views, after the joint solve
  int static_corners = 0;
  Vec3 rotation_spread_deg = Vec3::Zero();  ///< RMS spread about the principal axes, largest first
  int ceres_iterations = 0;

  /// The report (schemas/rig-calibration.schema.json).
  nlohmann::json to_json() const;
  /// One line for the sequence, one per camera (its outlier frames), each ending in a newline.
  std::string brief() const;
};

/// camera_from_board from board corners seen through any core camera model
/// (planar PnP on rays, step 1 above); nullopt with fewer than 4 usable corners.
std::optional<Rigid3> ray_pnp(const CameraModel& camera, const Board& board,
                              const std::vector<CornerObservation>& corners);

/// Solves a problem (steps 2-4 above). InputError for the bad inputs above.
RigCalibrationResult solve_rig_calibration(const HandEyeProblem& problem, const RigCalibrationOptions& options = {});

/// Reads the session's hand_eye sequence `sequence` (empty: the session's
/// first hand_eye sequence): rig-board detection and pose in the static views
/// (RigTracker), calibration-board detection in each fisheye view
/// (BoardDetector), fisheye models from the session's fisheye calibration
/// files. Progress: a core Progress bar (silenced by Progress::set_enabled(false)).
HandEyeProblem read_hand_eye_problem(const Session& session, const std::string& sequence,
                                     const RigCalibrationOptions& options = {});

/// read_hand_eye_problem + solve_rig_calibration.
RigCalibrationResult calibrate_rig(const Session& session, const std::string& sequence,
                                   const RigCalibrationOptions& options = {});

struct RigCalibrationFiles {
  std::map<std::string, std::filesystem::path> board_from_camera;  ///< per camera: core rigid_to_json file
  std::filesystem::path rig;     ///< schemas/rig.schema.json
  std::filesystem::path report;  ///< schemas/rig-calibration.schema.json
};

/// Writes into out_dir: board_from_<camera>.json (core rigid_to_json, what the
/// manifest's fisheye board_from_camera names), rig.json (schemas/rig.schema.json:
/// rig_from_board kept from the session's rig file — the rig frame is a
/// design choice the hand–eye cannot see — and rig_from_camera =
/// rig_from_board · board_from_camera) and
/// rig_calibration.json (the report). With update_manifest, session.json is
/// rewritten to name them (fisheye board_from_camera and rig), so that ingest,
/// track-rig and annotate use the calibrated rig.
///
/// Without a rig file, the rig frame has the board's axes and its origin
/// midway between the fisheye cameras' centres (default_rig_from_board). The
/// origin matters: register-mocap interpolates the rig's poses between video
/// frames about it, and the nearer it is to the head the less that moves the
/// head (the board, 0.4 m from it, doubled the world's error: 2.0 against
/// 1.0 mm on synth seed 1).
RigCalibrationFiles write_rig_calibration(const Session& session, const RigCalibrationResult& result,
                                          const std::filesystem::path& out_dir, bool update_manifest);

/// The rig frame of a session with no rig file: the board's axes, the origin
/// midway between the cameras' centres (board_from_camera translations).
Rigid3 default_rig_from_board(const RigCalibrationResult& result);

}  // namespace egocap::capture
