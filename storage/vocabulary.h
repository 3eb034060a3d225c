#pragma once
// The words the label store records, shared by every stage: a subject's
// split, a camera's kind, a sequence's kind, a frame image's status, a rig
// pose's status, a job's status. One set of enumerations for the whole house:
// capture's manifests, its frame reader and its rig-pose solver use these
// same types (DESIGN.md: capture may use storage), so what a stage computes
// is what the store writes, without a translation in between. They live in
// storage because every stage that reads them back (annotate, augment,
// validate, viewer, exporters) may use storage and none may use capture.
//
// Each value is stored as a short lower-case word (the comment beside it);
// to_string() and the *_from_string() parsers are the only spelling.

#include <string>

namespace egocap::storage {

enum class Split { kTrain, kValidation };                          // "train", "validation"
enum class CameraKind { kStatic, kFisheye };                       // "static", "fisheye"
/// capture: a recording of the actor; fisheye_calibration: a board shown to
/// the fisheye cameras (their intrinsics); hand_eye: the rig board seen by the
/// static ring while a static board is seen by the fisheyes (board_from_camera);
/// studio_calibration: a board carried through the volume, seen by the static
/// ring (its intrinsics and extrinsics: egocap calibrate studio). The store
/// keeps no studio_calibration sequence (ingest passes over it: its frames
/// carry no labels, and calibrate studio reads it from the session folder).
enum class SequenceKind { kCapture, kFisheyeCalibration, kHandEye, kStudioCalibration };
// "capture", "fisheye_calibration", "hand_eye", "studio_calibration"
/// A frame's image in one view: ok; missing (no file, or past a video's end);
/// unreadable (a file that does not decode). Neither of the last two is fatal.
enum class ImageStatus { kOk, kMissing, kUnreadable };             // "ok", "missing", "unreadable"
/// A frame's rig pose: ok (solved from >= 2 static views), single_view (one
/// view: weak depth), interpolated (a short gap bridged between solved
/// frames), missing (no usable view).
enum class RigPoseStatus { kOk, kSingleView, kInterpolated, kMissing };  // "ok", "single_view", "interpolated", "missing"
enum class JobStatus { kRunning, kDone, kFailed };                 // "running", "done", "failed"

std::string to_string(Split v);
std::string to_string(CameraKind v);
std::string to_string(SequenceKind v);
std::string to_string(ImageStatus v);
std::string to_string(RigPoseStatus v);
std::string to_string(JobStatus v);
/// Parsers; InputError "<where>: expected one of ..., got '<text>'".
Split split_from_string(const std::string& s, const std::string& where);
CameraKind camera_kind_from_string(const std::string& s, const std::string& where);
SequenceKind sequence_kind_from_string(const std::string& s, const std::string& where);
ImageStatus image_status_from_string(const std::string& s, const std::string& where);
RigPoseStatus rig_pose_status_from_string(const std::string& s, const std::string& where);
JobStatus job_status_from_string(const std::string& s, const std::string& where);

/// A rig pose a frame can be labelled from: solved (ok or single_view), not
/// bridged or missing.
inline bool is_solved(RigPoseStatus s) { return s == RigPoseStatus::kOk || s == RigPoseStatus::kSingleView; }

}  // namespace egocap::storage
