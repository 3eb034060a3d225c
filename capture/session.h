#pragma once
// A studio recording session on disk: a folder with `session.json`
// (schemas/session-manifest.schema.json, which holds the fields and their
// meaning; what the schema cannot say is below).
//
// Paths: in the file they are relative to the session folder. read_session()
// returns them ABSOLUTE (root / relative) and checks that every referenced
// file exists; write_session() writes them relative to the target folder
// (paths already relative are written unchanged, absolute paths below the
// folder are made relative).
//
// Frames: frame i (0-based) of a sequence has timestamp i / frame_rate_hz
// seconds in every camera. For an image view, frame i is the file
// printf(images, first_index + i); for a video view, the i-th decoded frame.
// Missing frame files are NOT an error here (ingest records them per frame).

#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "storage/vocabulary.h"

namespace egocap::capture {

struct SessionSubject {
  std::string id;
  std::string split = "train";  ///< "train" | "validation"
};

struct SessionStaticCamera {
  std::string name;
  /// OpenCV YAML/XML or camera JSON, with cam_from_world. Absent until the
  /// studio is calibrated (`egocap calibrate studio SESSION --update-session`
  /// writes it); ingest needs it.
  std::optional<std::filesystem::path> calibration;
};

struct SessionFisheyeCamera {
  std::string name;
  /// OCamCalib calib_results.txt or camera JSON. Absent until the lens is
  /// calibrated (`egocap calibrate fisheye --update-session SESSION --camera
  /// NAME` writes it); ingest needs it.
  std::optional<std::filesystem::path> calibration;
  /// Optional JSON file with the rigid transform board_from_camera
  /// (core rigid_to_json layout).
  std::optional<std::filesystem::path> board_from_camera;
  /// Optional: the lens's full field of view, degrees (190 = 95° from the axis),
  /// as its maker states it; ingest bounds the lens file's valid field of view by it.
  std::optional<double> field_of_view_deg = std::nullopt;
};

/// Where one camera's frames of one sequence live: exactly one of images/video
/// (the manifest's words; core's FrameSource, core/frame_source.h, reads them
/// and names their stored paths, "<video>#<frame>" for a video's).
struct ViewSource {
  std::optional<std::filesystem::path> images;  ///< printf pattern, e.g. ".../%06d.png"
  std::optional<std::filesystem::path> video;   ///< a file cv::VideoCapture reads
  int first_index = 0;                          ///< image index of frame 0

  /// The file of frame `frame` for an image view (InputError for a video view).
  std::filesystem::path frame_path(int frame) const;
};

struct SessionMocap {
  std::filesystem::path file;
  std::string format = "bvh";  ///< "bvh" | "csv"
};

struct SessionSequence {
  std::string name;
  std::string subject;  ///< a SessionSubject::id
  storage::SequenceKind kind = storage::SequenceKind::kCapture;
  int num_frames = 0;
  double frame_rate_hz = 30.0;
  std::map<std::string, ViewSource> static_views;   ///< key: static camera name
  std::map<std::string, ViewSource> fisheye_views;  ///< key: fisheye camera name
  std::optional<SessionMocap> mocap;
  /// Board used by fisheye_calibration / hand_eye sequences (required for those kinds).
  std::optional<std::filesystem::path> calibration_board;

  double frame_time_s(int frame) const { return frame / frame_rate_hz; }
};

struct Session {
  /// Folder holding session.json (absolute after read_session; ignored by write_session).
  std::filesystem::path root;
  std::string name;
  std::string created_by;
  std::vector<SessionSubject> subjects;
  std::filesystem::path board;  ///< board on the head rig (schemas/board.schema.json)
  /// Optional rig definition (schemas/rig.schema.json): rig_from_board, rig_from_<camera>.
  std::optional<std::filesystem::path> rig;
  std::vector<SessionStaticCamera> static_cameras;
  std::vector<SessionFisheyeCamera> fisheye_cameras;
  std::vector<SessionSequence> sequences;

  const SessionSequence* find_sequence(const std::string& name) const;
  const SessionStaticCamera* find_static_camera(const std::string& name) const;
  const SessionFisheyeCamera* find_fisheye_camera(const std::string& name) const;
};

/// Reads `path` (a session folder or its session.json): validates against the
/// schema (InputError "<file>: field /sequences/0/kind: ..."), checks
/// cross-references (view names are declared cameras, subjects exist, names
/// are unique, calibration_board present for calibration kinds) and that every
/// referenced file exists (InputError naming the field and the missing path).
/// Returned paths are absolute.
Session read_session(const std::filesystem::path& path);

/// What a valid manifest may still get wrong, one line each, for ingest to warn
/// about: two fisheye cameras naming the same calibration file (each lens has
/// its own; a copied manifest line gives both cameras one lens).
std::vector<std::string> session_warnings(const Session& s);

/// The calibration file of a camera, or an InputError that names the camera
/// and the command that writes its calibration (a manifest from `egocap
/// session init` has none until the studio and the lenses are calibrated).
const std::filesystem::path& require_calibration(const Session& s, const SessionStaticCamera& c);
const std::filesystem::path& require_calibration(const Session& s, const SessionFisheyeCamera& c);

/// An InputError naming every camera of `s` with no calibration file, and the
/// commands that write them, when there is one; `stage` is what needs them.
void require_calibrated(const Session& s, std::string_view stage);

/// Parses an already-loaded manifest; `root` is the session folder, `where`
/// names the source in messages. Same checks as read_session.
Session session_from_json(const nlohmann::json& j, const std::filesystem::path& root,
                          const std::string& where);

/// The manifest JSON with paths relative to `root` (validates against the schema).
nlohmann::json session_to_json(const Session& s, const std::filesystem::path& root);

/// Writes `dir`/session.json atomically (creates `dir`). Does not require the
/// referenced files to exist yet. Returns the path written.
std::filesystem::path write_session(const Session& s, const std::filesystem::path& dir);

}  // namespace egocap::capture
