#pragma once
// egocap validate: the named-fault checks (fault_checks.h) over a label
// store's annotated sequences, their verdicts stored in qc_results.
//
// What it reads, per capture sequence (after track-rig and annotate):
//   - every frame's rig pose (ok and single-view poses; interpolated and
//     missing ones are not evidence);
//   - annotate's mocap label points (mocap_joints, source "mocap:…");
//   - the fisheye cameras' centres in the rig frame (rig_from_camera): the
//     camera whose name holds "left" and the one whose name holds "right".
// What it writes: one qc_results row per frame and check (camera empty;
// check_name "mocap_offset" in seconds, "rig_glitch" in millimetres,
// "left_right_swap" in metres, "mocap_joint" in metres: the value each
// FrameVerdict states), flagged with the reason as the message. A sequence's
// earlier rows of these checks are replaced in the same transaction, so a
// store re-annotated and validated again holds no stale verdict; a sequence
// is written whole or not at all (kill -9 leaves the previous verdicts).
// Sequences without mocap labels are skipped and counted.

#include <optional>
#include <string>
#include <vector>

#include "storage/store.h"
#include "validate/fault_checks.h"

namespace egocap::validate {

struct ValidateOptions {
  std::optional<std::string> session, sequence;  ///< only these (default: every capture sequence)
  FaultCheckOptions checks;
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

/// The evidence of one stored sequence (see the top); InputError naming the
/// sequence when it has no fisheye camera named left or right.
SequenceEvidence read_sequence_evidence(const storage::Store& store, storage::SequenceId sequence,
                                        const std::string& name);

/// Checks every selected sequence and stores the verdicts. InputError when a
/// named session or sequence does not exist.
ValidateSummary run_validate(storage::Store& store, const ValidateOptions& options);

}  // namespace egocap::validate
