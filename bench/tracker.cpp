// The tracker's energy and its optimisation (tracker/energy.h, tracker.h):
// one iteration (energy + analytic gradient over the 37 parameters) at
// 128×128 cells per view, two fisheye views, the 91-Gaussian body, on all
// cores; the stochastic iteration (10 % of the pixels, half the Gaussians
// dropped from the gradient); the scaling with resolution and with the number
// of Gaussians (bodies of 91 / 182 / 364 Gaussians: each Gaussian split into
// 2 or 4 of the same total density); and a frame's whole solve (200
// iterations). The views: the body in a walking pose rendered by the
// renderer at 1280×1024 on a green backdrop.
#include <benchmark/benchmark.h>

#include <opencv2/core/utility.hpp>

#include "tests/tracker/cameras.h"
#include "tracker/render.h"
#include "tracker/tracker.h"

namespace egocap::tracker {
namespace {

const Vec3 kGreen(0.15, 0.65, 0.20);

Pose walking_pose() {
  Pose p;
  p[pose_index("neck_flex")] = 0.25;
  p[pose_index("right_shoulder_flex")] = 0.4;
  p[pose_index("left_shoulder_flex")] = -0.3;
  p[pose_index("right_elbow_flex")] = 0.6;
  p[pose_index("left_elbow_flex")] = 0.3;
  p[pose_index("right_hip_flex")] = 0.35;
  p[pose_index("left_hip_flex")] = -0.15;
  p[pose_index("right_knee_flex")] = 0.4;
  p[pose_index("left_knee_flex")] = 0.2;
  return p;
}

const std::vector<TrackerView>& views() {
  static const std::vector<TrackerView> v = [] {
    const BodyModel body;
    const PosedBody posed = body.forward(Rigid3::identity(), walking_pose());
    std::vector<TrackerView> out;
    for (bool left : {true, false}) {
      TrackerView tv;
      tv.camera = equidistant_fisheye();
      tv.head_from_camera = default_head_from_rig() * default_rig_from_camera(left);
      RenderOptions ro;
      ro.background_rgb = kGreen;
      tv.image_bgr8 = render(posed, tv.camera, tv.head_from_camera.inverse(), ro).colour_bgr8;
      out.push_back(tv);
    }
    return out;
  }();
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

void BM_StochasticIteration(benchmark::State& state) {
  EnergyOptions eo;
  eo.resolution = 128;
  eo.background_rgb = kGreen;
  const BodyModel body;
  PoseEnergy energy(body, views(), eo);
  const Pose p = start_pose();
  PoseGradient g{};
  std::uint64_t seed = 1;
  for (auto _ : state) {
    Sampling s{0.1, 0.5, seed++};
    benchmark::DoNotOptimize(energy.evaluate(p, &g, nullptr, &s));
  }
}
BENCHMARK(BM_StochasticIteration)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_FrameSolve(benchmark::State& state) {
  TrackerOptions to;
  to.energy.background_rgb = kGreen;
  to.stochastic = state.range(0) != 0;
  to.tolerance = 0.0;  // always the full 200 iterations
  const BodyModel body;
  for (auto _ : state) {
    PoseEnergy energy(body, views(), to.energy);  // per frame: sampling the views is part of it
    benchmark::DoNotOptimize(solve_pose(energy, start_pose(), to));
  }
}
BENCHMARK(BM_FrameSolve)->ArgNames({"stochastic"})->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(3);

}  // namespace
}  // namespace egocap::tracker

BENCHMARK_MAIN();
