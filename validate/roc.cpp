#include "validate/roc.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <set>

#include <fmt/format.h>

#include "core/error.h"
#include "core/progress.h"
#include "core/random.h"

namespace egocap::validate {
namespace {

/// The frames `check` flags (every check: none given).
std::set<int64_t> flagged_by(const FaultReport& r, std::optional<std::string_view> check = std::nullopt) {
  std::set<int64_t> out;
  for (const auto& v : r.verdicts)
    if (v.flagged && (!check || v.check == *check)) out.insert(v.index);
  return out;
}

nlohmann::json spec_json(const FaultSpec& s) {
  nlohmann::json j = {{"kind", fault_kind_name(s.kind)}, {"expected_check", expected_check(s.kind)}, {"count", s.count}};
  if (!fault_size_unit(s.kind).empty()) {
    j["size"] = s.size;
    j["unit"] = fault_size_unit(s.kind);
  }
  return j;
}

std::string spec_label(const FaultSpec& s) {
  return fault_size_unit(s.kind).empty() ? std::string(fault_kind_name(s.kind))
                                         : fmt::format("{} {:g} {}", fault_kind_name(s.kind), s.size, fault_size_unit(s.kind));
}

}  // namespace

std::vector<FaultSpec> default_roc_cases() {
  std::vector<FaultSpec> c;
  for (const double f : {1.0, 2.0, -1.5}) c.push_back({FaultKind::kClockOffset, f, 1});
  for (const double mm : {3.0, 5.0, 8.0, 10.0}) c.push_back({FaultKind::kRigTranslation, mm, 20});
  for (const double deg : {0.5, 1.0, 2.0}) c.push_back({FaultKind::kRigRotation, deg, 20});
  for (const double cm : {3.0, 6.0, 10.0, 20.0}) c.push_back({FaultKind::kLabelMoved, cm, 20});
  c.push_back({FaultKind::kLabelZeroed, 0, 20});
  c.push_back({FaultKind::kLabelFrozen, 0, 20});
  c.push_back({FaultKind::kLeftRightSwap, 0, 20});
  c.push_back({FaultKind::kLabelHidden, 0, 20});
  c.push_back({FaultKind::kLabelShown, 0, 20});
  return c;
}

FaultCheckOptions scaled_thresholds(const FaultCheckOptions& o, std::string_view check, double s) {
  FaultCheckOptions x = o;
  if (check == "rig_glitch") {
    x.glitch_min_mm *= s;
    x.glitch_min_deg *= s;
    x.glitch_head_min_mm *= s;
    x.glitch_head_sigmas *= s;
    x.rig_reprojection_min_px *= s;
    x.rig_reprojection_sigmas *= s;
  } else if (check == "mocap_joint") {
    x.spike_min_m *= s;
    x.spike_sigmas *= s;
    x.bone_change_m *= s;
    x.bone_change_fraction *= s;
    x.frozen_motion_m *= s;
  } else if (check == "left_right_swap") {
    x.swap_margin_m *= s;
  } else if (check == "label_visibility") {
    // Larger s asks for more evidence either way: more depth in front of a
    // "visible" label, less in front of an "occluded" one.
    x.visibility_hidden_depth *= s;
    x.visibility_clear_depth /= s;
    if (x.visibility_clear_depth >= x.visibility_hidden_depth) {  // s small enough that the bands meet
      const double m = std::sqrt(o.visibility_hidden_depth * o.visibility_clear_depth);
      x.visibility_hidden_depth = m;
      x.visibility_clear_depth = 0.999 * m;
    }
  } else if (check == "mocap_offset") {
    x.offset_flag_frames *= s;
  } else {
    throw_input_error("qc roc", "no thresholds to scale for check '{}'", check);
  }
  return x;
}

RocResult measure_roc(const std::vector<SequenceEvidence>& sequences, const RocOptions& o) {
  o.checks.validate("qc roc");
  for (const double s : o.scales)
    if (!(std::isfinite(s) && s > 0)) throw_input_error("qc roc", "threshold scales must be finite and > 0, got {}", s);
  const std::vector<FaultSpec> cases = o.cases.empty() ? default_roc_cases() : o.cases;
  RocResult result;
  for (const auto& c : cases) {
    RocCase rc{c, {}, 0, 0};
    for (const double s : o.scales) rc.points.push_back({s, 0, 0, 0, 0});
    result.cases.push_back(std::move(rc));
  }
  Progress progress("qc roc", static_cast<int64_t>(sequences.size() * cases.size()), "cases", o.quiet);
  for (size_t q = 0; q < sequences.size(); ++q) {
    const SequenceEvidence& clean = sequences[q];
    RocSequence rs;
    rs.name = clean.name;
    const FaultReport at_default = check_faults(clean, o.checks);
    rs.frames_scored = at_default.frames_scored;
    rs.clean_flagged = at_default.frames_flagged;
    rs.clock = at_default.offset;
    result.sequences.push_back(rs);
    // The clean sequence's flags per (check, scale): the false alarms.
    std::map<std::pair<std::string, size_t>, std::pair<int, int>> clean_flags;  // -> (flagged, scored)
    const auto clean_rate = [&](std::string_view check, size_t k) {
      const auto key = std::make_pair(std::string(check), k);
      if (const auto it = clean_flags.find(key); it != clean_flags.end()) return it->second;
      const FaultReport r = check_faults(clean, scaled_thresholds(o.checks, check, o.scales[k]));
      return clean_flags[key] = {static_cast<int>(flagged_by(r, check).size()), r.frames_scored};
    };
    const bool tracked = std::any_of(clean.frames.begin(), clean.frames.end(), [](const FrameEvidence& f) {
      return f.tracker_pose.has_value() && !f.label_visibility.empty();
    });
    for (size_t c = 0; c < cases.size(); ++c) {
      const FaultSpec& spec = cases[c];
      if (expected_check(spec.kind) == "label_visibility" && !tracked) {  // its evidence is track-body's
        progress.advance(1);
        continue;
      }
      SequenceEvidence faulty = clean;
      const auto faults = inject_faults(faulty, spec, splitmix64_at(o.seed, q * 1000 + c));
      std::set<int64_t> fault_frames, near;
      for (const auto& f : faults)
        for (const int64_t i : f.frames) {
          fault_frames.insert(i);
          for (int64_t d = -3; d <= 3; ++d) near.insert(i + d);
        }
      const std::string_view check = expected_check(spec.kind);
      RocCase& rc = result.cases[c];
      for (size_t k = 0; k < o.scales.size(); ++k) {
        const FaultReport r = check_faults(faulty, scaled_thresholds(o.checks, check, o.scales[k]));
        const auto hit = flagged_by(r, check);
        RocPoint& p = rc.points[k];
        p.fault_frames += static_cast<int>(fault_frames.size());
        for (const int64_t i : fault_frames) p.detected += hit.count(i) ? 1 : 0;
        const auto [flagged, scored] = clean_rate(check, k);
        p.false_alarms += flagged;
        p.clean_frames += scored;
        if (o.scales[k] == 1.0 && spec.kind != FaultKind::kClockOffset) {
          std::set<int64_t> scored_frames;
          for (const auto& v : r.verdicts) scored_frames.insert(v.index);
          for (const int64_t i : scored_frames)
            if (!near.count(i)) ++rc.other_frames;
          for (const int64_t i : flagged_by(r))
            if (!near.count(i)) ++rc.other_flags;
        }
      }
      progress.advance(1);
    }
  }
  progress.finish();
  return result;
}

nlohmann::json RocResult::to_json() const {
  nlohmann::json seqs = nlohmann::json::array();
  for (const auto& s : sequences)
    seqs.push_back({{"name", s.name},
                    {"frames_scored", s.frames_scored},
                    {"clean_flagged", s.clean_flagged},
                    {"clock_offset_s", s.clock.estimated ? nlohmann::json(s.clock.offset_s) : nlohmann::json()},
                    {"clock_sigma_s", s.clock.estimated && std::isfinite(s.clock.sigma_s) ? nlohmann::json(s.clock.sigma_s)
                                                                                          : nlohmann::json()}});
  nlohmann::json cs = nlohmann::json::array();
  for (const auto& c : cases) {
    nlohmann::json pts = nlohmann::json::array();
    for (const auto& p : c.points)
      pts.push_back({{"scale", p.scale},
                     {"fault_frames", p.fault_frames},
                     {"detected", p.detected},
                     {"detection_percent", p.detection_percent()},
                     {"clean_frames", p.clean_frames},
                     {"false_alarms", p.false_alarms},
                     {"false_alarm_percent", p.false_alarm_percent()}});
    nlohmann::json j = spec_json(c.spec);
    j["points"] = pts;
    j["other_frames"] = c.other_frames;
    j["other_flags"] = c.other_flags;
    cs.push_back(j);
  }
  return {{"format", "egocap-qc-roc"}, {"version", 1}, {"sequences", seqs}, {"cases", cs}};
}

std::string RocResult::table() const {
  std::string out;
  int scored = 0, flagged = 0;
  for (const auto& s : sequences) {
    scored += s.frames_scored;
    flagged += s.clean_flagged;
    out += fmt::format("{}: {} of {} clean frames flagged; clock {}\n", s.name, s.clean_flagged, s.frames_scored,
                       s.clock.estimated ? fmt::format("{:+.2f} ± {:.2f} ms", 1e3 * s.clock.offset_s, 1e3 * s.clock.sigma_s)
                                         : "not estimated");
  }
  out += fmt::format("clean: {} of {} frames flagged ({:.2f} %)\n", flagged, scored,
                     scored ? 100.0 * flagged / scored : 0.0);
  out += fmt::format("{:<24} {:<16} {:>16} {:>14} {:>14}   ROC (threshold scale: false alarms % / detected %)\n", "fault",
                     "check", "detected", "false alarms", "other flags");
  for (const auto& c : cases) {
    const RocPoint* one = nullptr;
    for (const auto& p : c.points)
      if (p.scale == 1.0) one = &p;
    std::string roc;
    for (const auto& p : c.points)
      roc += fmt::format(" {:g}: {:.2f}/{:.0f}", p.scale, p.false_alarm_percent(), p.detection_percent());
    out += fmt::format("{:<24} {:<16} {:>16} {:>14} {:>14}  {}\n", spec_label(c.spec), expected_check(c.spec.kind),
                       !one ? "–"
                       : one->fault_frames == 0 ? std::string("no track-body")
                                                : fmt::format("{}/{} {:.1f}%", one->detected, one->fault_frames,
                                                              one->detection_percent()),
                       one ? fmt::format("{:.2f} %", one->false_alarm_percent()) : "–",
                       c.other_frames ? fmt::format("{}/{}", c.other_flags, c.other_frames) : "–", roc);
  }
  return out;
}

}  // namespace egocap::validate
