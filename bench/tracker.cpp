// The tracker's energy and its optimisation (tracker/energy.h, tracker.h):
// one iteration (energy + analytic gradient over the 37 parameters) at
// 128×128 cells per view, two fisheye views, the 91-Gaussian body, on all
// cores; the stochastic iteration (5 % of the pixels, half the Gaussians
// dropped from the gradient); the scaling with resolution (64, 128, 256
// cells per side); and a frame's whole solve (200 iterations) with Adam and
// with the paper's line-search descent side by side (final energy, label
// error). The views: the body in a walking pose rendered by the renderer at
// 1280×1024 on a green backdrop; the start 5° off in every parameter.
#include <benchmark/benchmark.h>

#include <opencv2/core/utility.hpp>

#include "testing/tracker_cameras.h"
#include "testing/tracker_scenes.h"
#include "tracker/render.h"
#include "tracker/tracker.h"

namespace egocap::tracker {
namespace {

/// The walking body at 1280×1024 on green (the tests' scene, testing/tracker_scenes.h).
const std::vector<TrackerView>& views() {
  static const std::vector<TrackerView> v = render_views(BodyModel(), walking_pose(), 1.0);
  return v;
}

/// A start 5° off in every parameter (a tracking step's typical distance).
Pose start_pose() {
  Pose p = walking_pose();
  for (int k = 0; k < kNumPoseParams; ++k) p[k] += deg_to_rad(5.0) * ((k * 7919) % 13 - 6) / 6.0;
  return clamp_to_limits(p);
}

void BM_Iteration(benchmark::State& state) {
  EnergyOptions eo;
  eo.resolution = static_cast<int>(state.range(0));
  eo.background_rgb = kGreen;
  eo.colour_term = state.range(1) ? ColourTerm::kComposite : ColourTerm::kDissimilarity;
  if (std::getenv("EGOCAP_B_PANEL")) eo.panel_sigmas = std::atof(std::getenv("EGOCAP_B_PANEL"));
  if (std::getenv("EGOCAP_B_MINT")) eo.min_transmittance = std::atof(std::getenv("EGOCAP_B_MINT"));
  if (std::getenv("EGOCAP_B_CULL")) eo.cull_sigmas = std::atof(std::getenv("EGOCAP_B_CULL"));
  if (std::getenv("EGOCAP_B_THREADS")) eo.num_threads = std::atoi(std::getenv("EGOCAP_B_THREADS"));
  const BodyModel body;
  PoseEnergy energy(body, views(), eo);
  const Pose p = start_pose();
  PoseGradient g{};
  for (auto _ : state) {
    benchmark::DoNotOptimize(energy.evaluate(p, &g));
  }
  state.counters["pairs"] = static_cast<double>(energy.last_pairs());
  state.counters["lens_px"] = energy.lens_pixels();
}
BENCHMARK(BM_Iteration)->ArgNames({"res", "composite"})->Args({128, 0})->Args({128, 1})->Args({64, 0})->Args({256, 0})
    ->Unit(benchmark::kMillisecond)->UseRealTime();

/// The default body with about `count` Gaussians: every other one dropped
/// (45) or each split into k (182, 364) along its segment, σ scaled by
/// k^(-1/3) so the body keeps its volume. The views stay the 91-Gaussian
/// body's: what is measured is the cost, not the fit.
BodyModel body_with_about(int count) {
  const BodyModel body;
  const auto& base = body.gaussians();
  std::vector<BodyGaussian> out;
  if (count < static_cast<int>(base.size())) {
    for (std::size_t i = 0; i < base.size(); i += 2) {
      BodyGaussian g = base[i];
      g.sigma_m *= std::cbrt(2.0);
      out.push_back(g);
    }
  } else {
    const int k = std::max(1, count / static_cast<int>(base.size()));
    const double s = std::cbrt(1.0 / k);
    for (const BodyGaussian& g : base)
      for (int c = 0; c < k; ++c) {
        BodyGaussian h = g;
        h.sigma_m = g.sigma_m * s;
        h.centre_in_joint_m.z() += g.sigma_m * ((c + 0.5) / k - 0.5);
        out.push_back(h);
      }
  }
  return body.with_gaussians(std::move(out));
}

/// One full iteration (energy + gradient) against the Gaussian count.
void BM_IterationByGaussians(benchmark::State& state) {
  EnergyOptions eo;
  eo.background_rgb = kGreen;
  const BodyModel body = body_with_about(static_cast<int>(state.range(0)));
  PoseEnergy energy(body, views(), eo);
  const Pose p = start_pose();
  PoseGradient g{};
  for (auto _ : state) benchmark::DoNotOptimize(energy.evaluate(p, &g));
  state.counters["gaussians"] = static_cast<double>(body.gaussians().size());
  state.counters["pairs"] = static_cast<double>(energy.last_pairs());
}
BENCHMARK(BM_IterationByGaussians)->ArgName("about")->Arg(45)->Arg(91)->Arg(182)->Arg(364)
    ->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_StochasticIteration(benchmark::State& state) {
  EnergyOptions eo;
  eo.resolution = 128;
  eo.background_rgb = kGreen;
  if (std::getenv("EGOCAP_B_THREADS")) eo.num_threads = std::atoi(std::getenv("EGOCAP_B_THREADS"));
  const BodyModel body;
  PoseEnergy energy(body, views(), eo);
  const Pose p = start_pose();
  PoseGradient g{};
  std::uint64_t seed = 1;
  for (auto _ : state) {
    const double fraction = std::getenv("EGOCAP_B_FRACTION") ? std::atof(std::getenv("EGOCAP_B_FRACTION")) : TrackerOptions().pixel_fraction;
    Sampling s{fraction, 0.5, seed++};
    benchmark::DoNotOptimize(energy.evaluate(p, &g, nullptr, &s));
  }
}
BENCHMARK(BM_StochasticIteration)->Unit(benchmark::kMillisecond)->UseRealTime();

/// A frame's whole solve (200 iterations, the views' sampling included), and
/// the solvers side by side: the final energy (composite term) and the mean
/// error of the 17 labels against the pose the views show.
void BM_FrameSolve(benchmark::State& state) {
  TrackerOptions to;
  to.energy.background_rgb = kGreen;
  to.energy.colour_term = ColourTerm::kComposite;
  to.energy.colour_weight = 100.0;
  to.stochastic = state.range(0) != 0;
  to.solver = state.range(1) ? Solver::kGradientDescent : Solver::kAdam;
  to.tolerance = 0.0;  // always the full 200 iterations
  const BodyModel body;
  FrameResult r;
  for (auto _ : state) {
    PoseEnergy energy(body, views(), to.energy);  // per frame: sampling the views is part of it
    r = solve_pose(energy, start_pose(), to);
    benchmark::DoNotOptimize(r);
  }
  const auto truth = body.forward(Rigid3::identity(), walking_pose()).labels_in_world;
  double err = 0.0;
  for (int l = 1; l < kNumLabels; ++l) err += (r.labels_in_head[static_cast<std::size_t>(l)] - truth[static_cast<std::size_t>(l)]).norm();
  state.counters["energy"] = r.energy.total();
  state.counters["joint_err_mm"] = 1e3 * err / (kNumLabels - 1);
  state.counters["iterations"] = r.iterations;
}
BENCHMARK(BM_FrameSolve)->ArgNames({"stochastic", "descent"})->Args({0, 0})->Args({1, 0})->Args({0, 1})
    ->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(3);

}  // namespace
}  // namespace egocap::tracker

BENCHMARK_MAIN();
