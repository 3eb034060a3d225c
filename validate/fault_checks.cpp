#include "validate/fault_checks.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <map>
#include <type_traits>

#include <Eigen/Dense>
#include <fmt/format.h>

#include "core/error.h"

namespace egocap::validate {
namespace {

constexpr int kHead = static_cast<int>(Label::kHead);

/// Rotation vector of a quaternion (radians).
Vec3 log_rotation(const Eigen::Quaterniond& q) {
  const Eigen::AngleAxisd aa(q.normalized());
  return aa.angle() * aa.axis();
}
Eigen::Quaterniond exp_rotation(const Vec3& v) {
  const double a = v.norm();
  return a < 1e-15 ? Eigen::Quaterniond::Identity() : Eigen::Quaterniond(Eigen::AngleAxisd(a, v / a));
}

/// Least-squares polynomial of degree min(3, n − 1) through (x_k, y_k)
/// evaluated at x = 0 (the x are offsets from the query time).
template <int Dim>
Eigen::Matrix<double, Dim, 1> poly_at_zero(const std::vector<double>& x,
                                           const std::vector<Eigen::Matrix<double, Dim, 1>>& y) {
  const int n = static_cast<int>(x.size());
  const int degree = std::min(3, n - 1);
  Eigen::MatrixXd a(n, degree + 1);
  Eigen::MatrixXd b(n, Dim);
  for (int k = 0; k < n; ++k) {
    double p = 1;
    for (int d = 0; d <= degree; ++d, p *= x[k]) a(k, d) = p;
    b.row(k) = y[k].transpose();
  }
  const Eigen::MatrixXd coeffs = a.colPivHouseholderQr().solve(b);
  return coeffs.row(0).transpose();
}

/// Cubic Lagrange interpolation through the 4 samples around t (times
/// increasing); nullopt outside [times.front(), times.back()].
std::optional<Vec3> interpolate_cubic(const std::vector<double>& times, const std::vector<Vec3>& values, double t) {
  const int n = static_cast<int>(times.size());
  if (n < 2 || t < times.front() || t > times.back()) return std::nullopt;
  int k = static_cast<int>(std::upper_bound(times.begin(), times.end(), t) - times.begin()) - 1;
  k = std::clamp(k, 0, n - 2);
  const int lo = std::clamp(k - 1, 0, std::max(0, n - 4)), hi = std::min(n, lo + 4);
  Vec3 out = Vec3::Zero();
  for (int i = lo; i < hi; ++i) {
    double w = 1;
    for (int j = lo; j < hi; ++j)
      if (j != i) w *= (t - times[j]) / (times[i] - times[j]);
    out += w * values[i];
  }
  return out;
}

double huber_cost(double r, double c) { return r <= c ? r * r : 2 * c * r - c * c; }

/// The clock fit's data: the rig's ok poses (the precise trajectory, 0.2 mm:
/// it is the one interpolated) and the label frames scored at every δ.
struct OffsetProfile {
  std::vector<double> rig_times;
  std::vector<Vec3> rig_translations;
  std::vector<Eigen::Quaterniond> rig_rotations;
  std::vector<double> label_times;
  std::vector<Vec3> label_heads;
};

/// The rig's pose at time t: translation by the cubic through the 4 nearest
/// samples, rotation by slerp between the two around t.
Rigid3 rig_pose_at(const OffsetProfile& p, double t) {
  const int n = static_cast<int>(p.rig_times.size());
  int k = static_cast<int>(std::upper_bound(p.rig_times.begin(), p.rig_times.end(), t) - p.rig_times.begin()) - 1;
  k = std::clamp(k, 0, n - 2);
  const double a = (t - p.rig_times[k]) / (p.rig_times[k + 1] - p.rig_times[k]);
  return Rigid3(p.rig_rotations[k].slerp(a, p.rig_rotations[k + 1]),
                *interpolate_cubic(p.rig_times, p.rig_translations, t));
}

/// Head point in the rig and Huber cost at one δ (IRLS on the closed form):
/// the labels at their own frame times against the rig at t − δ. (The other
/// way round — the labels interpolated — averages their noise between frames,
/// so under a marker-less system's noise the cost dips every half frame and the
/// estimate is pulled there: +13 ms on a 300-frame session, 18 σ.)
std::pair<double, Vec3> offset_cost(const OffsetProfile& p, double delta_s, double huber_m,
                                    std::vector<double>* residuals = nullptr) {
  const size_t n = p.label_times.size();
  std::vector<Rigid3> rig(n);
  for (size_t i = 0; i < n; ++i) rig[i] = rig_pose_at(p, p.label_times[i] - delta_s);
  std::vector<double> w(n, 1.0);
  Vec3 head = Vec3::Zero();
  double cost = 0;
  for (int iter = 0; iter < 4; ++iter) {
    // p minimises Σ w_i |h_i − R_i p − c_i|²: p = Σ w_i R_iᵀ (h_i − c_i) / Σ w_i.
    Vec3 sum = Vec3::Zero();
    double wsum = 0;
    for (size_t i = 0; i < n; ++i) {
      sum += w[i] * (rig[i].rotation.conjugate() * (p.label_heads[i] - rig[i].translation));
      wsum += w[i];
    }
    head = sum / wsum;
    cost = 0;
    if (residuals) residuals->assign(n, 0);
    for (size_t i = 0; i < n; ++i) {
      const double r = (p.label_heads[i] - rig[i] * head).norm();
      cost += huber_cost(r, huber_m);
      w[i] = r <= huber_m ? 1.0 : huber_m / r;
      if (residuals) (*residuals)[i] = r;
    }
  }
  return {cost, head};
}

}  // namespace

void FaultCheckOptions::validate(const std::string& where) const {
  const auto positive = [&](double v, const char* name) {
    if (!(v > 0) || !std::isfinite(v)) throw_input_error(where, "{} must be > 0, got {}", name, v);
  };
  positive(max_offset_frames, "max_offset_frames");
  positive(offset_flag_frames, "offset_flag_frames");
  positive(huber_m, "huber_m");
  positive(glitch_min_mm, "glitch_min_mm");
  positive(glitch_min_deg, "glitch_min_deg");
  positive(swap_margin_m, "swap_margin_m");
  positive(far_from_head_m, "far_from_head_m");
  positive(glitch_head_min_mm, "glitch_head_min_mm");
  positive(glitch_head_sigmas, "glitch_head_sigmas");
  positive(rig_reprojection_min_px, "rig_reprojection_min_px");
  positive(rig_reprojection_sigmas, "rig_reprojection_sigmas");
  positive(rig_reprojection_max_view_px, "rig_reprojection_max_view_px");
  positive(bone_change_m, "bone_change_m");
  positive(bone_change_fraction, "bone_change_fraction");
  positive(frozen_epsilon_m, "frozen_epsilon_m");
  positive(frozen_motion_m, "frozen_motion_m");
  positive(spike_min_m, "spike_min_m");
  positive(spike_sigmas, "spike_sigmas");
  positive(tracker_min_fraction, "tracker_min_fraction");
  positive(tracker_sigmas, "tracker_sigmas");
  positive(visibility_hidden_depth, "visibility_hidden_depth");
  positive(visibility_clear_depth, "visibility_clear_depth");
  if (!(visibility_clear_depth < visibility_hidden_depth))
    throw_input_error(where, "visibility_clear_depth ({}) must be below visibility_hidden_depth ({})",
                      visibility_clear_depth, visibility_hidden_depth);
  if (glitch_half_window < 2 || glitch_half_window > 10)
    throw_input_error(where, "glitch_half_window must be in 2..10, got {}", glitch_half_window);
}

nlohmann::json FaultCheckOptions::to_json() const {
  return {{"max_offset_frames", max_offset_frames}, {"offset_flag_frames", offset_flag_frames},
          {"huber_m", huber_m},                     {"glitch_half_window", glitch_half_window},
          {"glitch_min_mm", glitch_min_mm},         {"glitch_min_deg", glitch_min_deg},
          {"glitch_head_min_mm", glitch_head_min_mm}, {"glitch_head_sigmas", glitch_head_sigmas},
          {"rig_reprojection_min_px", rig_reprojection_min_px}, {"rig_reprojection_sigmas", rig_reprojection_sigmas},
          {"rig_reprojection_max_view_px", rig_reprojection_max_view_px},
          {"bone_change_m", bone_change_m},         {"bone_change_fraction", bone_change_fraction},
          {"swap_margin_m", swap_margin_m},         {"far_from_head_m", far_from_head_m},
          {"frozen_epsilon_m", frozen_epsilon_m},   {"frozen_motion_m", frozen_motion_m},
          {"spike_min_m", spike_min_m},             {"spike_sigmas", spike_sigmas},
          {"tracker_min_fraction", tracker_min_fraction}, {"tracker_sigmas", tracker_sigmas},
          {"visibility_hidden_depth", visibility_hidden_depth}, {"visibility_clear_depth", visibility_clear_depth}};
}

OffsetEstimate estimate_mocap_offset(const SequenceEvidence& s, const FaultCheckOptions& o) {
  o.validate();
  OffsetEstimate out;
  const double frame_s = 1.0 / s.frame_rate_hz;
  const double range_s = o.max_offset_frames * frame_s;
  OffsetProfile p;
  for (const auto& f : s.frames)
    if (f.world_from_rig && !f.weak_rig_pose) {
      p.rig_times.push_back(f.t_s);
      p.rig_translations.push_back(f.world_from_rig->translation);
      p.rig_rotations.push_back(f.world_from_rig->rotation);
    }
  // A label frame is scored when the rig is sampled over t ± (range + a
  // frame) with no gap longer than two frames.
  // gaps_before[k]: how many of the intervals ending at samples 1..k are gaps.
  std::vector<int> gaps_before(p.rig_times.size() + 1, 0);
  for (size_t k = 1; k < p.rig_times.size(); ++k)
    gaps_before[k] = gaps_before[k - 1] + (p.rig_times[k] - p.rig_times[k - 1] > 2.5 * frame_s ? 1 : 0);
  for (const auto& f : s.frames) {
    if (!f.labels_in_world || p.rig_times.size() < 4) continue;
    const double lo = f.t_s - range_s - frame_s, hi = f.t_s + range_s + frame_s;
    if (p.rig_times.front() > lo || p.rig_times.back() < hi) continue;
    // The intervals that overlap [lo, hi]: those ending at samples first..last.
    const size_t first = std::upper_bound(p.rig_times.begin(), p.rig_times.end(), lo) - p.rig_times.begin();
    const size_t last = std::lower_bound(p.rig_times.begin(), p.rig_times.end(), hi) - p.rig_times.begin();
    if (gaps_before[last] - gaps_before[first - 1] > 0) continue;
    p.label_times.push_back(f.t_s);
    p.label_heads.push_back((*f.labels_in_world)[kHead]);
  }
  constexpr int kMinFrames = 10;
  if (static_cast<int>(p.label_times.size()) < kMinFrames) {
    out.reason = fmt::format("{} frames with mocap labels and ok rig poses {:.1f} frames either side ({} needed)",
                             p.label_times.size(), o.max_offset_frames, kMinFrames);
    return out;
  }
  // Grid of a twentieth of a frame, then a parabola over ± half a frame about its minimum.
  const double step = frame_s / 20;
  const int steps = static_cast<int>(std::floor(range_s / step));
  std::vector<double> deltas, costs;
  for (int k = -steps; k <= steps; ++k) {
    deltas.push_back(k * step);
    costs.push_back(offset_cost(p, k * step, o.huber_m).first);
  }
  const int best = static_cast<int>(std::min_element(costs.begin(), costs.end()) - costs.begin());
  const int half = 10;
  const int lo = std::max(0, best - half), hi = std::min(static_cast<int>(costs.size()) - 1, best + half);
  Eigen::MatrixXd a(hi - lo + 1, 3);
  Eigen::VectorXd b(hi - lo + 1);
  for (int k = lo; k <= hi; ++k) {
    const double x = deltas[k] - deltas[best];
    a.row(k - lo) << 1, x, x * x;
    b(k - lo) = costs[k];
  }
  const Eigen::Vector3d c = a.colPivHouseholderQr().solve(b);
  double delta = deltas[best];
  if (c(2) > 0) delta += std::clamp(-c(1) / (2 * c(2)), -half * step, half * step);
  std::vector<double> residuals;
  const auto [cost, head] = offset_cost(p, delta, o.huber_m, &residuals);
  out.estimated = true;
  out.offset_s = delta;
  out.head_in_rig_m = head;
  out.frames = static_cast<int>(p.label_times.size());
  double sq = 0;
  for (const double r : residuals) sq += r * r;
  out.rms_m = std::sqrt(sq / residuals.size());
  // var(δ) = 2 s² / C'' with C the sum of squares, s² = C / (3n − 4).
  const double s2 = cost / std::max(1, 3 * out.frames - 4);
  out.sigma_s = c(2) > 0 ? std::sqrt(2 * s2 / (2 * c(2))) : NAN;
  const bool at_edge = best == 0 || best == static_cast<int>(costs.size()) - 1;
  const double delta_frames = delta / frame_s;
  if (std::abs(delta_frames) >= o.offset_flag_frames && !(std::abs(delta) <= 3 * out.sigma_s)) {
    out.flagged = true;
    out.reason = fmt::format(
        "the mocap labels lag the rig by {:+.2f} frames ({:+.1f} ms ± {:.1f}){}: annotate with the mocap offset {:+.4f} s "
        "added to the one it used",
        delta_frames, 1e3 * delta, 1e3 * out.sigma_s,
        at_edge ? fmt::format(", at the edge of the ± {:.1f} frames searched (the lag may be larger)", o.max_offset_frames)
                : "",
        delta);
  }
  return out;
}

namespace {

/// The rig-glitch statistic of every frame (see the header).
void check_rig_glitches(const SequenceEvidence& s, const FaultCheckOptions& o, const OffsetEstimate& offset,
                        std::vector<FrameVerdict>& out) {
  const int n = static_cast<int>(s.frames.size());
  std::vector<bool> excluded(n, false);
  std::vector<double> trans_mm(n, NAN), rot_deg(n, NAN);
  const auto score = [&](int i) {
    trans_mm[i] = rot_deg[i] = NAN;
    const auto& f = s.frames[i];
    if (!f.world_from_rig) return;
    std::vector<double> x;
    std::vector<Vec3> t, r;
    int before = 0, after = 0, nearest = -1;
    for (int j = std::max(0, i - o.glitch_half_window); j <= std::min(n - 1, i + o.glitch_half_window); ++j) {
      const auto& g = s.frames[j];
      if (j == i || excluded[j] || !g.world_from_rig || g.weak_rig_pose) continue;
      if (nearest < 0 || std::abs(j - i) < std::abs(nearest - i)) nearest = j;
      (j < i ? before : after) += 1;
    }
    if (before < 1 || after < 1 || before + after < 4) return;
    const Eigen::Quaterniond ref = s.frames[nearest].world_from_rig->rotation;
    for (int j = std::max(0, i - o.glitch_half_window); j <= std::min(n - 1, i + o.glitch_half_window); ++j) {
      const auto& g = s.frames[j];
      if (j == i || excluded[j] || !g.world_from_rig || g.weak_rig_pose) continue;
      x.push_back(g.t_s - f.t_s);
      t.push_back(g.world_from_rig->translation);
      r.push_back(log_rotation(ref.conjugate() * g.world_from_rig->rotation));
    }
    const Vec3 t_hat = poly_at_zero<3>(x, t);
    const Eigen::Quaterniond r_hat = ref * exp_rotation(poly_at_zero<3>(x, r));
    trans_mm[i] = 1e3 * (f.world_from_rig->translation - t_hat).norm();
    rot_deg[i] = rad_to_deg(r_hat.angularDistance(f.world_from_rig->rotation));
  };
  // Off the mocap: the head label against its point on the rig (no neighbours
  // needed, so a frame is scored by it even at the sequence's ends).
  std::vector<double> head_mm(n, NAN);
  double head_threshold_mm = INFINITY;
  if (offset.estimated) {
    std::vector<double> all;
    for (int i = 0; i < n; ++i) {
      const auto& f = s.frames[i];
      if (!f.world_from_rig || !f.labels_in_world) continue;
      head_mm[i] = 1e3 * ((*f.labels_in_world)[kHead] - *f.world_from_rig * offset.head_in_rig_m).norm();
      all.push_back(head_mm[i]);
    }
    if (all.size() >= 5) {
      std::nth_element(all.begin(), all.begin() + all.size() / 2, all.end());
      head_threshold_mm = std::max(o.glitch_head_min_mm, o.glitch_head_sigmas * all[all.size() / 2]);
    }
  }
  // Against the images: the pose's reprojection over the static views' corners.
  std::vector<double> reproj_px(n, NAN);
  double reproj_threshold_px = INFINITY;
  {
    std::vector<double> all;
    for (int i = 0; i < n; ++i) {
      const auto& f = s.frames[i];
      if (!f.world_from_rig || !f.static_views_read) continue;
      // Per view its RMS, then the median over the views: a glitch moves
      // every view's board, a corner detected wrongly only one view's.
      std::vector<double> per_view;
      for (const auto& v : f.static_views) {
        const Rigid3 cam_from_rig = v.cam_from_world * *f.world_from_rig;
        double sum = 0;
        int count = 0;
        for (size_t k = 0; k < v.points_in_rig.size(); ++k)
          if (const auto uv = project(v.model, cam_from_rig * v.points_in_rig[k])) {
            sum += (*uv - v.uv_px[k]).squaredNorm();
            ++count;
          }
        // A view this far off shows another board than the pose's (corners
        // numbered the other way round, a grazing view's wrong grid): track-rig
        // rejected it too; a glitch of millimetres moves a view by pixels.
        if (count > 0 && std::sqrt(sum / count) <= o.rig_reprojection_max_view_px) per_view.push_back(std::sqrt(sum / count));
      }
      if (per_view.empty()) continue;
      std::sort(per_view.begin(), per_view.end());
      const size_t h = per_view.size() / 2;
      reproj_px[i] = per_view.size() % 2 ? per_view[h] : 0.5 * (per_view[h - 1] + per_view[h]);
      all.push_back(reproj_px[i]);
    }
    if (all.size() >= 5) {
      std::nth_element(all.begin(), all.begin() + all.size() / 2, all.end());
      reproj_threshold_px = std::max(o.rig_reprojection_min_px, o.rig_reprojection_sigmas * all[all.size() / 2]);
    }
  }
  const auto badness = [&](int i) {
    const double head = std::isfinite(head_mm[i]) ? head_mm[i] / head_threshold_mm : 0.0;
    const double images = std::isfinite(reproj_px[i]) ? reproj_px[i] / reproj_threshold_px : 0.0;
    return std::isnan(trans_mm[i])
               ? std::max(head, images)
               : std::max({trans_mm[i] / o.glitch_min_mm, rot_deg[i] / o.glitch_min_deg, head, images});
  };
  for (int i = 0; i < n; ++i) score(i);
  std::vector<bool> flagged(n, false);
  std::vector<double> flagged_mm(n, NAN), flagged_deg(n, NAN);
  for (;;) {
    int worst = -1;
    for (int i = 0; i < n; ++i)
      if (!flagged[i] && badness(i) > 1 && (worst < 0 || badness(i) > badness(worst))) worst = i;
    if (worst < 0) break;
    flagged[worst] = excluded[worst] = true;
    flagged_mm[worst] = trans_mm[worst];
    flagged_deg[worst] = rot_deg[worst];
    for (int i = std::max(0, worst - o.glitch_half_window); i <= std::min(n - 1, worst + o.glitch_half_window); ++i)
      if (!flagged[i]) score(i);
  }
  for (int i = 0; i < n; ++i) {
    const auto& f = s.frames[i];
    const double mm = flagged[i] ? flagged_mm[i] : trans_mm[i], deg = flagged[i] ? flagged_deg[i] : rot_deg[i];
    if (std::isnan(mm) && std::isnan(head_mm[i]) && std::isnan(reproj_px[i])) continue;
    FrameVerdict v{f.index, "rig_glitch", std::isnan(mm) ? head_mm[i] : mm, flagged[i], "", ""};
    const std::string neighbours =
        std::isnan(mm) ? "too few neighbours to compare its motion"
                       : fmt::format("{:.1f} mm / {:.2f}° from its neighbours' motion", mm, deg);
    const std::string head = std::isnan(head_mm[i])
                                 ? ""
                                 : fmt::format("; the mocap head {:.1f} mm from its point on the rig", head_mm[i]);
    const std::string images =
        std::isnan(reproj_px[i]) ? ""
                                 : fmt::format("; it reprojects the board {:.2f} px RMS off the corners of its static views",
                                               reproj_px[i]);
    v.message = fmt::format("rig pose {}{}{}{}{}", neighbours, head, images, f.weak_rig_pose ? " (a single-view pose)" : "",
                            flagged[i] ? fmt::format(" (thresholds {:.1f} mm / {:.2f}° / {:.1f} mm{})", o.glitch_min_mm,
                                                     o.glitch_min_deg, head_threshold_mm,
                                                     std::isfinite(reproj_threshold_px)
                                                         ? fmt::format(" / {:.2f} px", reproj_threshold_px)
                                                         : "")
                                       : "");
    out.push_back(std::move(v));
  }
}

void check_left_right(const SequenceEvidence& s, const FaultCheckOptions& o, std::vector<FrameVerdict>& out) {
  const Vec3 baseline = s.left_camera_in_rig - s.right_camera_in_rig;
  if (baseline.norm() < 1e-3) return;  // no way to tell left from right
  using L = Label;
  static constexpr std::array<std::pair<L, L>, 4> kPairs = {{{L::kLeftShoulder, L::kRightShoulder},
                                                              {L::kLeftElbow, L::kRightElbow},
                                                              {L::kLeftHip, L::kRightHip},
                                                              {L::kLeftKnee, L::kRightKnee}}};
  for (const auto& f : s.frames) {
    if (!f.world_from_rig || !f.labels_in_world) continue;
    const Vec3 left_dir = (f.world_from_rig->rotation * baseline).normalized();
    double worst = INFINITY;
    std::string wrong;
    for (const auto& [l, r] : kPairs) {
      const double d = ((*f.labels_in_world)[static_cast<int>(l)] - (*f.labels_in_world)[static_cast<int>(r)]).dot(left_dir);
      worst = std::min(worst, d);
      if (d < -o.swap_margin_m)
        wrong += fmt::format("{}{} {:.0f} mm right of {}", wrong.empty() ? "" : ", ", label_name(l), -1e3 * d,
                             label_name(r));
    }
    FrameVerdict v{f.index, "left_right_swap", worst, !wrong.empty(), "", ""};
    v.message = wrong.empty()
                    ? fmt::format("left labels {:.0f} mm or more to the left of the right ones", 1e3 * worst)
                    : fmt::format("left and right exchanged? {} (seen from the rig: left is towards the left "
                                  "fisheye camera)",
                                  wrong);
    out.push_back(std::move(v));
  }
}

/// The label at the other end of a label's bone (the head's: the neck).
int bone_partner(int label) {
  if (label == kHead) return static_cast<int>(Label::kNeck);
  for (const auto& [a, b] : kLabelBones)
    if (b == label) return a;
  return kHead;
}

void check_mocap_joints(const SequenceEvidence& s, const FaultCheckOptions& o, std::vector<FrameVerdict>& out,
                        std::array<double, kNumLabels>& thresholds) {
  thresholds.fill(NAN);
  const int n = static_cast<int>(s.frames.size());
  // Per label: the spike residual at each frame, iteratively (see the header).
  std::vector<std::array<double, kNumLabels>> spike(n);
  std::vector<std::array<std::string, kNumLabels>> why(n);
  for (auto& a : spike) a.fill(NAN);
  constexpr int kHalf = 5, kTrim = 4;
  for (int l = 0; l < kNumLabels; ++l) {
    std::vector<bool> excluded(n, false), flagged(n, false);
    std::vector<double> r(n, NAN);
    const int partner_label = bone_partner(l);
    std::vector<double> lengths;
    for (const auto& f : s.frames)
      if (f.labels_in_world) lengths.push_back(((*f.labels_in_world)[l] - (*f.labels_in_world)[partner_label]).norm());
    double median_length = NAN;
    if (!lengths.empty()) {
      std::nth_element(lengths.begin(), lengths.begin() + lengths.size() / 2, lengths.end());
      median_length = lengths[lengths.size() / 2];
    }
    const double bone_tolerance = std::max(o.bone_change_m, o.bone_change_fraction * median_length);
    for (int i = 0; i < n; ++i) {
      const auto& f = s.frames[i];
      if (!f.labels_in_world) continue;
      const auto& p = *f.labels_in_world;
      const double length = (p[l] - p[partner_label]).norm();
      if ((p[l] - p[kHead]).norm() > o.far_from_head_m || std::abs(length - median_length) > bone_tolerance) {
        excluded[i] = true;
        why[i][l] = fmt::format("{} {:.2f} m from {} (its median {:.2f} m), {:.2f} m from the head: a zeroed or lost "
                                "joint?",
                                label_name(static_cast<Label>(l)), length, label_name(static_cast<Label>(partner_label)),
                                median_length, (p[l] - p[kHead]).norm());
      } else if (i > 0 && s.frames[i - 1].labels_in_world) {
        const auto& q = *s.frames[i - 1].labels_in_world;
        const int partner = bone_partner(l);
        if ((p[l] - q[l]).norm() < o.frozen_epsilon_m && (p[partner] - q[partner]).norm() > o.frozen_motion_m) {
          excluded[i] = true;
          why[i][l] = fmt::format("{} frozen (unchanged since the frame before while {} moved {:.0f} mm)",
                                  label_name(static_cast<Label>(l)), label_name(static_cast<Label>(partner)),
                                  1e3 * (p[partner] - q[partner]).norm());
        }
      }
    }
    // Trimmed least squares: of the ± kHalf neighbours, the cubic through the
    // subset of all but up to kTrim of them that fits them best, so that a
    // fault spanning a few frames does not bend its clean neighbours' fits.
    const auto score = [&](int i) {
      r[i] = NAN;
      if (!s.frames[i].labels_in_world || excluded[i]) return;
      std::vector<double> x;
      std::vector<Vec3> y;
      for (int j = std::max(0, i - kHalf); j <= std::min(n - 1, i + kHalf); ++j) {
        if (j == i || excluded[j] || !s.frames[j].labels_in_world) continue;
        x.push_back(s.frames[j].t_s - s.frames[i].t_s);
        y.push_back((*s.frames[j].labels_in_world)[l]);
      }
      const int m = static_cast<int>(x.size());
      if (m < 6 || std::none_of(x.begin(), x.end(), [](double v) { return v < 0; }) ||
          std::none_of(x.begin(), x.end(), [](double v) { return v > 0; }))
        return;
      const int keep = std::max(6, m - kTrim);
      // Per point: its cubic basis (time in frames, for conditioning) and the
      // normal equations' terms; each subset sums them and solves 4x4.
      const double frame_s = 1.0 / s.frame_rate_hz;
      std::vector<Eigen::Vector4d> basis(m);
      for (int k = 0; k < m; ++k) {
        const double u = x[k] / frame_s;
        basis[k] << 1, u, u * u, u * u * u;
      }
      double best_cost = INFINITY;
      Vec3 best = Vec3::Zero();
      for (unsigned mask = 0; mask < (1u << m); ++mask) {
        if (std::popcount(mask) != keep) continue;
        bool before = false, after = false;
        Eigen::Matrix4d ata = Eigen::Matrix4d::Zero();
        Eigen::Matrix<double, 4, 3> atb = Eigen::Matrix<double, 4, 3>::Zero();
        for (int k = 0; k < m; ++k)
          if (mask & (1u << k)) {
            (x[k] < 0 ? before : after) = true;
            ata.noalias() += basis[k] * basis[k].transpose();
            atb.noalias() += basis[k] * y[k].transpose();
          }
        if (!before || !after) continue;  // both sides of the frame
        const Eigen::Matrix<double, 4, 3> c = ata.ldlt().solve(atb);
        double cost = 0;
        for (int k = 0; k < m; ++k)
          if (mask & (1u << k)) cost += (c.transpose() * basis[k] - y[k]).squaredNorm();
        if (cost < best_cost) best_cost = cost, best = c.row(0).transpose();
      }
      if (std::isfinite(best_cost)) r[i] = ((*s.frames[i].labels_in_world)[l] - best).norm();
    };
    for (int i = 0; i < n; ++i) score(i);
    std::vector<double> finite;
    for (const double v : r)
      if (std::isfinite(v)) finite.push_back(v);
    if (finite.size() < 5) continue;
    std::nth_element(finite.begin(), finite.begin() + finite.size() / 2, finite.end());
    const double threshold = std::max(o.spike_min_m, o.spike_sigmas * finite[finite.size() / 2]);
    thresholds[l] = threshold;
    for (int i = 0; i < n; ++i) {
      if (!std::isfinite(r[i]) || r[i] <= threshold) continue;
      flagged[i] = true;
      spike[i][l] = r[i];
      why[i][l] = fmt::format("{} spikes {:.0f} mm off its neighbours' motion (threshold {:.0f} mm)",
                              label_name(static_cast<Label>(l)), 1e3 * r[i], 1e3 * threshold);
    }
    for (int i = 0; i < n; ++i)
      if (!flagged[i]) spike[i][l] = r[i];
  }
  for (int i = 0; i < n; ++i) {
    if (!s.frames[i].labels_in_world) continue;
    double worst = 0;
    int worst_label = 0;
    std::string reasons;
    for (int l = 0; l < kNumLabels; ++l) {
      if (std::isfinite(spike[i][l]) && spike[i][l] > worst) worst = spike[i][l], worst_label = l;
      if (!why[i][l].empty()) reasons += (reasons.empty() ? "" : "; ") + why[i][l];
    }
    FrameVerdict v{s.frames[i].index, "mocap_joint", worst, !reasons.empty(), reasons, ""};
    if (reasons.empty())
      v.message = fmt::format("largest jump off the neighbours' motion: {} {:.0f} mm",
                              label_name(static_cast<Label>(worst_label)), 1e3 * worst);
    out.push_back(std::move(v));
  }
}

void check_tracker_agreement(const SequenceEvidence& s, const FaultCheckOptions& o, std::vector<FrameVerdict>& out) {
  struct ViewScore {
    size_t frame;
    size_t camera;
    double mean_px;
    int labels;
    int worst_label;
    double worst_px;
  };
  std::vector<ViewScore> scores;
  for (size_t i = 0; i < s.frames.size(); ++i) {
    const auto& f = s.frames[i];
    if (!f.world_from_rig || !f.labels_in_world || !f.tracker_in_world) continue;
    for (size_t c = 0; c < s.fisheyes.size(); ++c) {
      const FisheyeView& v = s.fisheyes[c];
      const Rigid3 cam_from_world = (*f.world_from_rig * v.rig_from_camera).inverse();
      const int w = image_width(v.model), h = image_height(v.model);
      const auto inside = [&](const std::optional<Vec2>& uv) {
        return uv && uv->x() >= 0 && uv->y() >= 0 && uv->x() < w && uv->y() < h;
      };
      ViewScore vs{i, c, 0, 0, 0, 0};
      for (int l = 1; l < kNumLabels; ++l) {
        const auto a = project(v.model, cam_from_world * (*f.labels_in_world)[l]);
        const auto b = project(v.model, cam_from_world * (*f.tracker_in_world)[l]);
        if (!inside(a) || !inside(b)) continue;
        const double d = (*a - *b).norm();
        vs.mean_px += d;
        ++vs.labels;
        if (d > vs.worst_px) vs.worst_px = d, vs.worst_label = l;
      }
      if (vs.labels == 0) continue;
      vs.mean_px /= vs.labels;
      scores.push_back(vs);
    }
  }
  if (scores.empty()) return;
  const auto median_of = [&](auto member) {
    std::vector<double> v;
    for (const auto& x : scores) v.push_back(x.*member);
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  const double median_mean = median_of(&ViewScore::mean_px);
  for (const auto& v : scores) {
    const FisheyeView& cam = s.fisheyes[v.camera];
    const double h = image_height(cam.model);
    const double mean_threshold = std::max(o.tracker_min_fraction * h, o.tracker_sigmas * median_mean);
    // (A worst-label test beside the mean — 5 % of the height, 3 × the median
    // worst — flagged 38 of 300 clean frames behind the stochastic tracker.)
    const bool flagged = v.mean_px > mean_threshold;
    FrameVerdict fv{s.frames[v.frame].index, "tracker_agreement", v.mean_px, flagged, "", cam.name};
    fv.message = fmt::format("labels {:.1f} px from the tracker's joints on average over {} (worst {} {:.1f} px){}",
                             v.mean_px, v.labels, label_name(static_cast<Label>(v.worst_label)), v.worst_px,
                             flagged ? fmt::format(": above {:.1f} px, the images disagree with the labels",
                                                   mean_threshold)
                                     : "");
    out.push_back(std::move(fv));
  }
}

}  // namespace

namespace {
/// The lens's distortion centre (u, v), pixels.
Vec2 lens_centre(const CameraModel& model) {
  return std::visit(
      [](const auto& m) -> Vec2 {
        if constexpr (std::is_same_v<std::decay_t<decltype(m)>, OCamCamera>) return Vec2(m.yc, m.xc);  // xc: row
        else return Vec2(m.cx, m.cy);
      },
      model);
}
bool same_lens(const CameraModel& a, const CameraModel& b) {
  const auto* x = std::get_if<OCamCamera>(&a);
  const auto* y = std::get_if<OCamCamera>(&b);
  if (x && y)
    return x->pol == y->pol && x->invpol == y->invpol && x->xc == y->xc && x->yc == y->yc && x->c == y->c &&
           x->d == y->d && x->e == y->e && x->width == y->width && x->height == y->height;
  const auto* p = std::get_if<PinholeCamera>(&a);
  const auto* q = std::get_if<PinholeCamera>(&b);
  return p && q && p->fx == q->fx && p->fy == q->fy && p->cx == q->cx && p->cy == q->cy && p->distortion == q->distortion;
}
}  // namespace

std::array<LensCheck, 2> check_lens_files(const LensEvidence& left, const LensEvidence& right, double margin_px,
                                          double max_own_px) {
  const LensEvidence* cams[2] = {&left, &right};
  std::array<LensCheck, 2> out;
  for (int k = 0; k < 2; ++k)
    if (cams[k]->circle_centre_px) {
      out[k].own_px = (*cams[k]->circle_centre_px - lens_centre(cams[k]->model)).norm();
      out[k].crossed_px = (*cams[k]->circle_centre_px - lens_centre(cams[1 - k]->model)).norm();
    }
  const bool both = cams[0]->circle_centre_px && cams[1]->circle_centre_px;
  const bool same = same_lens(left.model, right.model);
  const bool exchanged = both && !same && out[0].crossed_px + margin_px < out[0].own_px &&
                         out[1].crossed_px + margin_px < out[1].own_px;
  for (int k = 0; k < 2; ++k) {
    LensCheck& c = out[k];
    const std::string& me = cams[k]->camera;
    const std::string& other = cams[1 - k]->camera;
    if (!cams[k]->circle_centre_px) {
      c.message = fmt::format("{}: no image circle measured in its frames (the lens covers the sensor?)", me);
      continue;
    }
    const std::string figures = fmt::format("{}'s image circle is {:.1f} px from its lens file's centre, {:.1f} px from "
                                            "{}'s",
                                            me, c.own_px, c.crossed_px, other);
    if (same) {
      c.flagged = true;
      c.message = fmt::format("{} and {} have the same lens file (one camera's calibration given to both); {}", left.camera,
                              right.camera, figures);
    } else if (exchanged) {
      c.flagged = true;
      c.message = figures + ": the two cameras' lens files (or their image folders) are exchanged?";
    } else if (c.own_px > max_own_px) {
      c.flagged = true;
      c.message = fmt::format("{} (above {:.0f} px): its lens file is not this lens's", figures, max_own_px);
    } else {
      c.message = figures;
    }
  }
  return out;
}

OnBody labels_on_body(const cv::Mat& alpha, const std::vector<Vec2>& uv_px, int radius_px) {
  if (alpha.type() != CV_32F) throw_input_error("labels_on_body", "expected a CV_32F matte, got type {}", alpha.type());
  OnBody out;
  for (const Vec2& uv : uv_px) {
    if (!uv.allFinite()) continue;
    const int u = static_cast<int>(std::lround(uv.x())), v = static_cast<int>(std::lround(uv.y()));
    if (u < 0 || v < 0 || u >= alpha.cols || v >= alpha.rows) continue;
    ++out.labels;
    bool on = false;
    for (int y = std::max(0, v - radius_px); y <= std::min(alpha.rows - 1, v + radius_px) && !on; ++y)
      for (int x = std::max(0, u - radius_px); x <= std::min(alpha.cols - 1, u + radius_px) && !on; ++x)
        on = alpha.at<float>(y, x) >= 0.5f;
    out.on_body += on ? 1 : 0;
  }
  return out;
}

std::string FaultReport::brief() const {
  std::map<std::string, int> per_check;
  for (const auto& v : verdicts)
    if (v.flagged) ++per_check[v.check];
  std::string checks;
  for (const auto& [name, count] : per_check) checks += fmt::format("{}{} {}", checks.empty() ? "" : ", ", name, count);
  return fmt::format("{} of {} frames flagged{}{}; clock: {}", frames_flagged, frames_scored,
                     checks.empty() ? "" : ": ", checks,
                     offset.estimated ? fmt::format("mocap {:+.2f} ms ± {:.2f} against the rig{}", 1e3 * offset.offset_s,
                                                    1e3 * offset.sigma_s, offset.flagged ? " (FLAGGED)" : "")
                                      : "not estimated (" + offset.reason + ")");
}

FaultReport check_faults(const SequenceEvidence& s, const FaultCheckOptions& o) {
  o.validate();
  FaultReport report;
  report.offset = estimate_mocap_offset(s, o);
  std::vector<FrameVerdict> all;
  if (report.offset.estimated)
    for (const auto& f : s.frames)
      if (f.labels_in_world)
        all.push_back({f.index, "mocap_offset", report.offset.offset_s, report.offset.flagged,
                       report.offset.flagged ? report.offset.reason
                                             : fmt::format("mocap {:+.2f} ms ± {:.2f} against the rig",
                                                           1e3 * report.offset.offset_s, 1e3 * report.offset.sigma_s),
                       ""});
  check_rig_glitches(s, o, report.offset, all);
  check_left_right(s, o, all);
  check_mocap_joints(s, o, all, report.spike_threshold_m);
  check_tracker_agreement(s, o, all);
  check_label_visibility(s, o, all);
  report.verdicts = std::move(all);
  report.tally();
  return report;
}

void FaultReport::tally() {
  std::stable_sort(verdicts.begin(), verdicts.end(), [](const FrameVerdict& a, const FrameVerdict& b) {
    return a.index != b.index ? a.index < b.index : a.check < b.check;
  });
  std::map<int64_t, bool> frames;
  for (const auto& v : verdicts) frames[v.index] = frames[v.index] || v.flagged;
  frames_scored = static_cast<int>(frames.size());
  frames_flagged = 0;
  for (const auto& [index, flagged] : frames) frames_flagged += flagged ? 1 : 0;
}

}  // namespace egocap::validate
