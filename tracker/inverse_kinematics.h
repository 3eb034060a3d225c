#pragma once
// The body model fitted to 3D label points (a mocap frame): the head's pose
// and the 37 pose parameters whose labels (body_model.h) lie closest to the
// given points — how the tracker starts from a mocap annotation (validation)
// and where its head frame sits in the rig when no mount calibration exists.
// And the subject's bone lengths from such points.
//
// Fit: Levenberg–Marquardt on Σ_l |frame_from_head · p_l(θ) − x_l|² +
// prior_weight · Σ_k θ_k² (metres², rad²), θ clamped to its limits after each
// step; the Jacobian analytic (body_model.h joint_poses axes: ∂p/∂θ_k =
// a_k × (p − joint)), the head's rotation perturbed on the left. Labels with a
// non-finite point take no part. The prior picks the least-bent pose among
// those that fit equally: a twist about a bone that no label shows, and the
// head's own orientation — one head label does not fix it, the neck's three
// parameters trade against it (tests: up to 30° apart for the same labels).
// Where the cameras hang off the head (the tracker), one head frame per
// sequence is therefore chosen (the mount) and θ fitted with it fixed
// (LabelFitOptions::fix_head).

#include <array>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/geometry.h"
#include "core/skeleton.h"
#include "tracker/body_model.h"

namespace egocap::tracker {

struct LabelFitOptions {
  int iterations = 100;
  /// Keep `start`'s head frame (a known mount): fit θ only.
  bool fix_head = false;
  double prior_weight = 1e-4;  ///< m² per rad²: 1 cm² of label residual weighs as 1 rad² of bending

  /// Throws InputError "<where>: <field> ..." when an option is out of range.
  void validate(const std::string& where = "label fit options") const;
};

struct LabelFitResult {
  Rigid3 frame_from_head;  ///< the head joint's frame in the points' frame
  Pose pose;               ///< clamped to the limits
  double rms_m = 0;        ///< RMS label residual
  int labels_used = 0;

  std::string brief() const;  ///< "RMS 0.012 m over 17 labels"
  /// {"frame_from_head": core rigid_to_json, "theta_rad", "rms_m", "labels_used"}.
  nlohmann::json to_json() const;
};

/// Fits the model to `points` (the 18 labels, in any rigid frame, metres;
/// NaN = missing). `start`: a first guess (else the head at the head label,
/// upright, facing the mean of the shoulders' normal). Throws InputError with
/// fewer than 6 finite labels or without the head and neck.
LabelFitResult fit_pose_to_labels(const BodyModel& body, const std::array<Vec3, kNumLabels>& points,
                                  const std::optional<LabelFitResult>& start = std::nullopt,
                                  const LabelFitOptions& options = {});

/// A BodyShape whose bone lengths match the median label distances over
/// `frames` (each the 18 labels, metres, NaN = missing): the height from the
/// neck–hip and hip–ankle lengths, each limb bone's scale from its labels; the
/// torso joints without labels keep the height's proportions. Left and right
/// are fitted separately. Throws InputError when no frame has the labels.
BodyShape shape_from_labels(const std::vector<std::array<Vec3, kNumLabels>>& frames);

}  // namespace egocap::tracker
