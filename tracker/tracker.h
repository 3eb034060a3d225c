#pragma once
// EgoCap's pose optimisation (paper, "Real-Time Optimization"): per frame,
// minimise E(θ) of tracker/energy.h from an initial pose — the previous
// frame's (tracking) or a given one (validation: the annotation's pose).
//
// Solvers:
//   kGradientDescent  the paper's: θ ← θ − α ∇E with α from a backtracking
//                     line search (Armijo, factor 0.5, start at twice the last
//                     accepted step), steps in radians; with stochastic
//                     sampling the line search has no consistent energy to
//                     compare, so the step is fixed there (step_rad / |∇E|∞).
//   kAdam             Adam (Kingma & Ba 2015) with a step of step_rad per
//                     parameter decaying geometrically to final_step_rad: each
//                     parameter moves by about the step whatever its gradient's
//                     scale (a wrist angle's gradient is ~100× smaller than the
//                     spine's), which plain descent cannot do with one α — down
//                     to a floor (adam_floor) below which a parameter's step
//                     shrinks with its gradient.
// Stopping: after `iterations`, or when the total energy has changed by less
// than `tolerance` (absolute, the energy's units) over the last 10 iterations
// (full evaluations only) — then `converged` is set.
// The pose is clamped to its anatomical limits after every step (E_pose
// penalises what remains: nothing, after the clamp — kept for the gradient of
// poses given from outside).
//
// Result frames: labels_in_head are the 18 labels of the model at the solved
// pose, head frame (body_model.h), metres.

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/skeleton.h"
#include "tracker/body_model.h"
#include "tracker/energy.h"

namespace egocap::tracker {

enum class Solver { kGradientDescent, kAdam };

struct TrackerOptions {
  EnergyOptions energy;
  Solver solver = Solver::kAdam;
  int iterations = 200;           ///< per frame (the paper's 200)
  double step_rad = 0.03;         ///< Adam's first step; descent's first trial step (largest |Δθ_k|)
  double final_step_rad = 0.002;  ///< Adam's last step
  /// Adam's denominator is at least this fraction of the largest parameter's
  /// RMS gradient: a parameter the images hardly see (a leg hidden behind the
  /// torso) gets a step in proportion to its gradient, not a full step on noise.
  /// Plain Adam (0) let the hidden legs of synth's gesture drift 150–290 mm
  /// (37.4 mm mean joint error on seed 2); 0.05 gives 7.9 mm there, and
  /// walk / gesture seeds 1–3 all stay within 16 mm (scripts/measure_tracker.sh).
  double adam_floor = 0.05;
  double tolerance = 1e-6;        ///< energy change over 10 iterations that counts as converged
  bool stochastic = false;        ///< sample pixels and drop Gaussians each iteration
  double pixel_fraction = 0.05;   ///< with stochastic: 1 in 20 pixels per iteration
  double gaussian_dropout = 0.5;  ///< with stochastic
  std::uint64_t seed = 1;         ///< the stochastic draws (with the frame index)

  /// Throws InputError "<where>: <field> ..." when an option (or energy's) is out of range.
  void validate(const std::string& where = "tracker options") const;
};

struct FrameResult {
  Pose pose;                       ///< radians, clamped to the limits
  EnergyTerms energy;              ///< at `pose`, full evaluation
  int iterations = 0;
  bool converged = false;
  std::array<Vec3, kNumLabels> labels_in_head;  ///< metres, head frame
  double seconds = 0;              ///< wall time of the solve

  /// One line for logs: iterations, convergence, the energy's terms.
  std::string brief() const;
  /// {"theta_rad": [...], "iterations", "converged", "energy": {terms}, "seconds",
  ///  "labels_in_head_m": [[x, y, z] × 18]}.
  nlohmann::json to_json() const;
};

/// Minimises the energy from `initial`. `frame_index` varies the stochastic draws.
FrameResult solve_pose(const PoseEnergy& energy, const Pose& initial, const TrackerOptions& options,
                       std::uint64_t frame_index = 0);

/// Tracks a sequence: frame 0 from `initial`, every later frame from the
/// previous result, with E_smooth from frame 1 on (θ_{t−1} standing in for
/// θ_{t−2} until there are two previous results: no velocity yet).
struct TrackSummary {
  int frames = 0, converged = 0;
  double mean_iterations = 0, seconds = 0;
};
class SequenceTracker {
 public:
  SequenceTracker(const BodyModel& body, const TrackerOptions& options);
  /// Solves one frame from its views. `init` overrides the previous result as
  /// the starting pose (validation); the previous results still feed E_smooth.
  FrameResult track(std::span<const TrackerView> views, const std::optional<Pose>& init = std::nullopt);
  /// Forget the previous frames (a new sequence, or a gap).
  void reset(const Pose& initial);
  const TrackSummary& summary() const { return summary_; }

 private:
  BodyModel body_;
  TrackerOptions options_;
  std::optional<Pose> prev1_, prev2_;
  Pose next_init_{};
  std::uint64_t frame_ = 0;
  TrackSummary summary_;
};

}  // namespace egocap::tracker
