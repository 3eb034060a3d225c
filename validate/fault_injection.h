#pragma once
// Known faults put into a labelled sequence at known frames: what validate's
// tests and its ROC (bench/validate_roc.cpp) measure the checks with, and
// `egocap qc inject` for a lab that wants to see what validate catches on its
// own sessions. The kinds are the mistakes issue 19 lists, written where the
// stage before would have written them:
//
//   kind              size (unit)      what changes, at each fault frame
//   clock_offset      frames           every frame's mocap labels, taken at the
//                                      video time t − size / frame rate (the
//                                      mocap `size` frames late; linear between
//                                      frames, held at the ends): one fault, the
//                                      whole sequence
//   rig_translation   millimetres      the rig pose moved in a random direction
//   rig_rotation      degrees          the rig pose turned about a random axis
//                                      through the rig's origin
//   label_moved       centimetres      one random label (not the head) moved in a
//                                      random direction (a spike)
//   label_zeroed      –                one random label at the studio's origin (a
//                                      dropout written as 0 0 0)
//   label_frozen      –                one random label holding the previous
//                                      frame's position for 2 frames (both faulty)
//   left_right_swap   –                every left label exchanged with its right
//   label_hidden      –                one visible label of one fisheye view
//                                      marked occluded (the visibility the image
//                                      contradicts: the label is in plain view)
//   label_shown       –                one occluded label of one view marked
//                                      visible (it is behind another body part)
//
// Frames are drawn with the seed: `count` faults spread over the sequence's
// scored frames, one per stretch of equal length, 12 frames clear of its ends
// and at least 9 apart, so the checks' neighbourhoods (± 5 frames) do not
// overlap. The expected check of each kind is the one validate names for it.
//
// In a store (apply_to_store), the changed frames' rig poses and mocap label
// points are written back, and their fisheye labels re-projected (original
// and mirrored rows, through the stored rig pose, rig_from_camera and lens),
// as annotate would have placed them. Visibility is kept as stored (the
// occlusion test needs annotate's body); a label projected outside the image
// becomes not labelled, one that comes into it is marked visible. The
// visibility kinds write the label's original row and its mirrored row.

#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "storage/store.h"
#include "validate/fault_checks.h"

namespace egocap::validate {

enum class FaultKind {
  kClockOffset, kRigTranslation, kRigRotation, kLabelMoved, kLabelZeroed, kLabelFrozen, kLeftRightSwap,
  kLabelHidden, kLabelShown
};
constexpr int kNumFaultKinds = 9;

std::string_view fault_kind_name(FaultKind kind);
std::optional<FaultKind> fault_kind_from_name(std::string_view name);
/// The check validate names this kind with ("mocap_offset", "rig_glitch", ...).
std::string_view expected_check(FaultKind kind);
/// The unit of a kind's size ("frames", "mm", "deg", "cm"; empty: no size).
std::string_view fault_size_unit(FaultKind kind);

/// What to inject: `count` faults of `kind` of `size` (ignored where the kind
/// has none; clock_offset is one fault whatever `count`).
struct FaultSpec {
  FaultKind kind = FaultKind::kRigTranslation;
  double size = 0;
  int count = 1;
  /// "KIND[=SIZE][xCOUNT]", e.g. "rig_translation=8x20", "label_zeroed x5",
  /// "clock_offset=2". InputError naming `where` and the text when it does not parse.
  static FaultSpec parse(const std::string& text, const std::string& where);
  std::string to_string() const;
};

/// One injected fault.
struct InjectedFault {
  FaultKind kind = FaultKind::kRigTranslation;
  double size = 0;
  std::vector<int64_t> frames;   ///< the frames it makes faulty
  std::optional<Label> label;    ///< the label it moved, zeroed, froze, hid or showed
  std::string description;       ///< e.g. "frame 40: rig pose moved 8 mm along (0.27, -0.80, 0.53)"
  std::string camera;            ///< the fisheye view a visibility fault is in (else empty)
  nlohmann::json to_json() const;
};

/// Injects `spec` into `sequence` (its frames with an ok rig pose and mocap
/// labels are the candidates; for label_hidden / label_shown, those with a
/// visible / occluded label other than the head), frames drawn from `seed`. InputError when the
/// sequence is too short for `count` faults 9 frames apart, or the size is out
/// of range (rig faults and label_moved > 0; a clock offset of at least 0.05
/// frame and at most a tenth of the sequence).
std::vector<InjectedFault> inject_faults(SequenceEvidence& sequence, const FaultSpec& spec, uint64_t seed);

/// Writes what differs between `before` and `after` (the same sequence's
/// evidence, after inject_faults) into `store`, one transaction (see the top).
/// Returns the number of frames written.
int apply_to_store(storage::Store& store, storage::SequenceId sequence, const SequenceEvidence& before,
                   const SequenceEvidence& after);

/// `egocap qc inject`: a copy of a label store with faults put in.
struct InjectOptions {
  std::vector<FaultSpec> faults;                  ///< each drawn on its own (frames may coincide across specs)
  uint64_t seed = 1;
  std::optional<std::string> session, sequence;   ///< only these (default: every capture sequence with labels)
};
struct InjectedSequence {
  std::string name;                               ///< "session/sequence"
  std::vector<InjectedFault> faults;
};
struct InjectSummary {
  std::vector<InjectedSequence> sequences;
  /// {"format": "egocap-injected-faults", "version": 1, "input", "seed",
  ///  "sequences": [{"name", "faults": [InjectedFault::to_json()...]}]}
  nlohmann::json to_json(const std::string& input) const;
  std::string brief() const;
};
/// Copies `input` to `output` (SQLite's backup: a consistent copy), injects
/// the faults into every selected sequence and writes them back
/// (apply_to_store). The copy is made beside `output` and renamed when whole:
/// a failure leaves no output. InputError when `output` is `input`, a named
/// session or sequence does not exist, or a fault does not fit (inject_faults).
InjectSummary inject_store(const std::filesystem::path& input, const std::filesystem::path& output,
                           const InjectOptions& options);

}  // namespace egocap::validate
