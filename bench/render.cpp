// Ray-casting renderer of the Gaussian body (tracker/render.h): milliseconds
// per 1280×1024 frame, on all cores (2 on CI machines).
//   fisheye: the OCam model of an equidistant 180° lens (testing/tracker_cameras.h),
//            the left camera of the default head rig, the body in an
//            egocentric walking pose 0.2–1.8 m below it;
//   static:  a pinhole studio camera 4 m from the body;
//   frame10: the full studio frame, 8 static views in a ring + 2 fisheye.
// Ray tables are built once (cached) before timing, as in a real session.
// Run: build/bench/bench_render --benchmark_min_time=2

#include <benchmark/benchmark.h>

#include "testing/tracker_cameras.h"
#include "tracker/body_model.h"
#include "tracker/render.h"

namespace egocap::tracker {
namespace {

Pose walking_pose() {
  Pose p;
  p[pose_index("neck_flex")] = 0.35;  // looking down a little
  p[pose_index("right_shoulder_flex")] = 0.4;
  p[pose_index("left_shoulder_flex")] = -0.3;
  p[pose_index("right_shoulder_abduct")] = 0.15;
  p[pose_index("left_shoulder_abduct")] = 0.15;
  p[pose_index("right_elbow_flex")] = 0.9;
  p[pose_index("left_elbow_flex")] = 0.5;
  p[pose_index("right_hip_flex")] = -0.3;
  p[pose_index("left_hip_flex")] = 0.45;
  p[pose_index("left_knee_flex")] = 0.5;
  p[pose_index("right_knee_flex")] = 0.15;
  p[pose_index("left_ankle_flex")] = 0.1;
  return clamp_to_limits(p);
}

struct Scene {
  BodyModel model;
  Rigid3 world_from_head = Rigid3(Eigen::Quaterniond::Identity(), Vec3(0, 0, 1.62));
  PosedBody body = model.forward(world_from_head, walking_pose());
  CameraModel fisheye = CameraModel(equidistant_fisheye());
  CameraModel pinhole = CameraModel(studio_pinhole());
  Rigid3 fisheye_from_world(bool left) const {
    return (world_from_head * default_head_from_rig() * default_rig_from_camera(left)).inverse();
  }
  Rigid3 static_from_world(int i) const {
    const double a = 2.0 * kPi * i / 8.0;
    return look_at(Vec3(4.0 * std::cos(a), 4.0 * std::sin(a), 1.8), Vec3(0, 0, 1.0), Vec3(0, 0, 1));
  }
  Scene() {
    cached_ray_table(fisheye, 1);
    cached_ray_table(pinhole, 1);
  }
};

const Scene& scene() {
  static const Scene s;
  return s;
}

void report(benchmark::State& state, const RenderResult& r) {
  state.counters["rays_hit"] = static_cast<double>(r.rays_integrated);
  state.counters["gauss_per_ray"] =
      r.rays_integrated ? static_cast<double>(r.gaussian_ray_pairs) / static_cast<double>(r.rays_integrated) : 0.0;
}

void BM_RenderFisheye(benchmark::State& state) {
  const Scene& s = scene();
  RenderOptions o;
  o.background_rgb = Vec3(0.1, 0.8, 0.2);
  RenderResult r;
  for (auto _ : state) {
    r = render(s.body, s.fisheye, s.fisheye_from_world(true), o);
    benchmark::DoNotOptimize(r.alpha.data);
  }
  report(state, r);
}
BENCHMARK(BM_RenderFisheye)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_RenderStatic(benchmark::State& state) {
  const Scene& s = scene();
  RenderResult r;
  for (auto _ : state) {
    r = render(s.body, s.pinhole, s.static_from_world(1), RenderOptions());
    benchmark::DoNotOptimize(r.alpha.data);
  }
  report(state, r);
}
BENCHMARK(BM_RenderStatic)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_RenderFrame10Views(benchmark::State& state) {
  const Scene& s = scene();
  for (auto _ : state) {
    for (int i = 0; i < 8; ++i) {
      const RenderResult r = render(s.body, s.pinhole, s.static_from_world(i), RenderOptions());
      benchmark::DoNotOptimize(r.alpha.data);
    }
    for (bool left : {true, false}) {
      const RenderResult r = render(s.body, s.fisheye, s.fisheye_from_world(left), RenderOptions());
      benchmark::DoNotOptimize(r.alpha.data);
    }
  }
}
BENCHMARK(BM_RenderFrame10Views)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_BuildFisheyeRayTable(benchmark::State& state) {
  const Scene& s = scene();
  for (auto _ : state) {
    RayTable t(s.fisheye, 1);
    benchmark::DoNotOptimize(&t);
  }
}
BENCHMARK(BM_BuildFisheyeRayTable)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(2);

}  // namespace
}  // namespace egocap::tracker

BENCHMARK_MAIN();
