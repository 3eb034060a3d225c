#pragma once
// Occlusion of a label by the body, for COCO visibility 1 ("labelled but
// occluded").
//
// The body is the tracker's Gaussian body model (tracker/body_model.h, 91
// isotropic Gaussians attached to the 17 joints) FITTED TO THE MOCAP SKELETON:
//   - joint positions: the 18 mocap label points give head, neck, shoulders,
//     elbows, wrists, hips, knees, ankles directly; spine_lower and pelvis are
//     placed rigidly with the torso (their rest positions relative to the neck,
//     scaled to the mocap's neck-to-hip length); spine_upper (the chest, which
//     carries the shoulders) at its rest offset from the mid-shoulder point in
//     the chest frame, scaled by the shoulder width;
//   - joint frames: torso frame from the labels (z = mid-hip -> neck, y =
//     right -> left shoulder orthogonalised, x = y × z, the body frame's axes);
//     the chest frame likewise from the shoulder line and the mid-shoulder ->
//     neck direction (turned as at rest); each limb segment (upper arm,
//     forearm, hand, thigh, shin, foot, head) is the torso frame swung by the
//     minimal rotation that turns the segment's rest direction into its mocap
//     direction (limb Gaussians are nearly axisymmetric about the bone, so the
//     unobserved twist hardly matters);
//   - along-bone coordinates of each Gaussian stretch with the mocap bone
//     length (torso joints: their z, with the torso length); σ and the offsets
//     across the bone scale with the subject's size (mocap neck-to-hip length
//     over the model's) times the girth, the subject's build, which a skeleton
//     cannot show (fitted to the fisheye silhouettes: girth_fit.h) — one
//     `girth_scale` or one per joint. As in the model (tracker/body_model.h
//     BodyShape), girth never moves a Gaussian along its bone;
//   - torso joints the mocap gives beyond the labels (TorsoJoints, from the
//     mapping's optional "body_joints": annotate/mapping.h) replace the guesses
//     above: a given spine_upper is the chest's place, and with spine_lower too
//     the chest's z axis turns as the spine lower -> upper direction (the model's
//     chest carries the spine_lower joint rigidly, tracker/body_model.h) and its
//     Gaussians stretch along it with that bone; a given spine_lower / pelvis
//     places the abdomen / pelvis Gaussians (their frames stay the torso's: a
//     7-11 cm bone under centimetres of mocap noise would turn them more wrongly
//     than the torso frame does). Unset joints fall back to the rules above.
//   Why the chest matters: from the head-mounted lenses the neck label sits
//   just above the chest's silhouette edge (the true T hovers at 0.43-0.51 on
//   synth's subjects), so a few millimetres of chest height or a few percent
//   of chest girth decide whether it is hidden. Measured with synth's
//   subjects (seeds 1-6, 60 walk frames, truth labels, the true mean build):
//   placing the chest from the torso and scaling its height with the girth
//   gave 94.2 % agreement on seed 2 (120 neck labels wrong), this fit 97.5 %
//   (50); what remains there is the chest's own girth and bone length (±3-4 %
//   per segment in synth), which the 18 labels do not show.
//   With synth's spine joints (Spine1 = spine_lower, Spine2 = spine_upper in its
//   BVH, synth/mocap.h) the chest no longer hangs on the shoulder width: 60
//   walk frames, truth labels and joints, the true mean build, seeds 1-6 agree
//   on 99.5 / 99.7 / 99.2 / 96.1 / 99.7 / 99.6 % (labels only: 99.5 / 97.5 /
//   99.2 / 96.0 / 99.6 / 99.7; seed 2's 50 neck misses go). Seed 4's 72 neck
//   misses are its chest, 3 % thinner than its build (99.7 % with the true
//   per-joint girths): the girth fit gives the chest its own (girth_fit.h).
// Test: the ray from the camera centre to the label point. The label is a joint
// centre, inside its own limb, so integrating through every Gaussian would call
// every label occluded by its own flesh. The Gaussians of the label's own
// segments — those attached to its joint (kLabelJoint) and to that joint's
// parent: the two segments meeting at the joint; for hands and feet the hand /
// foot and the forearm / shin — are left out, so "occluded" means "hidden by
// another body part", which is what an annotator marks (and the rule the
// software studio's truth uses, synth/views.h, so the two agree by definition
// and only the fitted body can differ). Occluded iff the transmittance
// exp(−depth) < `min_transmittance` (default 0.5: the half-opaque iso-surface,
// the model's silhouette edge).
// Transmittance has a closed form per Gaussian (the paper's eq.
// PreciseGaussianVisibility; tracker/transmittance.h computes it): along o + s·n, G is a 1-D Gaussian with mean μ̄ = (μ − o)·n,
// σ, peak c·exp(−(|μ − o|² − μ̄²)/2σ²); its integral over [0, L] is
// peak·σ·√(π/2)·[erf((L − μ̄)/(σ√2)) + erf(μ̄/(σ√2))]. Gaussians further than
// 4σ from the segment are skipped (their contribution is < 4e-4 of a central
// pass).

#include <array>
#include <optional>
#include <vector>

#include "core/geometry.h"
#include "core/skeleton.h"
#include "tracker/body_model.h"

namespace egocap::annotate {

struct OcclusionOptions {
  double min_transmittance = 0.5;  ///< visible iff T(camera -> label surface) > this
  double cull_sigmas = 4.0;        ///< Gaussians further than this many σ from the ray are skipped
};

struct OcclusionGaussian {
  Vec3 centre_in_world;
  double sigma_m;
  double density_per_m;
  int joint;  ///< core Joint it is attached to
};

/// Torso joints beyond the 18 labels, when the mocap has them (world frame,
/// metres); unset ones are placed from the labels (see top).
struct TorsoJoints {
  std::optional<Vec3> spine_upper;  ///< the chest joint (core Joint::kSpineUpper)
  std::optional<Vec3> spine_lower;  ///< the waist joint (Joint::kSpineLower)
  std::optional<Vec3> pelvis;       ///< Joint::kPelvis
  bool any() const { return spine_upper || spine_lower || pelvis; }
};

/// Girth scale per joint (core Joint order): multiplies σ and the offsets across
/// the bone of the Gaussians attached to that joint (the segment below it).
using JointGirths = std::array<double, kNumJoints>;
JointGirths uniform_girth(double girth_scale);

/// The posed occlusion body of one frame.
class OcclusionBody {
 public:
  /// Fits `model`'s Gaussians to the 18 mocap label points (world frame, metres).
  /// `girth_scale` multiplies every Gaussian's σ and its offset across the bone
  /// (1 = the model's proportions); InputError unless > 0. `torso`: the torso
  /// joints the mocap gives (none: placed from the labels).
  OcclusionBody(const tracker::BodyModel& model, const std::array<Vec3, kNumLabels>& labels_in_world,
                double girth_scale = 1.0, const TorsoJoints& torso = {});
  /// The same with one girth scale per joint; InputError unless every one is > 0.
  OcclusionBody(const tracker::BodyModel& model, const std::array<Vec3, kNumLabels>& labels_in_world,
                const JointGirths& girths, const TorsoJoints& torso = {});
  /// A body from given Gaussians (e.g. the tracker's own PosedBody).
  OcclusionBody(std::vector<OcclusionGaussian> gaussians, const std::array<Vec3, kNumLabels>& labels_in_world);

  const std::vector<OcclusionGaussian>& gaussians() const { return gaussians_; }
  /// Optical depth from `origin` along the segment to `target` (world, metres),
  /// skipping the Gaussians attached to joints `skip_a` and `skip_b` (-1: none).
  double optical_depth(const Vec3& origin, const Vec3& target, double cull_sigmas = 4.0, int skip_a = -1,
                       int skip_b = -1) const;
  /// Transmittance from `camera_centre` to label `label`, its own segments left out (see top).
  double label_transmittance(const Vec3& camera_centre, int label, const OcclusionOptions& options = {}) const;
  bool occluded(const Vec3& camera_centre, int label, const OcclusionOptions& options = {}) const {
    return label_transmittance(camera_centre, label, options) < options.min_transmittance;
  }

 private:
  std::vector<OcclusionGaussian> gaussians_;
  std::array<Vec3, kNumLabels> labels_;
};

}  // namespace egocap::annotate
