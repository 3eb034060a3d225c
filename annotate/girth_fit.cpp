#include "annotate/girth_fit.h"

#include <algorithm>
#include <cmath>
#include <optional>

#include <fmt/format.h>

#include "annotate/occlusion.h"
#include "core/error.h"

namespace egocap::annotate {
namespace {

/// The grid rays of one view (camera frame, unit) and the matte there.
struct ViewRays {
  Vec3 origin_in_world;
  std::vector<Vec3> dirs_in_world;
  std::vector<float> alpha_image;
};

/// Rays are far longer than a body: the far end of the τ integral.
constexpr double kRayLength_m = 20.0;
constexpr int kHeadJoint = static_cast<int>(Joint::kHead);
/// A ray "reaches" a segment where the segment alone adds this much optical
/// depth at the top of its range (alpha 1 %).
constexpr double kSegmentReachDepth = 0.01;

/// Optical depth of the body without the head's Gaussians (see the header).
double body_depth(const OcclusionBody& body, const Vec3& origin, const Vec3& dir) {
  return body.optical_depth(origin, origin + kRayLength_m * dir, 4.0, kHeadJoint);
}

std::vector<ViewRays> grid_rays(std::span<const SilhouetteView> views, int stride) {
  std::vector<ViewRays> out;
  for (size_t k = 0; k < views.size(); ++k) {
    const SilhouetteView& v = views[k];
    const int w = image_width(v.camera), h = image_height(v.camera);
    if (v.alpha.type() != CV_32F || v.alpha.cols != w || v.alpha.rows != h)
      throw_input_error("girth fit", "view {}: expected a CV_32F matte of {}x{} (the camera's size), got {}x{} type {}",
                        k, w, h, v.alpha.cols, v.alpha.rows, v.alpha.type());
    const Rigid3 world_from_cam = v.cam_from_world.inverse();
    ViewRays r;
    r.origin_in_world = world_from_cam.translation;
    for (int y = stride / 2; y < h; y += stride)
      for (int x = stride / 2; x < w; x += stride) {
        const auto ray = unproject(v.camera, Vec2(x, y));
        if (!ray || !ray->allFinite()) continue;
        r.dirs_in_world.push_back(world_from_cam.rotation * ray->normalized());
        r.alpha_image.push_back(std::clamp(v.alpha.at<float>(y, x), 0.0f, 1.0f));
      }
    out.push_back(std::move(r));
  }
  return out;
}

struct Sums {
  double model_area = 0, image_area = 0, inter = 0, uni = 0;
};

Sums sums(const tracker::BodyModel& model, std::span<const SilhouetteView> views, const std::vector<ViewRays>& rays,
          const JointGirths& girths) {
  Sums out;
  for (size_t k = 0; k < views.size(); ++k) {
    const OcclusionBody body(model, views[k].labels_in_world, girths, views[k].torso_in_world);
    const ViewRays& r = rays[k];
    for (size_t i = 0; i < r.dirs_in_world.size(); ++i) {
      const double tau = body_depth(body, r.origin_in_world, r.dirs_in_world[i]);
      const double a_model = -std::expm1(-tau);
      const double a_image = r.alpha_image[i];
      out.model_area += a_model;
      out.image_area += a_image;
      out.inter += std::min(a_model, a_image);
      out.uni += std::max(a_model, a_image);
    }
  }
  return out;
}

double soft_iou(const Sums& s) { return s.uni > 0 ? s.inter / s.uni : 0.0; }

}  // namespace

const std::vector<SegmentGroup>& segment_groups() {
  using J = Joint;
  const auto pair = [](J a, J b) { return std::vector{static_cast<int>(a), static_cast<int>(b)}; };
  static const std::vector<SegmentGroup> groups = {
      {"chest", {static_cast<int>(J::kSpineUpper)}},
      {"upper arms", pair(J::kRightShoulder, J::kLeftShoulder)},
      {"forearms", pair(J::kRightElbow, J::kLeftElbow)},
      {"hands", pair(J::kRightWrist, J::kLeftWrist)},
      {"neck", {static_cast<int>(J::kNeck)}},
      {"waist", {static_cast<int>(J::kSpineLower)}},
      {"pelvis", {static_cast<int>(J::kPelvis)}},
      {"thighs", pair(J::kRightHip, J::kLeftHip)},
      {"shins", pair(J::kRightKnee, J::kLeftKnee)},
      {"feet", pair(J::kRightAnkle, J::kLeftAnkle)},
  };
  return groups;
}

double silhouette_soft_iou(const tracker::BodyModel& model, std::span<const SilhouetteView> views, double girth_scale,
                           int stride_px) {
  if (stride_px < 1) throw_input_error("girth fit", "stride_px must be >= 1, got {}", stride_px);
  return soft_iou(sums(model, views, grid_rays(views, stride_px), uniform_girth(girth_scale)));
}

void GirthFitOptions::validate(const std::string& where) const {
  if (!(min_scale > 0) || !std::isfinite(min_scale)) throw_input_error(where, "min_scale must be > 0, got {}", min_scale);
  if (!(max_scale > min_scale) || !std::isfinite(max_scale))
    throw_input_error(where, "max_scale must be > min_scale ({}), got {}", min_scale, max_scale);
  if (!(tolerance > 0)) throw_input_error(where, "tolerance must be > 0, got {}", tolerance);
  if (stride_px < 1) throw_input_error(where, "stride_px must be >= 1, got {}", stride_px);
  if (!(segment_refine_range >= 0 && segment_refine_range < 1))
    throw_input_error(where, "segment_refine_range must be in [0, 1), got {}", segment_refine_range);
  if (segment_passes < 1 || segment_passes > 10)
    throw_input_error(where, "segment_passes must be in 1..10, got {}", segment_passes);
  if (min_segment_rays < 1) throw_input_error(where, "min_segment_rays must be >= 1, got {}", min_segment_rays);
  if (!(mismatch_soft_iou >= 0 && mismatch_soft_iou <= min_soft_iou && min_soft_iou <= 1))
    throw_input_error(where, "need 0 <= mismatch_soft_iou ({}) <= min_soft_iou ({}) <= 1", mismatch_soft_iou,
                      min_soft_iou);
}

std::string GirthFitResult::segments_brief() const {
  if (segment_sweeps == 0) return "";
  std::string out;
  for (int i = 0; i < segments_refined; ++i) {
    const SegmentGroup& g = segment_groups()[i];
    const bool held = std::any_of(segments_held.begin(), segments_held.end(),
                                  [&](const std::string& h) { return h.rfind(g.name, 0) == 0; });
    if (!held) out += fmt::format("{}{} {:.3f}", out.empty() ? "" : ", ", g.name, joint_girths[g.joints.front()]);
  }
  for (size_t i = 0; i < segments_held.size(); ++i) out += (i == 0 ? "; held: " : "; ") + segments_held[i];
  return out;
}

std::string GirthFitResult::brief() const {
  std::string held;
  for (const auto& h : segments_held) held += "; " + h;
  return fmt::format("girth {:.3f}, chest {:.3f}, soft IoU {:.3f} over {} views ({} pixels){}{}{}", girth_scale,
                     joint_girths[static_cast<int>(Joint::kSpineUpper)], soft_iou, views, pixels, held,
                     reason.empty() ? "" : ": ", reason);
}

nlohmann::json GirthFitResult::to_json() const {
  static constexpr const char* kVerdicts[] = {"accepted", "not_evidence", "mismatch"};
  return {{"girth_scale", girth_scale},
          {"joint_girths", joint_girths},
          {"soft_iou", soft_iou},
          {"area_ratio", area_ratio},
          {"views", views},
          {"pixels", pixels},
          {"segments_held", segments_held},
          {"segment_sweeps", segment_sweeps},
          {"verdict", kVerdicts[static_cast<int>(verdict)]},
          {"reason", reason}};
}

GirthFitResult fit_girth_scale(const tracker::BodyModel& model, std::span<const SilhouetteView> views,
                         const GirthFitOptions& o) {
  if (views.empty()) throw_input_error("girth fit", "no fisheye view to fit the subject's girth to");
  o.validate();
  std::vector<ViewRays> rays = grid_rays(views, o.stride_px);
  // Rays that miss the body even at the widest girth and see screen add ≤ 1e-3
  // each to the areas: dropped (most of the image). Rays near the head too.
  for (size_t k = 0; k < views.size(); ++k) {
    const OcclusionBody widest(model, views[k].labels_in_world, o.max_scale, views[k].torso_in_world);
    const Vec3 head = views[k].labels_in_world[static_cast<int>(Label::kHead)];
    ViewRays& r = rays[k];
    size_t kept = 0;
    for (size_t i = 0; i < r.dirs_in_world.size(); ++i) {
      const Vec3 to_head = head - r.origin_in_world;
      const double along = std::max(0.0, to_head.dot(r.dirs_in_world[i]));
      if ((to_head - along * r.dirs_in_world[i]).norm() < o.head_exclusion_m) continue;
      const double tau = body_depth(widest, r.origin_in_world, r.dirs_in_world[i]);
      if (tau < 1e-3) continue;
      r.dirs_in_world[kept] = r.dirs_in_world[i];
      r.alpha_image[kept] = r.alpha_image[i];
      ++kept;
    }
    r.dirs_in_world.resize(kept);
    r.alpha_image.resize(kept);
  }
  GirthFitResult fit;
  fit.views = static_cast<int>(views.size());
  for (const auto& r : rays) fit.pixels += static_cast<int64_t>(r.dirs_in_world.size());
  // Golden-section search for the maximum of a unimodal f on [lo, hi].
  const auto maximise = [&](const auto& f, double lo, double hi) {
    constexpr double kInvPhi = 0.61803398874989484820;
    double c = hi - kInvPhi * (hi - lo), d = lo + kInvPhi * (hi - lo);
    double fc = f(c), fd = f(d);
    while (hi - lo > o.tolerance) {
      if (fc > fd) {
        hi = d, d = c, fd = fc;
        c = hi - kInvPhi * (hi - lo);
        fc = f(c);
      } else {
        lo = c, c = d, fc = fd;
        d = lo + kInvPhi * (hi - lo);
        fd = f(d);
      }
    }
    return 0.5 * (lo + hi);
  };
  // Each factor's range, and where its search ended: a maximum within the
  // tolerance of a bound may lie beyond it (the fit is then not evidence).
  std::vector<std::string> at_bound;
  const auto note_bound = [&](const char* what, double x, double lo, double hi) {
    if (x - lo <= o.tolerance || hi - x <= o.tolerance)
      at_bound.push_back(fmt::format("{} {:.3f} at the {} of its range [{:.3f}, {:.3f}]", what, x,
                                     x - lo <= o.tolerance ? "bottom" : "top", lo, hi));
  };
  fit.girth_scale = maximise(
      [&](double g) { return soft_iou(sums(model, views, rays, uniform_girth(g))); }, o.min_scale, o.max_scale);
  note_bound("girth", fit.girth_scale, o.min_scale, o.max_scale);
  fit.joint_girths = uniform_girth(fit.girth_scale);
  if (o.segment_refine_range > 0) {
    // Coordinate ascent over the segments' girths (header), each searched with
    // the others held. A search re-integrates only its segment's Gaussians: the
    // rest's depth per ray is fixed during it.
    const auto fit_segment = [&](const SegmentGroup& group, double lo, double hi) {
      const auto in_group = [&](int joint) {
        return std::find(group.joints.begin(), group.joints.end(), joint) != group.joints.end();
      };
      std::vector<std::vector<double>> tau_rest(views.size());
      for (size_t k = 0; k < views.size(); ++k) {
        const OcclusionBody body(model, views[k].labels_in_world, fit.joint_girths, views[k].torso_in_world);
        std::vector<OcclusionGaussian> rest;
        for (const auto& q : body.gaussians())
          if (q.joint != kHeadJoint && !in_group(q.joint)) rest.push_back(q);
        const OcclusionBody rest_body(std::move(rest), views[k].labels_in_world);
        for (const auto& d : rays[k].dirs_in_world)
          tau_rest[k].push_back(
              rest_body.optical_depth(rays[k].origin_in_world, rays[k].origin_in_world + kRayLength_m * d));
      }
      // The group's own Gaussians at girth c, per view.
      const auto group_bodies = [&](double c) {
        JointGirths g = fit.joint_girths;
        for (const int j : group.joints) g[j] = c;
        std::vector<OcclusionBody> out;
        for (size_t k = 0; k < views.size(); ++k) {
          const OcclusionBody body(model, views[k].labels_in_world, g, views[k].torso_in_world);
          std::vector<OcclusionGaussian> only;
          for (const auto& q : body.gaussians())
            if (in_group(q.joint)) only.push_back(q);
          out.emplace_back(std::move(only), views[k].labels_in_world);
        }
        return out;
      };
      // How many scored rays the group reaches at all (at the top of its range).
      int64_t reached = 0;
      {
        const auto widest = group_bodies(hi);
        for (size_t k = 0; k < views.size(); ++k)
          for (const auto& d : rays[k].dirs_in_world)
            if (widest[k].optical_depth(rays[k].origin_in_world, rays[k].origin_in_world + kRayLength_m * d) >
                kSegmentReachDepth)
              ++reached;
      }
      if (reached < o.min_segment_rays) return std::optional<double>();
      const auto score = [&](double c) {
        const auto bodies = group_bodies(c);
        Sums total;
        for (size_t k = 0; k < views.size(); ++k) {
          const ViewRays& r = rays[k];
          for (size_t i = 0; i < r.dirs_in_world.size(); ++i) {
            const double tau = tau_rest[k][i] + bodies[k].optical_depth(
                                                    r.origin_in_world, r.origin_in_world + kRayLength_m * r.dirs_in_world[i]);
            const double a_model = -std::expm1(-tau), a_image = r.alpha_image[i];
            total.inter += std::min(a_model, a_image);
            total.uni += std::max(a_model, a_image);
          }
        }
        return soft_iou(total);
      };
      return std::optional<double>(maximise(score, lo, hi));
    };
    // One range for every segment: ± segment_refine_range about the one-scale
    // fit, inside [min_scale, max_scale]. (Centring a search on an earlier
    // one's result let a factor walk out of every stated range.)
    const double lo = std::max(o.min_scale, fit.girth_scale * (1 - o.segment_refine_range));
    const double hi = std::min(o.max_scale, fit.girth_scale * (1 + o.segment_refine_range));
    const auto& all = segment_groups();
    const size_t count = o.segments == GirthSegments::kEvery       ? all.size()
                         : o.segments == GirthSegments::kUpperBody ? 4
                                                                    : 1;
    const std::vector<SegmentGroup> groups(all.begin(), all.begin() + count);
    fit.segments_refined = static_cast<int>(count);
    std::vector<std::optional<double>> found(groups.size());
    // Sweeps until no factor moves by more than the search tolerance: the
    // torso's segments overlap in every view, so each sweep moves them less.
    for (int pass = 0; pass < o.segment_passes; ++pass) {
      double moved = 0;
      for (size_t s = 0; s < groups.size(); ++s) {
        found[s] = fit_segment(groups[s], lo, hi);
        const double g = found[s].value_or(fit.girth_scale);
        moved = std::max(moved, std::abs(g - fit.joint_girths[groups[s].joints.front()]));
        for (const int j : groups[s].joints) fit.joint_girths[j] = g;
      }
      fit.segment_sweeps = pass + 1;
      if (moved <= o.tolerance) break;
    }
    for (size_t s = 0; s < groups.size(); ++s) {
      if (!found[s]) {
        fit.segments_held.push_back(fmt::format("{}: seen in too few pixels", groups[s].name));
        continue;
      }
      // A segment at a bound of its range: its girth lies beyond it, or the
      // matte there is not the body. The chest decides the neck's visibility
      // (occlusion.h), so it makes the fit not evidence; another segment is held
      // at the one-scale fit, and the result says so.
      if (*found[s] - lo > o.tolerance && hi - *found[s] > o.tolerance) continue;
      const std::string where = fmt::format("{} {:.3f} at the {} of its range [{:.3f}, {:.3f}]", groups[s].name,
                                            *found[s], *found[s] - lo <= o.tolerance ? "bottom" : "top", lo, hi);
      if (s == 0) {
        if (at_bound.empty()) at_bound.push_back(where);  // else the one-scale fit's bound is the news
      } else {
        fit.segments_held.push_back(where + ": held at the one-scale fit");
        for (const int j : groups[s].joints) fit.joint_girths[j] = fit.girth_scale;
      }
    }
  }
  const Sums at = sums(model, views, rays, fit.joint_girths);
  fit.soft_iou = soft_iou(at);
  fit.area_ratio = at.image_area > 0 ? at.model_area / at.image_area : 0.0;
  // The verdict (header: GirthFitVerdict).
  std::string why;
  for (const auto& b : at_bound) why += (why.empty() ? "" : "; ") + b;
  if (fit.soft_iou < o.min_soft_iou)
    why += fmt::format("{}soft IoU {:.3f} < {:.3g}", why.empty() ? "" : "; ", fit.soft_iou, o.min_soft_iou);
  if (fit.soft_iou < o.mismatch_soft_iou) {
    fit.verdict = GirthFitVerdict::kMismatch;
    fit.reason = fmt::format("soft IoU {:.3f} < {:.3g} at the best girth (area ratio model / image {:.3g}): the body "
                             "the mocap places and the keyed silhouettes barely overlap",
                             fit.soft_iou, o.mismatch_soft_iou, fit.area_ratio);
  } else if (!why.empty()) {
    fit.verdict = GirthFitVerdict::kNotEvidence;
    fit.reason = why;
  }
  return fit;
}

}  // namespace egocap::annotate
