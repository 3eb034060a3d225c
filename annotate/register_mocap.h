#pragma once
// `egocap register-mocap`: for every capture sequence with mocap in the store,
// register the mocap's clock and world to the studio from the sequence's rig
// trajectory (annotate/mocap_registration.h) and store the result
// (storage MocapRegistrationRow), which annotate then uses in place of
// --mocap-offset and --axes.
//
// Inputs: the store after ingest and track-rig. Only rig poses with status ok
// enter the fit (a single-view or interpolated pose is weaker evidence than
// the mocap it would be checked against). The mocap is read as annotate reads
// it (the manifest's file and format, `units`), the head label through
// `mapping`. Rerunning replaces a sequence's registration; it takes a second
// or so, so it is not a resumable job: the row is written at once or not at
// all.

#include <optional>
#include <string>
#include <vector>

#include "annotate/mocap_registration.h"
#include "storage/store.h"

namespace egocap::annotate {

struct RegisterMocapOptions {
  std::string mapping = "captury";  ///< built-in name or mapping .json path (the head label)
  std::string units = "auto";       ///< mocap units, as annotate's --units (annotate uses the same)
  MocapRegistrationOptions registration;
  std::optional<std::string> session;   ///< only this session
  std::optional<std::string> sequence;  ///< only this sequence

  nlohmann::json to_json() const;  ///< what the stored row's settings_json holds
};

struct RegisterMocapSummary {
  struct Sequence {
    std::string name;  ///< "<session>/<sequence>"
    MocapRegistrationResult result;
  };
  std::vector<Sequence> sequences;
  int sequences_skipped = 0;  ///< without mocap
  std::string brief() const;
};

/// InputError (nothing stored for that sequence or any after it) naming the
/// store and the sequence when a sequence has too few ok rig poses, when the
/// mocap cannot be read or mapped, or when the registration fails
/// (register_mocap's errors). Registrations of sequences before it stay stored.
RegisterMocapSummary run_register_mocap(storage::Store& store, const RegisterMocapOptions& options);

}  // namespace egocap::annotate
