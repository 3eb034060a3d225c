#pragma once
// How well validate's named checks separate faulty frames from clean ones on
// a lab's own sequences (issue 19's ROC per fault kind): `egocap qc roc`.
//
// Per sequence (its evidence read once from the store, fault_checks.h), for
// every fault case (a kind and size, fault_injection.h) and every threshold
// scale s (the kind's check's thresholds multiplied by s; s = 1 is the
// default):
//   detection    = the case's fault frames its expected check flags, over the
//                  fault frames (`count` faults injected into a copy of the
//                  evidence, frames drawn from the seed);
//   false alarm  = the clean sequence's frames that check flags at scale s,
//                  over the frames scored: the rate a lab pays on good data.
// At s = 1 also the faulty copy's other flags (any check, frames more than 3
// from a fault) are counted: what one fault does to its neighbours' verdicts.
// The points over s are the ROC of that kind's check. The image checks
// (label_on_body, fisheye_images_exchanged, fisheye_lens) need the images and
// are not in it; label_visibility's cases (label_hidden, label_shown) are
// measured on the sequences where track-body ran (its poses are the
// evidence) and skipped on the others.
//
// Thresholds scaled per check: rig_glitch — glitch_min_mm, glitch_min_deg,
// glitch_head_min_mm, glitch_head_sigmas, rig_reprojection_min_px and
// rig_reprojection_sigmas (with the static views read); mocap_joint — spike_min_m,
// spike_sigmas, bone_change_m, bone_change_fraction, frozen_motion_m;
// left_right_swap — swap_margin_m; mocap_offset — offset_flag_frames (the
// 3σ condition kept); label_visibility — visibility_hidden_depth × s and
// visibility_clear_depth / s (more evidence asked either way; where the two
// meet, both at their geometric mean).

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "validate/fault_checks.h"
#include "validate/fault_injection.h"

namespace egocap::validate {

struct RocOptions {
  std::vector<FaultSpec> cases;      ///< default: default_roc_cases()
  std::vector<double> scales = {0.25, 0.35, 0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0};
  uint64_t seed = 1;
  FaultCheckOptions checks;          ///< the thresholds at scale 1
  bool quiet = false;
};

/// issue 19's faults: clock offsets of 1, 2 and −1.5 frames; rig poses moved
/// 3, 5, 8, 10 mm and turned 0.5, 1, 2°; labels moved 3, 6, 10, 20 cm, zeroed,
/// frozen; left/right exchanged; a visible label marked occluded and an
/// occluded one marked visible — 20 faults each (one for a clock offset).
std::vector<FaultSpec> default_roc_cases();

/// `options.checks` with the thresholds of `check` multiplied by `scale`.
FaultCheckOptions scaled_thresholds(const FaultCheckOptions& options, std::string_view check, double scale);

struct RocPoint {
  double scale = 1;
  int fault_frames = 0, detected = 0;       ///< over every sequence
  int clean_frames = 0, false_alarms = 0;   ///< clean frames flagged by the case's check
  double detection_percent() const { return fault_frames ? 100.0 * detected / fault_frames : 0; }
  double false_alarm_percent() const { return clean_frames ? 100.0 * false_alarms / clean_frames : 0; }
};

struct RocCase {
  FaultSpec spec;
  std::vector<RocPoint> points;             ///< by scale, as RocOptions::scales
  int other_frames = 0, other_flags = 0;    ///< at scale 1: frames > 3 from a fault, and those flagged by any check
};

struct RocSequence {
  std::string name;
  int frames_scored = 0, clean_flagged = 0; ///< at scale 1, every check
  OffsetEstimate clock;                     ///< the clean sequence's clock estimate
};

struct RocResult {
  std::vector<RocSequence> sequences;
  std::vector<RocCase> cases;
  nlohmann::json to_json() const;
  /// The table: per case, detection and false alarms at scale 1, then the ROC points.
  std::string table() const;
};

/// Runs the cases on the sequences. InputError when a case does not fit a
/// sequence (too short for its faults) or a scale is not finite and > 0.
RocResult measure_roc(const std::vector<SequenceEvidence>& sequences, const RocOptions& options);

}  // namespace egocap::validate
