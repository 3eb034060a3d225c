// label_visibility (fault_checks.h): each stored visibility against the
// tracker's body at the tracker's pose and at the annotation's.
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "core/skeleton.h"
#include "tracker/inverse_kinematics.h"
#include "tracker/transmittance.h"
#include "validate/fault_checks.h"

namespace egocap::validate {

void check_label_visibility(const SequenceEvidence& s, const FaultCheckOptions& o, std::vector<FrameVerdict>& out) {
  std::vector<std::array<Vec3, kNumLabels>> mocap;
  bool any = false;
  for (const auto& f : s.frames) {
    if (f.labels_in_world) mocap.push_back(*f.labels_in_world);
    any = any || (f.tracker_pose && f.world_from_rig && f.label_visibility.size() == s.fisheyes.size());
  }
  if (!any || mocap.empty()) return;
  // The body track-body solved with: the model's Gaussians on the mocap's bone
  // lengths (validate/track_body.h).
  const tracker::BodyModel body(tracker::shape_from_labels(mocap));
  for (const auto& f : s.frames) {
    if (!f.tracker_pose || !f.world_from_rig || f.label_visibility.size() != s.fisheyes.size()) continue;
    const tracker::PosedBody posed = body.forward(Rigid3::identity(), *f.tracker_pose);  // head frame
    const std::optional<tracker::PosedBody> at_labels =
        f.annotation_pose ? std::optional(body.forward(Rigid3::identity(), *f.annotation_pose)) : std::nullopt;
    const Rigid3 head_from_rig = f.rig_from_head.inverse();
    for (size_t c = 0; c < s.fisheyes.size(); ++c) {
      const Vec3 camera = head_from_rig * s.fisheyes[c].rig_from_camera.translation;
      int checked = 0, contradicted = 0;
      std::string reasons;
      for (int l = 1; l < kNumLabels; ++l) {  // the head's label sits at the image circle's rim
        const Visibility stored = f.label_visibility[c][static_cast<size_t>(l)];
        if (stored == Visibility::kNotLabelled) continue;
        const int joint = kLabelJoint[static_cast<size_t>(l)];
        const int parent = kJointParent[static_cast<size_t>(joint)];
        const auto own = [&](const tracker::PosedGaussian& g) { return g.joint == joint || g.joint == parent; };
        // Optical depth of the other parts between the camera and the label's point on `b`.
        const auto depth_to = [&](const tracker::PosedBody& b) {
          const Vec3 d = b.labels_in_world[static_cast<size_t>(l)] - camera;
          const double length = d.norm();
          return length > 0 ? tracker::segment_optical_depth(b.gaussians, camera, d / length, length, 4.0, own) : 0.0;
        };
        const double depth = depth_to(posed);
        const double depth_at_labels = at_labels ? depth_to(*at_labels) : NAN;
        ++checked;
        // Both bodies must say so: the tracker's pose (the images' evidence)
        // and the annotation's (the labels' own geometry), so that neither a
        // limb the tracker lost nor a label at the silhouette's edge decides.
        const double in_front = at_labels ? std::min(depth, depth_at_labels) : depth;
        const double behind = at_labels ? std::max(depth, depth_at_labels) : depth;
        const bool hidden = stored == Visibility::kVisible && in_front > o.visibility_hidden_depth;
        const bool clear = stored == Visibility::kOccluded && behind < o.visibility_clear_depth;
        if (!hidden && !clear) continue;
        ++contradicted;
        reasons += fmt::format("{}{} marked {} but {} (T {:.2f} at the tracker's pose{})", reasons.empty() ? "" : "; ",
                               label_name(static_cast<Label>(l)), hidden ? "visible" : "occluded",
                               hidden ? "behind another part" : "nothing in front", std::exp(-depth),
                               at_labels ? fmt::format(", {:.2f} at the labels'", std::exp(-depth_at_labels)) : "");
      }
      if (checked == 0) continue;
      FrameVerdict v{f.index, "label_visibility", static_cast<double>(contradicted), contradicted > 0, "",
                     s.fisheyes[c].name};
      v.message = contradicted > 0
                      ? fmt::format("{} of {} labels' visibility contradicted by the tracker's body: {}", contradicted,
                                    checked, reasons)
                      : fmt::format("{} labels' visibility agrees with the tracker's body", checked);
      out.push_back(std::move(v));
    }
  }
}

}  // namespace egocap::validate
