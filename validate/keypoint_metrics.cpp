#include "validate/keypoint_metrics.h"

#include <cmath>
#include <limits>

#include <fmt/format.h>

#include "core/error.h"

namespace egocap::validate {

std::optional<JointGroup> joint_group(Label label) {
  switch (label) {
    case Label::kHead: return JointGroup::kHead;
    case Label::kRightShoulder:
    case Label::kLeftShoulder: return JointGroup::kShoulder;
    case Label::kRightElbow:
    case Label::kLeftElbow: return JointGroup::kElbow;
    case Label::kRightWrist:
    case Label::kLeftWrist: return JointGroup::kWrist;
    case Label::kRightHip:
    case Label::kLeftHip: return JointGroup::kHip;
    case Label::kRightKnee:
    case Label::kLeftKnee: return JointGroup::kKnee;
    case Label::kRightAnkle:
    case Label::kLeftAnkle: return JointGroup::kAnkle;
    default: return std::nullopt;
  }
}

PckAccumulator::PckAccumulator(double threshold_px, double auc_max_px)
    : threshold_px_(threshold_px), auc_max_px_(auc_max_px) {
  if (!(std::isfinite(threshold_px) && threshold_px > 0))
    throw_input_error("PCK", "the threshold must be a finite number of pixels > 0, got {}", threshold_px);
  if (!(std::isfinite(auc_max_px) && auc_max_px >= 1))
    throw_input_error("PCK", "the AUC's largest threshold must be a finite number of pixels >= 1, got {}", auc_max_px);
}

void PckAccumulator::add(Label label, const Vec2& reference_px, const std::optional<Vec2>& predicted_px) {
  const int k = static_cast<int>(label);
  if (k < 0 || k >= kNumLabels) throw_input_error("PCK", "label {} is not one of the {} labels", k, kNumLabels);
  if (!reference_px.allFinite())
    throw_input_error("PCK", "the reference of '{}' is not finite ({}, {})", label_name(label), reference_px.x(),
                      reference_px.y());
  double d = std::numeric_limits<double>::infinity();
  if (predicted_px && predicted_px->allFinite()) d = (*predicted_px - reference_px).norm();
  distances_[k].push_back(d);
}

namespace {

PckFigure figure_of(const std::vector<double>& d, double threshold, double t_max) {
  PckFigure f;
  f.evaluated = static_cast<int>(d.size());
  const int steps = static_cast<int>(std::floor(t_max));
  std::vector<int> within(static_cast<size_t>(steps) + 1, 0);
  double auc_sum = 0;
  for (const double x : d) {
    if (x <= threshold) ++f.correct;
    if (x < t_max) auc_sum += 1.0 - x / t_max;
    for (int t = 0; t <= steps; ++t)
      if (x <= t) ++within[static_cast<size_t>(t)];
  }
  if (f.evaluated > 0) {
    f.pck_percent = 100.0 * f.correct / f.evaluated;
    f.auc_percent = 100.0 * auc_sum / f.evaluated;
  }
  f.curve_percent.resize(within.size(), 0.0);
  for (size_t t = 0; t < within.size(); ++t)
    f.curve_percent[t] = f.evaluated > 0 ? 100.0 * within[t] / f.evaluated : 0.0;
  return f;
}

nlohmann::json figure_json(const PckFigure& f) {
  return {{"evaluated", f.evaluated}, {"correct", f.correct},   {"pck_percent", f.pck_percent},
          {"auc_percent", f.auc_percent}, {"curve_percent", f.curve_percent}};
}

}  // namespace

PckTable PckAccumulator::table() const {
  PckTable t;
  t.threshold_px = threshold_px_;
  t.auc_max_px = auc_max_px_;
  std::array<std::vector<double>, kNumJointGroups> by_group;
  std::vector<double> all;
  for (int k = 0; k < kNumLabels; ++k) {
    const auto& d = distances_[static_cast<size_t>(k)];
    all.insert(all.end(), d.begin(), d.end());
    if (const auto g = joint_group(static_cast<Label>(k)))
      by_group[static_cast<size_t>(*g)].insert(by_group[static_cast<size_t>(*g)].end(), d.begin(), d.end());
  }
  for (int g = 0; g < kNumJointGroups; ++g)
    t.groups[static_cast<size_t>(g)] = figure_of(by_group[static_cast<size_t>(g)], threshold_px_, auc_max_px_);
  t.all = figure_of(all, threshold_px_, auc_max_px_);
  return t;
}

nlohmann::json PckTable::to_json() const {
  nlohmann::json groups_json = nlohmann::json::object();
  for (int g = 0; g < kNumJointGroups; ++g)
    groups_json[std::string(kJointGroupNames[static_cast<size_t>(g)])] = figure_json(groups[static_cast<size_t>(g)]);
  return {{"threshold_px", threshold_px}, {"auc_max_px", auc_max_px}, {"groups", groups_json}, {"all", figure_json(all)}};
}

std::string PckTable::brief() const {
  std::string names, values;
  for (int g = 0; g < kNumJointGroups; ++g) {
    names += fmt::format("{:>9}", kJointGroupNames[static_cast<size_t>(g)]);
    values += fmt::format("{:>9.1f}", groups[static_cast<size_t>(g)].pck_percent);
  }
  return fmt::format("PCK@{:g}px {}\n           {}\nall labels: PCK {:.1f} % of {}, AUC(0-{:g} px) {:.1f} %", threshold_px,
                     names, values, all.pck_percent, all.evaluated, auc_max_px, all.auc_percent);
}

}  // namespace egocap::validate
