#pragma once
// Registering the mocap to the studio. A mocap system keeps its own clock and
// its own world; neither is the studio's. What the two systems share is the
// wearer's head: track-rig solves the head rig's pose on the video clock in the
// studio's world, and the mocap tracks the head label on its own clock in its
// own world. The rig is worn on the head, so the head label is a fixed point
// of the rig frame. Three unknowns follow, estimated jointly:
//   offset_s          t_mocap = t_video + offset_s (annotate/labels.h), sub-frame;
//   world_from_mocap  x_world = scale · R · x_mocap + t (rotation, translation;
//                     scale only when asked: a file whose units are unknown);
//   head_in_rig_m     the mocap's head label in the rig frame, metres.
// Model, for every mocap sample k (at mocap time τ_k; a marker-less system's
// noise is white per sample, so the samples are the observations), against
// the rig interpolated to video time τ_k − offset_s between two ok poses:
//   r_k = world_from_rig(τ_k − offset_s) · head_in_rig − (scale · R · head_mocap_k + t),
// least squares with a Huber loss on |r_k| (a rig-pose glitch or a mocap spike
// weighs as one sample, not as its square). (The other way round, the mocap
// interpolated to each video frame, zig-zags between noisy samples: the cost
// is then rough in the offset at the scale of a sample, 3-4 times less precise.)
//
// Search: the offset is not convex (a walk repeats itself), so it is searched
// first on a grid of half the finer of the two sample intervals, over every
// offset that keeps at least min_overlap of the video frames inside the clip
// (or the given range); at each offset the rest is solved from Umeyama's
// similarity between the mocap head and the rig's position by a few
// Gauss-Newton steps. Around the grid's best, the offset's profile (that
// solve, to convergence, every tenth of the finer sample interval) is fitted
// with a parabola over one such interval either side of its minimum: its
// vertex is the offset. Then Ceres refines the rest at that offset with the
// Huber loss.
// Uncertainty: the offset's from the profile's curvature, var = 2 s² / C''
// (C the sum of squared residuals, s² = C / (3 n − parameters)); the others
// from Ceres' covariance at the offset, scaled by s² (conditional on the
// offset, so a little small). A direction the data do not fix (a head that
// never turned, a subject who never moved) leaves the covariance undefined:
// the sigmas are then NaN and a warning says why.
// Identifiability: the rotation needs a head trajectory that is not a straight
// line; head_in_rig needs the head to turn; the offset needs the head to move.

#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "annotate/mapping.h"
#include "annotate/mocap.h"
#include "core/geometry.h"

namespace egocap::annotate {

/// One video frame's rig pose (track-rig's, status ok) at its video time.
struct RigSample {
  double t_video_s = 0;
  Rigid3 world_from_rig;
};

/// The mocap's head label at its stored samples (mocap world, metres).
struct MocapHeadTrack {
  std::string source;               ///< the clip, for messages
  std::vector<double> times_s;      ///< mocap times, strictly increasing, at least 2
  std::vector<Vec3> positions_m;    ///< one per time
};

struct MocapRegistrationOptions {
  /// Offsets searched, seconds (both NaN: every offset keeping min_overlap of
  /// the frames inside the clip).
  double offset_min_s = std::numeric_limits<double>::quiet_NaN();
  double offset_max_s = std::numeric_limits<double>::quiet_NaN();
  /// At least this fraction of the frames with a rig pose must fall inside the
  /// clip at an offset for it to be considered (0 < f <= 1).
  double min_overlap = 0.8;
  bool estimate_scale = false;
  /// The mocap's world when it is known: a marker-less system calibrated with
  /// the studio's own cameras (as EgoCap's Captury setup) shares the studio's
  /// world up to its axes convention. Then only the offset and the head point
  /// are estimated (4 unknowns instead of 10: a short or noisy take still fixes
  /// them), and world_from_mocap is this (scale 1).
  std::optional<Rigid3> fixed_world_from_mocap;
  /// Huber scale on a frame's residual, metres: mocap joint noise (about 1.5 cm
  /// per axis for a marker-less system) stays in the quadratic part.
  double huber_m = 0.05;
  /// The fit is refused (InputError) above this RMS, metres: the mocap's head
  /// does not follow the rig at any offset (the wrong file, mapping or units).
  double max_rms_m = 0.1;
  int min_frames = 10;
  /// Mocap samples the grid search uses at most (spread evenly); the profile
  /// uses up to 5000, the refinement every one.
  int search_samples = 200;
  int max_iterations = 100;

  /// InputError naming `where` and the field for a value out of range.
  void validate(const std::string& where) const;
  nlohmann::json to_json() const;
};

struct MocapRegistrationResult {
  double offset_s = 0;
  Rigid3 world_from_mocap;   ///< rotation and translation (x_world = scale · R · x + t)
  double scale = 1;          ///< 1 unless estimated
  Vec3 head_in_rig_m = Vec3::Zero();
  /// 1-sigma uncertainties (NaN where the data leave the direction free; 0 for
  /// what was given: the world with fixed_world_from_mocap, the scale unless
  /// estimated).
  double sigma_offset_s = 0;
  double sigma_rotation_rad = 0;     ///< largest axis
  double sigma_translation_m = 0;    ///< largest axis
  double sigma_scale = 0;            ///< 0 when not estimated
  double sigma_head_in_rig_m = 0;    ///< largest axis
  double rms_m = 0;                  ///< residual RMS over the samples used, metres
  double max_residual_m = 0;
  int samples_used = 0;              ///< mocap samples within the rig's frames at offset_s
  int samples_beyond_huber = 0;      ///< residual above huber_m (down-weighted)
  int frames_with_mocap = 0;         ///< video frames with an ok rig pose inside the clip at offset_s
  int frames_outside_clip = 0;       ///< and outside it
  /// The best grid offset more than two grid steps from this one that is a
  /// local minimum, and its cost over the best's (NaN when there is none). Near
  /// 1: the motion repeats and the offset is ambiguous.
  double runner_up_offset_s = std::numeric_limits<double>::quiet_NaN();
  double runner_up_cost_ratio = std::numeric_limits<double>::quiet_NaN();
  double search_step_s = 0;
  int offsets_searched = 0;
  int iterations = 0;
  bool converged = false;
  std::vector<std::string> warnings;

  std::string brief() const;
  nlohmann::json to_json() const;
};

/// The head label of `clip` through `mapping` at every stored sample (mocap
/// world, metres).
MocapHeadTrack mocap_head_track(const MocapClip& clip, const ResolvedMapping& mapping);

/// Registers the mocap head track to the rig trajectory (see the file comment).
/// InputError naming `where` when too few frames have a rig pose, when no
/// offset keeps min_overlap of them inside the clip (the clip's and the
/// video's spans are named), or when the best fit's RMS exceeds max_rms_m.
MocapRegistrationResult register_mocap(const std::vector<RigSample>& rig, const MocapHeadTrack& head,
                                       const MocapRegistrationOptions& options, const std::string& where);

}  // namespace egocap::annotate
