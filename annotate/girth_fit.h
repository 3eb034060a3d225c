#pragma once
// The subject's build (girth), fitted to the fisheye silhouettes.
//
// A mocap skeleton fixes bone lengths but not how thick the limbs and torso
// are, and the occlusion test (occlusion.h) depends on it: a body 10 % too thin
// calls a third of the truly hidden labels visible. EgoCap estimates each
// actor's body model from images before tracking; here one number is fitted
// per sequence: the OcclusionBody `girth_scale` whose silhouette best matches
// the green-screen matte of a few fisheye frames.
//
// Model silhouette of a view: alpha_model(p) = 1 − exp(−τ(p)), τ the optical
// depth of the occlusion body along the ray of pixel p, in closed form
// (OcclusionBody::optical_depth), on a regular grid of pixels (every
// `stride_px`-th in both directions) whose ray lies inside the camera's valid
// field of view. Score: the soft IoU Σ min(alpha_model, alpha_image) /
// Σ max(alpha_model, alpha_image) summed over all views, maximised by
// golden-section search over [min_scale, max_scale] (unimodal: the silhouette
// widens monotonically with the girth).
// Only pixels the body can reach are scored: rays whose optical depth stays
// below 1e-3 even at max_scale are left out, so keyed foreground away from the
// body (a studio's backdrop above the green screen) does not count.
// The head is left out on both sides — its Gaussians from the model, and every
// ray passing within `head_exclusion_m` of the head label from the sums: seen
// from the rig it fills the top of the image circle next to the backdrop, and
// its orientation, which the labels do not give, decides where.
// Measured on synth sessions (6 frames, truth rig poses, no mocap noise; truth
// girth from synth's subject_body): seed 3 (truth build 1.07) fits 1.108,
// visibility agreement 96.3 % → 97.7 %; seed 2 (0.99) fits 0.998, 98.6 %.
// Session 4 (checkerboard sessions, seeds 1/2/3, true mean build 1.089 / 0.990
// / 1.069): fitted to the keyed mattes 1.091 / 0.995 / 1.108, to synth's true
// alpha (truth/<seq>/alpha_*) 1.092 / 0.989 / 1.054. So the fit itself is
// within 1.5 % of the build; seed 3's +3.6 % comes from the keyed matte, which
// is wider than the body (a soft band of tens of pixels around its edge).
// Seed 3 at the true build agrees on 99.1 % of the 6-frame labels, at 1.108 on
// 97.7 % (all five differences: ours occluded, truth visible).
// Matching areas instead of overlap was tried and fits 1.24–1.35: the keyed
// matte holds more than the body (hair, backdrop near the head) and areas
// have no way to tell.
// The chest of its own (session 5): the neck label sits on the chest's
// silhouette, and synth's subjects vary each segment by ±4 % about their
// build, so after the one-scale fit the chest (spine_upper) girth is fitted
// alone (within ± chest_refine_range), the rest refitted with it held, and the
// chest once more. With the mocap's spine joints (occlusion.h TorsoJoints) and
// truth poses, 4 frames x 2 cameras of AprilGrid seeds 1-6 (true chest 1.040 /
// 0.996 / 1.065 / 1.005 / 1.097 / 1.094): one pass on synth's true alpha gives
// 1.053 / 0.998 / 1.056 / 1.007 / 1.097 / 1.094, on the keyed matte 1.066 /
// 0.999 / 1.126 / 1.008 / 1.114 / 1.098.
// The keyed matte (augment's keyer) is the limit: on seed 3's blue shirt it is
// wider than the body at every alpha level (one-scale fit 1.104 against 1.055
// on the true alpha). Cutting both silhouettes at an alpha level (tried,
// not kept) does not cure it: at 0.5 / 0.3 / 0.2 / 0.1 the keyed fits are
// 1.136 / 1.085 / 1.048 / 0.975 on seed 3 but 1.024 / 0.964 / 0.929 / 0.873 on
// seed 4 (true alpha: 1.055 and 1.014 at every level), so no one cut fits
// both; the score is the soft IoU of the alphas themselves.
// What cured it (session 19) is the keyer's edge band: its default 6 px keeps
// soft α only near the hard mask's edge, which on the blue shirt sits outside
// the body's half-coverage; the silhouettes now come from
// augment::silhouette_key_options (a band of 2 % of the image height, where
// the foreground unmixing describes the whole falloff). Blind chain, seed 3
// (300 frames, the registered mocap): girth 1.082 / chest 1.133 -> 1.048 /
// 1.084 (true build 1.069, chest 1.065), soft IoU 0.848 -> 0.864, visibility
// agreement 97.8 -> 99.3 %. Chests on seeds 1-6 (true 1.040 / 0.996 / 1.065 /
// 1.005 / 1.097 / 1.094): 1.038 / 0.993 / 1.084 / 0.995 / 1.088 / 1.079, a
// mean error of 0.9 % (the 6 px band's on seeds 1-4: 1.063 / 1.004 / 1.133 /
// 1.007, 2.5 %); visibility 99.6 / 99.9 / 99.3 / 97.2 / 99.4 / 99.3 %.
// Seed 4 lost by it: its neck label's true transmittance sits at the 0.5
// threshold (occlusion.h), and a chest 1 % thin (0.995; 0.997 from 8 or 12
// frames, so a bias, not noise) shows the neck in 216 of its 600 views:
// agreement 99.2 -> 97.2 %.
// Segments of their own (session 21): synth draws every segment's girth
// about the build (± 4 %), so one scale for "the rest" pulls the chest by
// whatever the arms differ. After the one-scale fit each segment of
// segment_groups() is searched with the others held (coordinate ascent until
// nothing moves by the tolerance; the torso's segments overlap in every view,
// so it takes 4-8 sweeps). On the model's own silhouettes (girth_fit_e2e_test)
// every segment comes back within 0.006, the chest 1.0007 for 1.000. On the
// keyed mattes of the blind chain (300 frames), seed 4's chest is 1.002 for
// 1.005 (was 0.995) and its agreement 98.6 %. Fitting EVERY segment thinned
// seed 2's legs (thighs 0.937, feet 0.921 for 0.966 / 0.969: far, dark and
// foreshortened in the views) and cost it 99.9 -> 99.1 %; the default is the
// upper body's four segments (GirthSegments::kUpperBody), the legs, waist,
// pelvis and neck at the one-scale fit (seed 2: 99.8 %).

#include <array>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "annotate/occlusion.h"
#include "core/camera.h"
#include "core/geometry.h"
#include "core/skeleton.h"
#include "tracker/body_model.h"

namespace egocap::annotate {

/// One fisheye image with what the fit needs.
struct SilhouetteView {
  CameraModel camera;                          ///< the fisheye camera's model (pixels)
  Rigid3 cam_from_world;                       ///< camera pose at this frame (world: studio frame, metres)
  std::array<Vec3, kNumLabels> labels_in_world;  ///< mocap label points at this frame (world, metres)
  TorsoJoints torso_in_world;                  ///< the mocap's torso joints, where it gives them
  cv::Mat alpha;                               ///< CV_32F matte in [0, 1], the camera's image size
};

// What a fit is worth (GirthFitResult::verdict). A silhouette that does not constrain
// the girth drives the search to an end of its range: frames that show no
// wearer (a uniform grey keys to a uniform partial alpha, so the widest body
// overlaps most of it) or a matte much wider than the body. Such a fit is not
// evidence of the subject's build (kNotEvidence): at a bound of any factor's
// range, or with soft IoU below min_soft_iou. Below mismatch_soft_iou the body
// the mocap places and the keyed silhouettes barely overlap at any girth: the
// mocap is not where the images show the subject (wrong axes, units or time
// offset; or no subject on green screen in the frames) — kMismatch.
// Measured soft IoU: 0.9999 against the model's own silhouette (girth_fit_test);
// 0.837-0.879 on the keyed mattes of synth sessions (annotate e2e, checkerboard
// and AprilGrid seeds 1 and 2, noise-free and 1.5 cm-noisy mocap: girths 0.998-
// 1.150, none at a bound); 0.34-0.41 on uniform grey mattes (the fit at the top
// of its range); 0.000 on empty ones. min_soft_iou 0.5 lies between.
enum class GirthFitVerdict { kAccepted, kNotEvidence, kMismatch };

/// Which segments get a girth of their own after the one-scale fit (the rest
/// keep it): the chest alone, the upper body (chest, upper arms, forearms,
/// hands: large and near in the head-mounted views), or every segment.
enum class GirthSegments { kChest, kUpperBody, kEvery };

struct GirthFitOptions {
  double min_scale = 0.75;  ///< search range of the girth scale
  double max_scale = 1.35;
  double tolerance = 0.002;  ///< golden-section search stops at this bracket width
  int stride_px = 6;        ///< pixel grid of the score (full resolution / stride² rays per view)
  double head_exclusion_m = 0.18;  ///< rays closer than this to the head label are not scored
  /// > 0: after the one-scale fit, each segment's girth (segment_groups(); the
  /// `segments` of them) is fitted within ± this fraction of the
  /// one-scale fit, the others held, by coordinate ascent: sweeps over the
  /// segments until none moves by more than `tolerance`, at most segment_passes.
  /// Every range is also cut to [min_scale, max_scale]: no factor leaves it.
  double segment_refine_range = 0.12;
  GirthSegments segments = GirthSegments::kUpperBody;
  int segment_passes = 8;
  /// A segment reaching fewer scored grid rays than this (over all views) is
  /// held at the one-scale fit: too little of it is seen to fit.
  int min_segment_rays = 150;
  /// A fit with a lower soft IoU is not evidence (kNotEvidence).
  double min_soft_iou = 0.5;
  /// Below this the mocap and the images do not match (kMismatch).
  double mismatch_soft_iou = 0.1;

  /// Throws InputError "<where>: <field> ..." when an option is out of range.
  void validate(const std::string& where = "girth fit") const;
};

struct GirthFitResult {
  double girth_scale = 1.0;  ///< the one-scale fit (the head's, and every segment's held or not refined)
  JointGirths joint_girths = uniform_girth(1.0);  ///< per joint (= girth_scale unless refined)
  /// Segments held at the one-scale fit, and why ("feet: seen in too few pixels").
  std::vector<std::string> segments_held;
  int segment_sweeps = 0;  ///< coordinate-ascent sweeps run (0: no segment refined)
  int segments_refined = 0;  ///< the first this many of segment_groups() were fitted
  double soft_iou = 0;    ///< overlap at the fitted scale, in [0, 1]
  double area_ratio = 0;  ///< model / image silhouette area over the scored pixels at the fitted scale
  int views = 0;
  int64_t pixels = 0;   ///< grid pixels scored over all views
  GirthFitVerdict verdict = GirthFitVerdict::kAccepted;
  /// Why the verdict is not kAccepted ("girth 1.349 at the top of its range
  /// [0.750, 1.350]; soft IoU 0.449 < 0.5"); empty when accepted.
  std::string reason;

  /// "chest 1.013, upper arms 1.050, ...; held: neck (seen in too few pixels)"; empty
  /// when no segment was refined.
  std::string segments_brief() const;
  std::string brief() const;  ///< "girth 1.042, chest 1.013, soft IoU 0.861 over 2 views (...)", with the reason
  /// {"girth_scale", "joint_girths", "soft_iou", "area_ratio", "views", "pixels", "segments_held", "verdict", "reason"}.
  nlohmann::json to_json() const;
};

/// A segment whose girth the fit refines: the joints whose Gaussians it scales
/// (core Joint order; a limb's left and right together, since a body is
/// nearly symmetric and one side is often out of view).
struct SegmentGroup {
  std::string name;
  std::vector<int> joints;
};
/// The segments in the order of the coordinate ascent: the chest first (it
/// decides the neck, occlusion.h), then the arms, the neck and the rest of the
/// torso, the legs. The head is never fitted (the header: its rays are not scored).
const std::vector<SegmentGroup>& segment_groups();

/// Fits the girth scale and judges the fit (verdict, reason). InputError when
/// there is no view, a matte's size differs from its camera's image, or options
/// are out of range; a poor fit is not an error here (the caller decides).
GirthFitResult fit_girth_scale(const tracker::BodyModel& model, std::span<const SilhouetteView> views,
                         const GirthFitOptions& options = {});

/// The soft IoU of the model silhouette at one girth scale.
double silhouette_soft_iou(const tracker::BodyModel& model, std::span<const SilhouetteView> views, double girth_scale,
                           int stride_px);

}  // namespace egocap::annotate
