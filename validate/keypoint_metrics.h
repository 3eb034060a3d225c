#pragma once
// 2D keypoint accuracy as the paper reports it (Table 1 and Fig. 7 of
// ../shared/paper/egocap-siggraph-asia-2016.tex, section 6.1): the percentage
// of correct keypoints (PCK) at a pixel threshold, per joint group (head,
// shoulder, elbow, wrist, hip, knee, ankle) and over every label, and the area
// under the PCK curve (AUC) for all thresholds up to 20 px.
//
// Conventions (the paper names the metric, not these details; they are ours):
// - A keypoint is evaluated where the reference (the truth, or the labels a
//   check trusts) has it visible. A prediction that is missing or not finite
//   there counts as wrong at every threshold.
// - Correct at threshold t: Euclidean distance d <= t, pixels of the image the
//   labels are in.
// - AUC = (1/T) ∫_0^T PCK(t) dt, in percent, computed exactly: each evaluated
//   keypoint contributes max(0, 1 − d/T), a missing one 0. No threshold grid.
// - The overall PCK and AUC pool every evaluated label, the 18 of them, so
//   neck, hands and feet count there although they are in no group; as in
//   the paper's table, the overall figure is therefore not the groups' mean.

#include <array>
#include <optional>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/geometry.h"
#include "core/skeleton.h"

namespace egocap::validate {

enum class JointGroup { kHead = 0, kShoulder, kElbow, kWrist, kHip, kKnee, kAnkle };
constexpr int kNumJointGroups = 7;
constexpr std::array<std::string_view, kNumJointGroups> kJointGroupNames = {"head",  "shoulder", "elbow", "wrist",
                                                                            "hip",   "knee",     "ankle"};

/// The paper's group of a label; none for neck, hands and feet.
std::optional<JointGroup> joint_group(Label label);

/// PCK and AUC of one set of keypoints (one group, or all labels).
struct PckFigure {
  int evaluated = 0;            ///< keypoints visible in the reference
  int correct = 0;              ///< of those, within the threshold
  double pck_percent = 0;       ///< 100 · correct / evaluated (0 when none evaluated)
  double auc_percent = 0;       ///< 100 · mean of max(0, 1 − d/T) (0 when none evaluated)
  std::vector<double> curve_percent;  ///< PCK at 0, 1, …, T px (the figure's curve)
};

struct PckTable {
  double threshold_px = 20;  ///< the PCK threshold
  double auc_max_px = 20;    ///< T of the AUC and of the curve
  std::array<PckFigure, kNumJointGroups> groups;
  PckFigure all;  ///< every evaluated label
  nlohmann::json to_json() const;
  /// Two lines: the group names and their PCK, then PCK and AUC over all labels.
  std::string brief() const;
};

/// Collects keypoints (reference, prediction) and gives their table.
class PckAccumulator {
 public:
  /// InputError when the threshold or T is not finite and > 0, or T < 1.
  explicit PckAccumulator(double threshold_px = 20, double auc_max_px = 20);
  /// One keypoint: the reference position where it is visible there (nothing
  /// to evaluate otherwise: call nothing), and the prediction, if any.
  void add(Label label, const Vec2& reference_px, const std::optional<Vec2>& predicted_px);
  PckTable table() const;

 private:
  double threshold_px_, auc_max_px_;
  std::array<std::vector<double>, kNumLabels> distances_;  ///< per label; +inf: missing
};

}  // namespace egocap::validate
