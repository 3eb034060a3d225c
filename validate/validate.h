#pragma once
// egocap validate: the named-fault checks (fault_checks.h) over a label
// store's annotated sequences, their verdicts stored in qc_results.
//
// What it reads, per capture sequence (after track-rig and annotate):
//   - every frame's rig pose (ok and single-view poses; interpolated and
//     missing ones are not evidence);
//   - annotate's mocap label points (mocap_joints, source "mocap:…");
//   - the fisheye cameras' centres in the rig frame (rig_from_camera): the
//     camera whose name holds "left" and the one whose name holds "right";
//   - where track-body ran: its joints (mocap_joints, source "tracker") and
//     its poses (body_poses, sources "tracker" and "annotation"), and the
//     stored visibility of each view's original fisheye labels (labels_2d).
// What it writes: one qc_results row per frame and check (camera empty;
// check_name "mocap_offset" in seconds, "rig_glitch" in millimetres,
// "left_right_swap" in metres, "mocap_joint" in metres: the value each
// FrameVerdict states; per fisheye camera "tracker_agreement" in pixels and
// "label_visibility" in contradicted labels), flagged with the reason as the message. A sequence's
// earlier rows of these checks are replaced in the same transaction, so a
// store re-annotated and validated again holds no stale verdict; a sequence
// is written whole or not at all (kill -9 leaves the previous verdicts).
// Sequences without mocap labels are skipped and counted.
//
// With a matte function (the CLI gives augment's green-screen keyer), the
// fisheye images are checked too, every image_stride-th frame:
//   label_on_body (per camera; value: a fraction) — of a view's labelled
//     points (the head's left out: it sits at the image circle's rim), the
//     fraction on the body in the view's matte (fault_checks.h OnBody);
//     flagged below min_on_body with at least 4 labels in the image: labels
//     where the image shows no body (a calibration, rig or mocap fault the
//     geometry checks did not name, or a visibility the image contradicts);
//   fisheye_images_exchanged (per frame; value: the cross fraction minus the
//     own) — each camera's labels scored on the OTHER camera's matte too; when
//     in most checked frames the crossed pairing fits better by 0.2 or more,
//     the two cameras' image folders (or manifest entries) are exchanged, and
//     every checked frame is flagged with that reason.
//   fisheye_lens (per camera and frame checked; value: pixels) — the image
//     circle measured in the camera's checked frames (about 24 spread over the
//     sequence) against its lens file's centre and the other camera's
//     (fault_checks.h check_lens_files): the same file on both cameras, the two
//     exchanged, or a file of another lens; every checked frame gets the
//     sequence's verdict.
// Images that are missing or do not decode are skipped (annotate recorded
// their status).

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "storage/store.h"
#include "validate/fault_checks.h"

namespace egocap::validate {

/// Every check validate stores (qc_results' check_name); a rerun replaces these.
inline constexpr const char* kValidateChecks[] = {"mocap_offset",  "rig_glitch",        "left_right_swap",
                                                  "mocap_joint",   "label_on_body",     "tracker_agreement",
                                                  "fisheye_images_exchanged", "fisheye_lens",
                                                  "label_visibility"};

/// Where a stored sequence's static views show the rig's board (the CLI gives
/// capture's detector, capture/board_views.h): for a sequence, a function of
/// (frame index, the stored world_from_rig) giving the views' corners.
using StaticBoardViews = std::function<std::vector<StaticBoardView>(int64_t, const Rigid3&)>;
using StaticBoardSource = std::function<StaticBoardViews(const storage::Store&, storage::SequenceId)>;

/// Fills `evidence`'s frames that have a rig pose with their static views'
/// board corners (FrameEvidence::static_views), with progress.
void add_static_board_views(const storage::Store& store, storage::SequenceId sequence, SequenceEvidence& evidence,
                            const StaticBoardSource& source, bool quiet);

struct ValidateOptions {
  std::optional<std::string> session, sequence;  ///< only these (default: every capture sequence)
  FaultCheckOptions checks;
  /// Green-screen matte of a fisheye image (BGR 8-bit in, CV_32F alpha in
  /// [0, 1] out); empty: no image checks. Called for the two cameras' images
  /// at once, from two threads: it must be safe to call concurrently.
  std::function<cv::Mat(const cv::Mat&)> matte;
  /// The static views' board corners, for rig_glitch against the images
  /// (empty: not read; every frame with a rig pose when given).
  StaticBoardSource static_board;
  int image_stride = 1;       ///< the images of every this-many-th frame are checked
  double min_on_body = 0.7;   ///< label_on_body's threshold
  bool quiet = false;
};

struct SequenceValidation {
  std::string name;  ///< "session/sequence"
  FaultReport report;
};

struct ValidateSummary {
  std::vector<SequenceValidation> sequences;
  int sequences_skipped = 0;  ///< no mocap labels (annotate not run)
  int frames_scored = 0, frames_flagged = 0;
  std::string brief() const;
  /// {"sequences": [{"name", "frames_scored", "frames_flagged", "offset": {...},
  ///   "flagged": [{"frame", "check", "value", "message"}...]}], "sequences_skipped"}
  nlohmann::json to_json() const;
};

/// A capture sequence a command works on.
struct SelectedSequence {
  storage::SequenceId id;
  std::string session, sequence;
  std::string name() const { return session + "/" + sequence; }  ///< "session/sequence", for messages
};

/// The store's capture sequences (store order), narrowed to `session` and
/// `sequence` where given. InputError naming `where` when a named session or
/// sequence does not exist.
std::vector<SelectedSequence> select_capture_sequences(const storage::Store& store,
                                                       const std::optional<std::string>& session,
                                                       const std::optional<std::string>& sequence,
                                                       const std::string& where);

/// The evidence of one stored sequence (see the top); InputError naming the
/// sequence when it has no fisheye camera named left or right.
SequenceEvidence read_sequence_evidence(const storage::Store& store, storage::SequenceId sequence,
                                        const std::string& name);

/// Checks every selected sequence and stores the verdicts. InputError when a
/// named session or sequence does not exist.
ValidateSummary run_validate(storage::Store& store, const ValidateOptions& options);

}  // namespace egocap::validate
