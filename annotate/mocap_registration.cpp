#include "annotate/mocap_registration.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <fmt/format.h>

#include "core/camera_io.h"
#include "core/error.h"

namespace egocap::annotate {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// The fit at one offset: Umeyama's similarity (rotation and translation,
/// scale when asked) from the mocap head to the rig's position, then
/// Gauss-Newton on every parameter (rotation, translation, head point, scale)
/// for `gauss_newton` iterations or until the step is below 1e-12. Returns the
/// mean squared residual (infinity when the pairs are too few or degenerate).
struct ClosedForm {
  double mean_sq = std::numeric_limits<double>::infinity();
  double scale = 1;
  Mat3 rotation = Mat3::Identity();
  Vec3 translation = Vec3::Zero();
  Vec3 head_in_rig = Vec3::Zero();
};

ClosedForm closed_form_fit(const std::vector<const Rigid3*>& rig, const std::vector<Vec3>& mocap, bool with_scale,
                           const std::optional<Rigid3>& fixed_world, int gauss_newton) {
  ClosedForm f;
  const int n = static_cast<int>(rig.size());
  if (n < 3) return f;
  if (fixed_world) {
    f.rotation = fixed_world->rotation_matrix();
    f.translation = fixed_world->translation;
    with_scale = false;
  } else {
    Eigen::Matrix3Xd src(3, n), dst(3, n);
    for (int i = 0; i < n; ++i) {
      src.col(i) = mocap[i];
      dst.col(i) = rig[i]->translation;
    }
    const Eigen::Matrix4d sim = Eigen::umeyama(src, dst, with_scale);
    if (!sim.allFinite()) return f;
    const Mat3 sr = sim.topLeftCorner<3, 3>();
    f.scale = with_scale ? std::cbrt(sr.determinant()) : 1.0;
    if (!(f.scale > 0)) return ClosedForm{};
    f.rotation = sr / f.scale;
    f.translation = sim.topRightCorner<3, 1>();
  }
  // r_i = R_i h + t_i − s R m_i − t; with q_i = s R m_i and exp(ω) q ≈ q + ω × q:
  //   ∂r/∂ω = [q_i]×, ∂r/∂t = −I, ∂r/∂h = R_i, ∂r/∂s = −R m_i.
  // A small ridge keeps the head point determined when the head never turned;
  // the refinement's covariance then reports it as free.
  using Mat10 = Eigen::Matrix<double, 10, 10>;
  using Vec10 = Eigen::Matrix<double, 10, 1>;
  const double ridge = 1e-9 * n;
  for (int iteration = 0; iteration < gauss_newton; ++iteration) {
    Mat10 jtj = Mat10::Zero();
    Vec10 jtr = Vec10::Zero();
    for (int i = 0; i < n; ++i) {
      const Mat3 ri = rig[i]->rotation_matrix();
      const Vec3 rm = f.rotation * mocap[i];
      const Vec3 q = f.scale * rm;
      const Vec3 r = ri * f.head_in_rig + rig[i]->translation - q - f.translation;
      Eigen::Matrix<double, 3, 10> j;
      j.block<3, 3>(0, 0) << 0, -q.z(), q.y(), q.z(), 0, -q.x(), -q.y(), q.x(), 0;
      j.block<3, 3>(0, 3) = -Mat3::Identity();
      j.block<3, 3>(0, 6) = ri;
      j.col(9) = -rm;
      jtj += j.transpose() * j;
      jtr += j.transpose() * r;
    }
    jtj.block<3, 3>(6, 6) += ridge * Mat3::Identity();
    // Fixed parameters: their rows and columns out, their steps zero.
    const auto fix = [&](int k) {
      jtj.row(k).setZero();
      jtj.col(k).setZero();
      jtj(k, k) = 1;
      jtr(k) = 0;
    };
    if (!with_scale) fix(9);
    if (fixed_world)
      for (int k = 0; k < 6; ++k) fix(k);
    const Vec10 step = -jtj.ldlt().solve(jtr);
    if (!step.allFinite()) return ClosedForm{};
    const Vec3 w = step.head<3>();
    if (w.norm() > 0) f.rotation = Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix() * f.rotation;
    f.translation += step.segment<3>(3);
    f.head_in_rig += step.segment<3>(6);
    f.scale += step(9);
    if (!(f.scale > 0)) return ClosedForm{};
    if (step.norm() < 1e-12) break;
  }
  double sum = 0;
  for (int i = 0; i < n; ++i)
    sum += (*rig[i] * f.head_in_rig - (f.scale * f.rotation * mocap[i] + f.translation)).squaredNorm();
  f.mean_sq = sum / n;
  return f;
}

/// r = world_from_rig · h − (s · exp(ω) R0 · m + t), m the mocap head at the
/// frame's mocap time (the offset is found before, by its profile).
struct HeadResidual {
  Vec3 mocap_head;
  Mat3 rig_rotation;
  Vec3 rig_translation;
  Mat3 rotation0;

  template <typename T>
  bool operator()(const T* omega, const T* translation, const T* head_in_rig, const T* scale, T* r) const {
    T q[3], rq[3];
    for (int k = 0; k < 3; ++k)
      q[k] = T(rotation0(k, 0) * mocap_head[0] + rotation0(k, 1) * mocap_head[1] + rotation0(k, 2) * mocap_head[2]);
    ceres::AngleAxisRotatePoint(omega, q, rq);
    for (int k = 0; k < 3; ++k)
      r[k] = T(rig_rotation(k, 0)) * head_in_rig[0] + T(rig_rotation(k, 1)) * head_in_rig[1] +
             T(rig_rotation(k, 2)) * head_in_rig[2] + T(rig_translation[k]) - (scale[0] * rq[k] + translation[k]);
    return true;
  }
};

/// A number for JSON: NaN or infinity (unknown, unset) as null.
nlohmann::json num(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

double largest_sigma(const double* cov3x3) {
  const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> c(cov3x3);
  const Eigen::SelfAdjointEigenSolver<Mat3> es(0.5 * (c + c.transpose()));
  return std::sqrt(std::max(0.0, es.eigenvalues().maxCoeff()));
}

}  // namespace

MocapHeadTrack mocap_head_track(const MocapClip& clip, const ResolvedMapping& mapping) {
  MocapHeadTrack track;
  track.source = clip.source();
  const int n = clip.num_samples();
  track.times_s.reserve(static_cast<size_t>(n));
  track.positions_m.reserve(static_cast<size_t>(n));
  constexpr int kHead = static_cast<int>(Label::kHead);
  for (int i = 0; i < n; ++i) {
    track.times_s.push_back(clip.sample_time_s(i));
    track.positions_m.push_back(label_points(mapping, clip.sample_index(i))[kHead]);
  }
  return track;
}

void MocapRegistrationOptions::validate(const std::string& where) const {
  const bool min_given = std::isfinite(offset_min_s), max_given = std::isfinite(offset_max_s);
  const bool min_unset = std::isnan(offset_min_s), max_unset = std::isnan(offset_max_s);
  if (!((min_given && max_given) || (min_unset && max_unset)))
    throw_input_error(where, "offset_min_s and offset_max_s: expected both finite or both unset (NaN), got {} and {}",
                      offset_min_s, offset_max_s);
  if (min_given && !(offset_min_s <= offset_max_s))
    throw_input_error(where, "offset_min_s ({}) must not exceed offset_max_s ({})", offset_min_s, offset_max_s);
  if (!(min_overlap > 0 && min_overlap <= 1)) throw_input_error(where, "min_overlap: expected (0, 1], got {}", min_overlap);
  if (!(huber_m > 0 && std::isfinite(huber_m))) throw_input_error(where, "huber_m: expected > 0 metres, got {}", huber_m);
  if (!(max_rms_m > 0 && std::isfinite(max_rms_m)))
    throw_input_error(where, "max_rms_m: expected > 0 metres, got {}", max_rms_m);
  if (min_frames < 4) throw_input_error(where, "min_frames: expected >= 4, got {}", min_frames);
  if (search_samples < min_frames)
    throw_input_error(where, "search_samples: expected >= min_frames ({}), got {}", min_frames, search_samples);
  if (max_iterations < 1) throw_input_error(where, "max_iterations: expected >= 1, got {}", max_iterations);
  if (fixed_world_from_mocap && estimate_scale)
    throw_input_error(where, "estimate_scale: a given world (fixed_world_from_mocap) has no scale to estimate");
}

nlohmann::json MocapRegistrationOptions::to_json() const {
  return {{"world", fixed_world_from_mocap ? nlohmann::json{{"given", rigid_to_json(*fixed_world_from_mocap)}}
                                           : nlohmann::json("estimated")},
          {"offset_min_s", num(offset_min_s)}, {"offset_max_s", num(offset_max_s)}, {"min_overlap", min_overlap},
          {"estimate_scale", estimate_scale}, {"huber_m", huber_m},         {"max_rms_m", max_rms_m},
          {"min_frames", min_frames},         {"search_samples", search_samples}, {"max_iterations", max_iterations}};
}

std::string MocapRegistrationResult::brief() const {
  const Vec3 t = world_from_mocap.translation;
  std::string s = fmt::format(
      "offset {:.4f} s ± {:.2f} ms; world_from_mocap rotation {:.3f}° ± {:.3f}°, translation ({:.4f}, {:.4f}, {:.4f}) m "
      "± {:.2f} mm",
      offset_s, 1e3 * sigma_offset_s, Eigen::AngleAxisd(world_from_mocap.rotation).angle() * 180.0 / kPi,
      sigma_rotation_rad * 180.0 / kPi, t.x(), t.y(), t.z(), 1e3 * sigma_translation_m);
  if (sigma_scale > 0 || scale != 1.0) s += fmt::format(", scale {:.5f} ± {:.5f}", scale, sigma_scale);
  s += fmt::format("; head in rig ({:.4f}, {:.4f}, {:.4f}) m ± {:.2f} mm; RMS {:.2f} mm over {} mocap samples",
                   head_in_rig_m.x(), head_in_rig_m.y(), head_in_rig_m.z(), 1e3 * sigma_head_in_rig_m, 1e3 * rms_m,
                   samples_used);
  if (samples_beyond_huber > 0) s += fmt::format(" ({} beyond the Huber scale)", samples_beyond_huber);
  if (frames_outside_clip > 0) s += fmt::format("; {} video frames outside the mocap", frames_outside_clip);
  return s;
}

nlohmann::json MocapRegistrationResult::to_json() const {
  return {{"offset_s", offset_s},
          {"sigma_offset_s", num(sigma_offset_s)},
          {"world_from_mocap", rigid_to_json(world_from_mocap)},
          {"scale", scale},
          {"sigma_scale", num(sigma_scale)},
          {"sigma_rotation_rad", num(sigma_rotation_rad)},
          {"sigma_translation_m", num(sigma_translation_m)},
          {"head_in_rig_m", {head_in_rig_m.x(), head_in_rig_m.y(), head_in_rig_m.z()}},
          {"sigma_head_in_rig_m", num(sigma_head_in_rig_m)},
          {"rms_m", rms_m},
          {"max_residual_m", max_residual_m},
          {"samples_used", samples_used},
          {"samples_beyond_huber", samples_beyond_huber},
          {"frames_with_mocap", frames_with_mocap},
          {"frames_outside_clip", frames_outside_clip},
          {"runner_up_offset_s", num(runner_up_offset_s)},
          {"runner_up_cost_ratio", num(runner_up_cost_ratio)},
          {"search_step_s", search_step_s},
          {"offsets_searched", offsets_searched},
          {"iterations", iterations},
          {"converged", converged},
          {"warnings", warnings},
          {"model", "x_world = scale * R * x_mocap + t; t_mocap = t_video + offset_s; "
                    "world_from_rig(t_mocap - offset_s) * head_in_rig = x_world(head_mocap(t_mocap))"}};
}

MocapRegistrationResult register_mocap(const std::vector<RigSample>& rig_in, const MocapHeadTrack& head,
                                       const MocapRegistrationOptions& o, const std::string& where) {
  o.validate(where + ": registration options");
  if (head.times_s.size() < 2 || head.times_s.size() != head.positions_m.size())
    throw_input_error(where, "mocap {}: expected at least 2 head samples", head.source);
  std::vector<RigSample> rig = rig_in;
  std::sort(rig.begin(), rig.end(), [](const RigSample& a, const RigSample& b) { return a.t_video_s < b.t_video_s; });
  const int n_rig = static_cast<int>(rig.size());
  if (n_rig < o.min_frames)
    throw_input_error(where,
                      "registering the mocap needs at least {} frames with an ok rig pose, got {} (run track-rig "
                      "first)",
                      o.min_frames, n_rig);
  const double start = head.times_s.front(), end = head.times_s.back();
  const double t_first = rig.front().t_video_s, t_last = rig.back().t_video_s;
  std::vector<double> dv;
  for (int i = 1; i < n_rig; ++i) dv.push_back(rig[i].t_video_s - rig[i - 1].t_video_s);
  std::nth_element(dv.begin(), dv.begin() + dv.size() / 2, dv.end());
  const double video_dt = dv[dv.size() / 2];
  const double mocap_dt = (end - start) / static_cast<double>(head.times_s.size() - 1);
  if (!(video_dt > 0) || !(mocap_dt > 0))
    throw_input_error(where, "mocap {}: expected increasing video and mocap times", head.source);

  // The rig at any video time between two ok poses at most 1.5 frames apart,
  // nullopt across a gap or outside: rotation by slerp (exact for a steady
  // turn), translation by Catmull-Rom where the neighbours on both sides are
  // evenly spaced, else linear (a linear chord is a·dt²/8 off: 0.5 mm for a
  // walking head's bob at 30 Hz, and it biases the offset).
  const auto evenly_spaced = [&](size_t i, size_t j) {
    return std::abs((rig[j].t_video_s - rig[i].t_video_s) - video_dt * static_cast<double>(j - i)) <
           0.25 * video_dt * static_cast<double>(j - i);
  };
  const auto bracket = [&](double t) -> std::optional<size_t> {  // index b with t in [t_{b-1}, t_b], no gap
    if (t < t_first || t > t_last) return std::nullopt;
    auto it = std::upper_bound(rig.begin(), rig.end(), t, [](double x, const RigSample& s) { return x < s.t_video_s; });
    const size_t b = it == rig.end() ? rig.size() - 1 : static_cast<size_t>(it - rig.begin());
    if (b == 0 || rig[b].t_video_s - rig[b - 1].t_video_s > 1.5 * video_dt) return std::nullopt;
    return b;
  };
  const auto covered = [&](double t) { return bracket(t).has_value(); };
  const auto rig_at = [&](double t) -> std::optional<Rigid3> {
    const auto bb = bracket(t);
    if (!bb) return std::nullopt;
    const size_t b = *bb, a = b - 1;
    const double span = rig[b].t_video_s - rig[a].t_video_s;
    const double u = (t - rig[a].t_video_s) / span;
    Rigid3 pose = interpolate(rig[a].world_from_rig, rig[b].world_from_rig, u);
    if (a >= 1 && b + 1 < rig.size() && evenly_spaced(a - 1, b + 1)) {
      const Vec3& p0 = rig[a - 1].world_from_rig.translation;
      const Vec3& p1 = rig[a].world_from_rig.translation;
      const Vec3& p2 = rig[b].world_from_rig.translation;
      const Vec3& p3 = rig[b + 1].world_from_rig.translation;
      const double u2 = u * u, u3 = u2 * u;
      pose.translation = 0.5 * ((2.0 * p1) + (p2 - p0) * u + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * u2 +
                                (3.0 * p1 - p0 - 3.0 * p2 + p3) * u3);
    }
    return pose;
  };
  // Video frames with mocap at an offset.
  const auto frames_inside = [&](double offset) {
    const auto lo = std::lower_bound(rig.begin(), rig.end(), start - offset,
                                     [](const RigSample& s, double t) { return s.t_video_s < t; });
    const auto hi = std::upper_bound(rig.begin(), rig.end(), end - offset,
                                     [](double t, const RigSample& s) { return t < s.t_video_s; });
    return static_cast<int>(std::max<std::ptrdiff_t>(0, hi - lo));
  };
  const int need = std::max(o.min_frames, static_cast<int>(std::ceil(o.min_overlap * n_rig - 1e-9)));

  // The observations are the mocap's own samples (its noise is white per
  // sample), each against the rig interpolated to its video time; `spread`
  // picks at most `count` of them evenly.
  const int n_mocap = static_cast<int>(head.times_s.size());
  const auto spread = [&](int count) {
    std::vector<int> picked;
    const int m = std::min(count, n_mocap);
    for (int k = 0; k < m; ++k) picked.push_back(static_cast<int>(std::llround(k * (n_mocap - 1.0) / std::max(1, m - 1))));
    return picked;
  };
  struct Pairs {
    std::vector<Rigid3> rig;
    std::vector<Vec3> mocap;
  };
  const auto pairs_at = [&](const std::vector<int>& samples, double offset) {
    Pairs p;
    for (int k : samples)
      if (const auto pose = rig_at(head.times_s[k] - offset)) {
        p.rig.push_back(*pose);
        p.mocap.push_back(head.positions_m[k]);
      }
    return p;
  };
  const auto fit = [&](const Pairs& p, int gauss_newton) {
    std::vector<const Rigid3*> poses;
    for (const auto& r : p.rig) poses.push_back(&r);
    return closed_form_fit(poses, p.mocap, o.estimate_scale, o.fixed_world_from_mocap, gauss_newton);
  };

  const double step = 0.5 * std::min(video_dt, mocap_dt);
  double lo = start - t_last, hi = end - t_first;  // every offset with any overlap
  if (std::isfinite(o.offset_min_s)) {
    lo = std::max(lo, o.offset_min_s);
    hi = std::min(hi, o.offset_max_s);
  }
  const std::vector<int> search = spread(o.search_samples);
  const auto cost_at = [&](double offset) {
    if (frames_inside(offset) < need) return std::numeric_limits<double>::infinity();
    const Pairs p = pairs_at(search, offset);
    if (static_cast<int>(p.rig.size()) < o.min_frames) return std::numeric_limits<double>::infinity();
    return fit(p, 3).mean_sq;
  };

  // Coarse level: at most 20 000 offsets; a fine level around the five best
  // local minima.
  MocapRegistrationResult result;
  const double coarse = std::max(step, (hi - lo) / 20000.0);
  std::vector<std::pair<double, double>> coarse_costs;  // (offset, mean squared residual)
  if (hi >= lo)
    for (double d = lo; d <= hi + 1e-12; d += coarse) coarse_costs.push_back({d, cost_at(d)});
  result.offsets_searched = static_cast<int>(coarse_costs.size());
  std::vector<size_t> minima;
  for (size_t k = 0; k < coarse_costs.size(); ++k) {
    const double c = coarse_costs[k].second;
    if (!std::isfinite(c)) continue;
    const bool left = k == 0 || !(coarse_costs[k - 1].second < c);
    const bool right = k + 1 == coarse_costs.size() || !(coarse_costs[k + 1].second < c);
    if (left && right) minima.push_back(k);
  }
  if (minima.empty())
    throw_input_error(where,
                      "mocap {} (t_mocap {:.3f}..{:.3f} s) and the video's {} frames with a rig pose (t_video "
                      "{:.3f}..{:.3f} s): no offset{} keeps {} of them ({:.0f} %) inside the clip: the mocap does not "
                      "overlap the video in time (the wrong file, or a --offset-range that excludes it)",
                      head.source, start, end, n_rig, t_first, t_last,
                      std::isfinite(o.offset_min_s) ? fmt::format(" in [{}, {}] s", o.offset_min_s, o.offset_max_s)
                                                    : std::string(),
                      need, 100.0 * o.min_overlap);
  std::sort(minima.begin(), minima.end(),
            [&](size_t a, size_t b) { return coarse_costs[a].second < coarse_costs[b].second; });
  // The fine level around each of the five best: one candidate per minimum.
  struct Candidate {
    double offset, cost;
  };
  std::vector<Candidate> candidates;
  for (size_t m = 0; m < std::min<size_t>(5, minima.size()); ++m) {
    Candidate c{coarse_costs[minima[m]].first, coarse_costs[minima[m]].second};
    const double centre = c.offset;
    for (double d = std::max(lo, centre - coarse); d <= std::min(hi, centre + coarse) + 1e-12 && coarse > step;
         d += step) {
      const double cost = cost_at(d);
      ++result.offsets_searched;
      if (cost < c.cost) c = {d, cost};
    }
    candidates.push_back(c);
  }
  std::stable_sort(candidates.begin(), candidates.end(),
                   [](const Candidate& a, const Candidate& b) { return a.cost < b.cost; });
  // A walk repeats: over a long take an offset a period away can fit as well
  // as the right one, on fewer frames (a 1000-frame walk: −4.86 s at 0.97×
  // the residual of +0.13 s with 146 frames outside the clip). Where another
  // minimum's mean squared residual is within two standard errors of the
  // best's (for N pairs of 3-D residuals, 2·sqrt(2 / 3N) relative), the data
  // cannot tell them apart, and the one that keeps more video frames inside
  // the clip is taken. (The ambiguity is still reported below.)
  size_t pick = 0;
  const double n_pairs = static_cast<double>(pairs_at(search, candidates.front().offset).rig.size());
  const double tie = 1.0 + 2.0 * std::sqrt(2.0 / (3.0 * std::max(1.0, n_pairs)));
  for (size_t k = 1; k < candidates.size(); ++k)
    if (candidates[k].cost <= tie * candidates.front().cost &&
        std::abs(candidates[k].offset - candidates.front().offset) > 2.0 * coarse &&
        frames_inside(candidates[k].offset) > frames_inside(candidates[pick].offset))
      pick = k;
  const double best_offset = candidates[pick].offset;
  const double best_cost = candidates[pick].cost;
  for (size_t m : minima)
    if (std::abs(coarse_costs[m].first - best_offset) > 2.0 * coarse) {
      result.runner_up_offset_s = coarse_costs[m].first;
      result.runner_up_cost_ratio = coarse_costs[m].second / std::max(best_cost, 1e-300);
      break;
    }
  result.search_step_s = step;

  // The offset's profile around the grid's best: the fit to convergence every
  // tenth of the finer sample interval, over up to 5000 mocap samples. A
  // parabola over the finer interval's span either side of the profile's
  // minimum gives the offset between the points and, from its curvature,
  //   var(offset) = 2 s² / C''   (C the sum of squared residuals, s² their variance).
  const std::vector<int> profile_samples = spread(5000);
  const double window = std::max(2.0 * coarse, 2.0 * std::max(video_dt, mocap_dt));
  const double profile_step = std::min(video_dt, mocap_dt) / 10.0;
  const int half = static_cast<int>(std::ceil(window / profile_step));
  std::vector<std::pair<double, double>> profile;  // (offset, sum of squares at a fixed sample set)
  // One sample set for every offset of the profile (those within the rig's
  // frames, gaps excluded, at each of them), so that the sums compare.
  std::vector<int> common;
  for (int k : profile_samples) {
    bool everywhere = true;
    for (int j = -half; j <= half && everywhere; ++j) everywhere = covered(head.times_s[k] - (best_offset + j * profile_step));
    if (everywhere) common.push_back(k);
  }
  if (static_cast<int>(common.size()) < o.min_frames)
    throw_input_error(where,
                      "mocap {}: only {} mocap samples fall within the rig's frames around the best offset {:.4f} s "
                      "(at least {} needed)",
                      head.source, common.size(), best_offset, o.min_frames);
  for (int k = -half; k <= half; ++k) {
    const double d = best_offset + k * profile_step;
    const Pairs p = pairs_at(common, d);
    profile.push_back({d, static_cast<double>(p.rig.size()) == static_cast<double>(common.size())
                              ? fit(p, 20).mean_sq * static_cast<double>(common.size())
                              : std::numeric_limits<double>::infinity()});
  }
  result.offsets_searched += static_cast<int>(profile.size());
  size_t kmin = 0;
  for (size_t k = 1; k < profile.size(); ++k)
    if (profile[k].second < profile[kmin].second) kmin = k;
  double offset_hat = profile[kmin].first;
  double curvature = kNaN;
  {
    // C(d) ≈ c0 + c1 x + c2 x² + c3 x³, x = (d − d0) / span, least squares over
    // the span; the offset is the cubic's minimum next to d0 (a parabola over
    // so wide a span is biased by the profile's asymmetry: 0.3 ms on a walk).
    using Vec4 = Eigen::Matrix<double, 4, 1>;
    Eigen::Matrix4d ata = Eigen::Matrix4d::Zero();
    Vec4 atb = Vec4::Zero();
    const double d0 = profile[kmin].first, span = std::max(video_dt, mocap_dt);
    int points = 0;
    for (const auto& [d, c] : profile) {
      const double x = (d - d0) / span;
      if (std::abs(x) <= 1.0 + 1e-9 && std::isfinite(c)) {
        const Vec4 row(1.0, x, x * x, x * x * x);
        ata += row * row.transpose();
        atb += row * c;
        ++points;
      }
    }
    const Vec4 c = ata.ldlt().solve(atb);
    // C'(x) = c1 + 2 c2 x + 3 c3 x² = 0 with C''(x) = 2 c2 + 6 c3 x > 0.
    double x_min = kNaN;
    if (points >= 7 && c.allFinite()) {
      if (std::abs(c[3]) < 1e-12 * std::abs(c[2])) {
        if (c[2] > 0) x_min = -c[1] / (2.0 * c[2]);
      } else {
        const double disc = c[2] * c[2] - 3.0 * c[1] * c[3];
        if (disc >= 0) x_min = (-c[2] + std::sqrt(disc)) / (3.0 * c[3]);  // the root where C'' > 0
      }
    }
    if (std::isfinite(x_min) && std::abs(x_min) <= 1.0) {
      offset_hat = d0 + x_min * span;
      curvature = (2.0 * c[2] + 6.0 * c[3] * x_min) / (span * span);
    }
  }

  // The rest at that offset: Ceres with the Huber loss over every mocap sample
  // within the rig's frames.
  const Pairs used = pairs_at(spread(n_mocap), offset_hat);
  const ClosedForm seed = fit(used, 20);
  double omega[3] = {0, 0, 0};
  double translation[3] = {seed.translation.x(), seed.translation.y(), seed.translation.z()};
  double head_in_rig[3] = {seed.head_in_rig.x(), seed.head_in_rig.y(), seed.head_in_rig.z()};
  double scale[1] = {seed.scale};
  ceres::Problem problem;
  for (size_t i = 0; i < used.rig.size(); ++i) {
    auto* cost = new ceres::AutoDiffCostFunction<HeadResidual, 3, 3, 3, 3, 1>(new HeadResidual{
        used.mocap[i], used.rig[i].rotation_matrix(), used.rig[i].translation, seed.rotation});
    problem.AddResidualBlock(cost, new ceres::HuberLoss(o.huber_m), omega, translation, head_in_rig, scale);
  }
  if (!o.estimate_scale || o.fixed_world_from_mocap) problem.SetParameterBlockConstant(scale);
  if (o.fixed_world_from_mocap) {
    problem.SetParameterBlockConstant(omega);
    problem.SetParameterBlockConstant(translation);
  }
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = o.max_iterations;
  so.function_tolerance = 1e-14;
  so.gradient_tolerance = 1e-14;
  so.parameter_tolerance = 1e-12;
  so.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  result.iterations = static_cast<int>(summary.iterations.size());
  result.converged = summary.termination_type == ceres::CONVERGENCE;
  result.offset_s = offset_hat;

  Mat3 d_rotation;
  ceres::AngleAxisToRotationMatrix(omega, ceres::ColumnMajorAdapter3x3(d_rotation.data()));
  result.scale = scale[0];
  result.world_from_mocap = Rigid3(Mat3(d_rotation * seed.rotation), Vec3(translation[0], translation[1], translation[2]));
  result.head_in_rig_m = Vec3(head_in_rig[0], head_in_rig[1], head_in_rig[2]);
  const Mat3 sr = result.scale * result.world_from_mocap.rotation_matrix();
  double sum_sq = 0;
  for (size_t i = 0; i < used.rig.size(); ++i) {
    const double e =
        (used.rig[i] * result.head_in_rig_m - (sr * used.mocap[i] + result.world_from_mocap.translation)).norm();
    sum_sq += e * e;
    result.max_residual_m = std::max(result.max_residual_m, e);
    if (e > o.huber_m) ++result.samples_beyond_huber;
  }
  result.samples_used = static_cast<int>(used.rig.size());
  result.frames_with_mocap = frames_inside(offset_hat);
  result.frames_outside_clip = n_rig - result.frames_with_mocap;
  result.rms_m = std::sqrt(sum_sq / std::max(1, result.samples_used));
  if (!(result.rms_m <= o.max_rms_m))
    throw_input_error(where,
                      "mocap {}: its head does not follow the rig: RMS {:.1f} mm over {} mocap samples at the best "
                      "offset {:.4f} s (at most {:.0f} mm expected): the wrong mocap file, mapping or units, or a rig "
                      "trajectory that is not this subject's",
                      head.source, 1e3 * result.rms_m, result.samples_used, result.offset_s, 1e3 * o.max_rms_m);

  // Uncertainty: the offset's from its profile's curvature; the rest from
  // Ceres' covariance at that offset (conditional on it: a little small).
  const bool world_free = !o.fixed_world_from_mocap;
  const int parameters = world_free ? 10 + (o.estimate_scale ? 1 : 0) : 4;
  const double variance = sum_sq / std::max(1, 3 * result.samples_used - parameters);
  const double common_variance = profile[kmin].second / std::max<double>(1, 3.0 * common.size() - parameters);
  result.sigma_offset_s = curvature > 0 ? std::sqrt(2.0 * common_variance / curvature) : kNaN;
  ceres::Covariance::Options co;
  co.algorithm_type = ceres::DENSE_SVD;
  ceres::Covariance covariance(co);
  std::vector<std::pair<const double*, const double*>> blocks = {{head_in_rig, head_in_rig}};
  if (world_free) blocks.insert(blocks.end(), {{omega, omega}, {translation, translation}});
  if (world_free && o.estimate_scale) blocks.push_back({scale, scale});
  if (covariance.Compute(blocks, &problem)) {
    double c3[9], c1 = 0;
    covariance.GetCovarianceBlock(head_in_rig, head_in_rig, c3);
    result.sigma_head_in_rig_m = largest_sigma(c3) * std::sqrt(variance);
    if (world_free) {
      covariance.GetCovarianceBlock(omega, omega, c3);
      result.sigma_rotation_rad = largest_sigma(c3) * std::sqrt(variance);
      covariance.GetCovarianceBlock(translation, translation, c3);
      result.sigma_translation_m = largest_sigma(c3) * std::sqrt(variance);
    }
    if (world_free && o.estimate_scale) {
      covariance.GetCovarianceBlock(scale, scale, &c1);
      result.sigma_scale = std::sqrt(std::max(0.0, c1 * variance));
    }
  } else {
    result.sigma_rotation_rad = result.sigma_translation_m = result.sigma_head_in_rig_m = kNaN;
    if (o.estimate_scale) result.sigma_scale = kNaN;
    result.warnings.push_back(
        "the frames do not fix every parameter (a head that never turned leaves its point in the rig free, a "
        "subject who never moved the rotation): the uncertainties are unknown");
  }
  if (std::isnan(result.sigma_offset_s))
    result.warnings.push_back("the offset's profile has no minimum with a curvature: its uncertainty is unknown");
  if (!result.converged)
    result.warnings.push_back(fmt::format("the refinement stopped without converging ({})", summary.message));
  if (result.runner_up_cost_ratio < 1.5)
    result.warnings.push_back(fmt::format(
        "the offset is ambiguous: {:.4f} s fits almost as well ({:.2f}× the residual of {:.4f} s; the motion repeats)",
        result.runner_up_offset_s, result.runner_up_cost_ratio, result.offset_s));
  if (result.sigma_offset_s > 0.25 * video_dt)
    result.warnings.push_back(fmt::format("the offset is uncertain: ± {:.1f} ms, more than a quarter of a video frame",
                                          1e3 * result.sigma_offset_s));
  return result;
}

}  // namespace egocap::annotate
