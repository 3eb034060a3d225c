#include "tracker/tracker.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>

#include <fmt/format.h>

#include "core/error.h"
#include "core/random.h"

namespace egocap::tracker {

void TrackerOptions::validate(const std::string& where) const {
  const TrackerOptions& o = *this;
  o.energy.validate(where);
  if (o.iterations < 1 || o.iterations > 100000)
    throw_input_error(where, "iterations must be in [1, 100000], got {}", o.iterations);
  if (!(o.step_rad > 0.0 && o.step_rad <= 1.0))
    throw_input_error(where, "step_rad must be in (0, 1], got {}", o.step_rad);
  if (!(o.final_step_rad > 0.0 && o.final_step_rad <= o.step_rad))
    throw_input_error(where, "final_step_rad must be in (0, step_rad], got {}", o.final_step_rad);
  if (!(o.tolerance >= 0.0)) throw_input_error(where, "tolerance must be >= 0, got {}", o.tolerance);
  if (o.stochastic && !(o.pixel_fraction > 0.0 && o.pixel_fraction <= 1.0))
    throw_input_error(where, "pixel_fraction must be in (0, 1], got {}", o.pixel_fraction);
  if (o.stochastic && !(o.gaussian_dropout >= 0.0 && o.gaussian_dropout < 1.0))
    throw_input_error(where, "gaussian_dropout must be in [0, 1), got {}", o.gaussian_dropout);
}

std::string FrameResult::brief() const {
  return fmt::format("{} iterations{}, E {:.5f} (colour {:.5f}, detection {:.5f}, pose {:.5f}, smooth {:.5f}), {:.2f} s",
                     iterations, converged ? " (converged)" : "", energy.total(), energy.colour, energy.detection,
                     energy.pose, energy.smooth, seconds);
}

nlohmann::json FrameResult::to_json() const {
  nlohmann::json labels = nlohmann::json::array();
  for (const Vec3& p : labels_in_head) labels.push_back({p.x(), p.y(), p.z()});
  return {{"theta_rad", pose.theta_rad},
          {"iterations", iterations},
          {"converged", converged},
          {"energy", {{"colour", energy.colour}, {"detection", energy.detection}, {"pose", energy.pose},
                      {"smooth", energy.smooth}, {"total", energy.total()}}},
          {"seconds", seconds},
          {"labels_in_head_m", labels}};
}

namespace {

Pose step_pose(const Pose& p, const PoseGradient& direction, double alpha) {
  Pose out = p;
  for (int k = 0; k < kNumPoseParams; ++k) out[k] -= alpha * direction[static_cast<std::size_t>(k)];
  return clamp_to_limits(out);
}

double max_abs(const PoseGradient& g) {
  double m = 0.0;
  for (double v : g) m = std::max(m, std::abs(v));
  return m;
}

}  // namespace

FrameResult solve_pose(const PoseEnergy& energy, const Pose& initial, const TrackerOptions& options,
                       std::uint64_t frame_index) {
  options.validate();
  const auto t0 = std::chrono::steady_clock::now();
  FrameResult result;
  Pose pose = clamp_to_limits(initial);
  PoseGradient grad{};
  std::deque<double> history;  // total energy of the last iterations (full evaluations)
  const auto converged_now = [&](double e) {
    history.push_back(e);
    if (history.size() > 11) history.pop_front();
    return history.size() == 11 && std::abs(history.front() - history.back()) < options.tolerance;
  };
  Sampling sampling{options.pixel_fraction, options.gaussian_dropout, 0};
  const Sampling* sp = options.stochastic ? &sampling : nullptr;
  const auto draw_seed = [&](int it) {
    return stream_seed(options.seed, "tracker sampling", static_cast<std::uint64_t>(frame_index),
                       static_cast<std::uint64_t>(it));
  };

  int it = 0;
  if (options.solver == Solver::kAdam) {
    std::array<double, kNumPoseParams> m{}, v{};
    const double b1 = 0.9, b2 = 0.999, eps = 1e-12;
    const double decay = options.iterations > 1
                             ? std::pow(options.final_step_rad / options.step_rad, 1.0 / (options.iterations - 1))
                             : 1.0;
    double lr = options.step_rad;
    for (it = 0; it < options.iterations; ++it) {
      sampling.seed = draw_seed(it);
      const EnergyTerms e = energy.evaluate(pose, &grad, nullptr, sp);
      if (!options.stochastic && converged_now(e.total())) {
        result.converged = true;
        break;
      }
      const double c1 = 1.0 - std::pow(b1, it + 1), c2 = 1.0 - std::pow(b2, it + 1);
      PoseGradient dir{};
      double rms_max = 0.0;
      for (std::size_t k = 0; k < kNumPoseParams; ++k) {
        m[k] = b1 * m[k] + (1 - b1) * grad[k];
        v[k] = b2 * v[k] + (1 - b2) * grad[k] * grad[k];
        rms_max = std::max(rms_max, std::sqrt(v[k] / c2));
      }
      const double floor = options.adam_floor * rms_max + eps;
      for (std::size_t k = 0; k < kNumPoseParams; ++k) dir[k] = (m[k] / c1) / (std::sqrt(v[k] / c2) + floor);
      pose = step_pose(pose, dir, lr);
      lr *= decay;
    }
  } else {
    double alpha = -1.0;  // step per unit gradient; set from step_rad at the first iteration
    for (it = 0; it < options.iterations; ++it) {
      sampling.seed = draw_seed(it);
      const EnergyTerms e = energy.evaluate(pose, &grad, nullptr, sp);
      const double gmax = max_abs(grad);
      if (gmax == 0.0) {
        result.converged = true;
        break;
      }
      if (!options.stochastic && converged_now(e.total())) {
        result.converged = true;
        break;
      }
      if (alpha < 0.0 || options.stochastic) alpha = options.step_rad / gmax;
      if (options.stochastic) {
        pose = step_pose(pose, grad, alpha);
        continue;
      }
      // Armijo backtracking from twice the last accepted step.
      double g2 = 0.0;
      for (double g : grad) g2 += g * g;
      double trial = 2.0 * alpha;
      bool accepted = false;
      for (int tries = 0; tries < 12; ++tries) {
        const Pose candidate = step_pose(pose, grad, trial);
        const double ec = energy.evaluate(candidate).total();
        if (ec <= e.total() - 1e-4 * trial * g2) {
          pose = candidate;
          alpha = trial;
          accepted = true;
          break;
        }
        trial *= 0.5;
      }
      if (!accepted) {
        result.converged = true;  // no descent step of any useful size: a minimum for this energy's precision
        break;
      }
    }
  }
  result.pose = pose;
  result.iterations = it;
  result.energy = energy.evaluate(pose);
  const PosedBody posed = energy.body().forward(Rigid3::identity(), pose);
  result.labels_in_head = posed.labels_in_world;
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return result;
}

SequenceTracker::SequenceTracker(const BodyModel& body, const TrackerOptions& options)
    : body_(body), options_(options) {
  options_.validate();
}

void SequenceTracker::reset(const Pose& initial) {
  prev1_.reset();
  prev2_.reset();
  next_init_ = initial;
}

FrameResult SequenceTracker::track(std::span<const TrackerView> views, const std::optional<Pose>& init) {
  PoseEnergy energy(body_, views, options_.energy);
  if (prev1_ && prev2_) energy.set_previous_poses(prev1_, prev2_);
  const FrameResult r = solve_pose(energy, init ? *init : next_init_, options_, frame_++);
  prev2_ = prev1_;
  prev1_ = r.pose;
  if (!prev2_) prev2_ = prev1_;  // one previous frame: ζ-extrapolation from a standstill
  next_init_ = r.pose;
  summary_.frames += 1;
  summary_.converged += r.converged ? 1 : 0;
  summary_.mean_iterations += (r.iterations - summary_.mean_iterations) / summary_.frames;
  summary_.seconds += r.seconds;
  return r;
}

}  // namespace egocap::tracker
