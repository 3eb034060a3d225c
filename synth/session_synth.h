#pragma once
// `egocap synth`: writes a complete studio session (manifest + images +
// calibrations + mocap) and its ground truth under `truth/`.
//
// Layout written into the output folder (paths relative to it):
//   session.json                              capture/session.h manifest
//   boards/rig_board.json, boards/calib_board.json
//   boards/studio_board.json                  with a studio_calibration sequence only
//   calibration/static/camNN.yml              OpenCV FileStorage, cam_from_world (rvec/tvec)
//   calibration/fisheye/fisheye_{left,right}.txt   OCamCalib calib_results.txt
//   calibration/rig/rig.json                  schemas/rig.schema.json: the true rig, as a calibrated
//                                             session carries it (calibrate rig --update-session
//                                             replaces it)
//   sequences/<seq>/static/<cam>/%06d.png     capture, hand_eye and studio_calibration sequences
//   sequences/<seq>/fisheye/<cam>/%06d.png
//   sequences/<seq>/mocap.bvh                 capture sequences (mocap.h)
//   truth/studio.json                         schemas/truth-studio.schema.json
//   truth/rig.json                            schemas/rig.schema.json (rig_from_board, rig_from_<camera>)
//   truth/board_from_<fisheye>.json           core rigid_to_json: board→fisheye transforms
//   truth/mocap.json                          schemas/truth-mocap.schema.json (per capture sequence)
//   truth/<seq>/rig_poses.json                schemas/truth-rig-poses.schema.json
//   truth/<seq>/body_poses.json               schemas/truth-body-poses.schema.json
//   truth/<seq>/labels3d.json                 schemas/truth-labels3d.schema.json
//   truth/<seq>/labels2d_<fisheye>.json       schemas/truth-labels2d.schema.json (with --body
//                                             surface also each label's class with the occluders
//                                             grown and shrunk by 1 cm)
//   truth/<seq>/board_corners.json            schemas/truth-board-corners.schema.json
//   truth/studio_calibration/board_poses.json  the take's world_from_board per frame
//   truth/<seq>/alpha_<fisheye>/%06d.png      8-bit, round(255 · alpha)
//   truth/<seq>/garment_<fisheye>/%06d.png    8-bit tracker::Garment ids
// Sequences: one capture sequence per subject (named after the motion, with
// "_sNN" when there are several subjects), then "fisheye_calibration" and
// "hand_eye" (unless calibration_frames = 0), then "studio_calibration" (when
// studio_calibration_frames > 0). SynthOptions::sequences keeps
// only some of those kinds: a kept sequence is byte-identical to the same
// sequence of the full session (each draws from its own random streams).
//
// Determinism: every random choice comes from core/random.h streams of the
// seed, image noise from cv::RNG seeded per (sequence, frame, camera); the same
// options give byte-identical files (PNG; mp4 with --video depends on the codec).
// The folder is written under a temporary name beside the target and renamed
// at the end: a failed run leaves nothing half-written at the target.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <set>
#include <span>
#include <string>
#include <string_view>

#include "synth/mocap.h"
#include "synth/motion.h"
#include "synth/surface_body.h"
#include "synth/views.h"

namespace egocap::synth {

struct SynthOptions {
  std::filesystem::path out_dir;
  bool force = false;             ///< replace a non-empty out_dir
  int frames = 30;                ///< frames per capture sequence
  int calibration_frames = 24;    ///< frames of each calibration sequence (0 = none)
  /// Frames of the studio_calibration sequence: a large board carried through
  /// the volume, seen by the static ring (egocap calibrate studio). 0 (the
  /// default): none, and no boards/studio_board.json.
  int studio_calibration_frames = 0;
  uint64_t seed = 1;
  int cameras = 8;                ///< static cameras
  std::string board = "aprilgrid";  ///< a synth_boards() name: "aprilgrid", "kalibr" (Kalibr-style AprilGrid), "checkerboard"
  std::string motion = "walk";    ///< built-in name; ignored when custom_motion is set
  std::optional<Motion> custom_motion;  ///< e.g. from a BVH file (the CLI builds it)
  std::string custom_motion_name = "bvh";
  int width = 1280, height = 1024;  ///< every camera's resolution
  double noise_sigma = 2.0;       ///< image noise, 8-bit levels
  int subjects = 1;
  bool video = false;             ///< mp4 instead of PNG sequences for the camera views
  double frame_rate_hz = 30.0;
  MocapOptions mocap;             ///< noise_sigma_m is --mocap-noise
  int body_supersampling = 1;
  /// The body of the capture sequences' fisheye views, their alpha/garment
  /// truth and their label visibility: "gaussians" (the tracker's 91-Gaussian
  /// body, tracker/body_model.h) or "surface" (synth/surface_body.h: solid
  /// capsules and ellipsoids, textured, a shape of its own per subject, on the
  /// same skeleton). Static views and the hand-eye sequence keep the Gaussian
  /// body either way. truth/studio.json records it ("body").
  std::string body = "gaussians";
  int num_threads = 0;            ///< renderer threads (0 = all cores)
  bool quiet = false;             ///< no progress output
  /// Kinds of sequence to write: "capture", "fisheye_calibration", "hand_eye",
  /// "studio_calibration" (kSequenceKinds). Empty: all of them (the last only
  /// when studio_calibration_frames > 0). Truth, boards and calibrations are
  /// written whatever is kept.
  std::set<std::string> sequences;

  /// InputError "<where>: <field>: ..." for impossible options.
  void validate(const std::string& where = "synth options") const;
};

/// The sequence kinds SynthOptions::sequences may name, in the order written.
inline constexpr const char* kSequenceKinds[] = {"capture", "fisheye_calibration", "hand_eye", "studio_calibration"};

struct SynthSummary {
  std::filesystem::path session_json;
  int sequences = 0;
  int64_t images_written = 0;
  double seconds = 0;
};


/// Writes the session. InputError when out_dir is a non-empty folder and
/// !force, or options are invalid.
SynthSummary synthesize_session(const SynthOptions& options);

/// The subject's body (shape and colours drawn from the seed), as used by the session.
tracker::BodyModel subject_body(uint64_t seed, int subject_index);

/// The subject's surface body (synth/surface_body.h) on `skeleton` (its
/// subject_body()): shape drawn about its build and clothing over its colours,
/// from the seed's own "surface-subject" stream (the Gaussian draws are untouched).
SurfaceBody surface_subject_body(uint64_t seed, int subject_index, const tracker::BodyModel& skeleton);

/// A board synth prints, chosen by SynthOptions::board: the rig board
/// the studio ring sees, the calibration board the fisheyes see and the
/// large board of the studio calibration take.
struct SynthBoard {
  std::string_view name;  ///< SynthOptions::board's word
  capture::BoardSpec (*rig)();
  capture::BoardSpec (*calibration)();
  capture::BoardSpec (*studio)();
};
/// Every board synth prints: "aprilgrid", "kalibr" (Kalibr's AprilGrid), "checkerboard".
std::span<const SynthBoard> synth_boards();

/// The rig board and calibration board specs of synth_boards()' entry `name`;
/// InputError naming the field `board` for a name it has not.
capture::BoardSpec rig_board_spec(const std::string& name);
capture::BoardSpec calibration_board_spec(const std::string& name);
capture::BoardSpec studio_board_spec(const std::string& name);

/// Where the studio calibration take holds its board in frame `frame`: frame 0
/// flat on the floor at the origin (capture::floor_world_from_board, the world
/// frame's reference), then at random places of the volume (within 1.2 m of
/// its axis, 0.6-1.8 m high), its printed side turned to a new azimuth each
/// frame (the golden angle, so the ring's cameras take turns), tilted up to
/// 35 degrees and rolled up to 30. From stream(seed, "studio-calibration").
Rigid3 studio_calibration_world_from_board(const capture::Board& board, uint64_t seed, int frame);

}  // namespace egocap::synth
