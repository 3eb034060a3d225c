// Rendering cost of the software studio at full resolution (1280×1024):
// one fisheye view (body + green studio + noise, the truth masks included)
// and one static view (studio + rig board + body + blur/noise), and a full
// 10-view frame (8 static + 2 fisheye). Target: a 10-view frame ≤ 1 s on 2 cores.
// CPU: Google Benchmark's CPU column counts only the main thread; the
// counter `cpu_ms` is the whole process's CPU time (getrusage, all threads)
// per iteration, the figure that tells what 2 cores can do (wall ≥ cpu_ms / 2).
// Each benchmark renders once before timing (ray tables, caches).
//   build-*/bench/bench_synth --benchmark_min_time=2 --benchmark_repetitions=3
#include <sys/resource.h>

#include <benchmark/benchmark.h>

#include "synth/motion.h"
#include "synth/session_synth.h"
#include "synth/studio.h"
#include "synth/views.h"

namespace {

using namespace egocap;
using namespace egocap::synth;

double process_cpu_ms() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return 1e3 * (static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec)) +
         1e-3 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
}

/// Process CPU ms per iteration between construction and finish().
struct CpuCounter {
  benchmark::State& state;
  double start = process_cpu_ms();
  void finish() {
    state.counters["cpu_ms"] = (process_cpu_ms() - start) / static_cast<double>(state.iterations());
  }
};

struct Scene {
  std::vector<CameraCalibration> statics;
  std::vector<cv::Mat> backgrounds;
  HeadRig rig;
  capture::Board board = capture::Board::from_spec(rig_board_spec("aprilgrid"));
  tracker::BodyModel body = subject_body(1, 0);
  tracker::PosedBody posed;
  Rigid3 world_from_rig, world_from_board;

  Scene() {
    statics = make_static_cameras(StaticCameraOptions{}, 1);
    for (const auto& c : statics) backgrounds.push_back(static_background(c.model, *c.cam_from_world));
    HeadRigOptions o;
    o.board_min_m = board.min_xy_m();
    o.board_max_m = board.max_xy_m();
    rig = make_head_rig(o, 1);
    const MotionSample s = make_builtin_motion("gesture", body)(1.3);
    posed = body.forward(s.world_from_head, s.pose);
    world_from_rig = s.world_from_head * rig.head_from_rig;
    world_from_board = world_from_rig * rig.rig_from_board;
  }
  static Scene& get() {
    static Scene s;
    return s;
  }
};

void BM_FisheyeView1280(benchmark::State& state) {
  Scene& sc = Scene::get();
  ViewOptions vo;
  const Rigid3 cam_from_world = (sc.world_from_rig * sc.rig.rig_from_fisheye[0]).inverse();
  uint64_t seed = 0;
  render_fisheye_view(sc.posed, sc.rig.fisheyes[0].model, cam_from_world, vo, seed);
  CpuCounter cpu{state};
  for (auto _ : state) {
    auto f = render_fisheye_view(sc.posed, sc.rig.fisheyes[0].model, cam_from_world, vo, ++seed);
    benchmark::DoNotOptimize(f.image_bgr8.data);
  }
  cpu.finish();
}
BENCHMARK(BM_FisheyeView1280)->Unit(benchmark::kMillisecond)->UseRealTime();

// The same view with synth's surface body (synth/surface_body.h, --body surface).
void BM_SurfaceFisheyeView1280(benchmark::State& state) {
  Scene& sc = Scene::get();
  ViewOptions vo;
  const Rigid3 cam_from_world = (sc.world_from_rig * sc.rig.rig_from_fisheye[0]).inverse();
  const SurfaceBody surface = surface_subject_body(1, 0, sc.body);
  const PosedSurfaceBody posed = surface.pose(sc.posed.world_from_joint);
  uint64_t seed = 0;
  render_surface_fisheye_view(posed, sc.rig.fisheyes[0].model, cam_from_world, vo, seed);
  CpuCounter cpu{state};
  for (auto _ : state) {
    auto f = render_surface_fisheye_view(posed, sc.rig.fisheyes[0].model, cam_from_world, vo, ++seed);
    benchmark::DoNotOptimize(f.image_bgr8.data);
  }
  cpu.finish();
}
BENCHMARK(BM_SurfaceFisheyeView1280)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_StaticView1280(benchmark::State& state) {
  Scene& sc = Scene::get();
  ViewOptions vo;
  uint64_t seed = 0;
  size_t c = 0;
  for (size_t k = 0; k < sc.statics.size(); ++k)
    render_static_view(sc.posed, sc.board, sc.world_from_board, sc.statics[k].model, *sc.statics[k].cam_from_world,
                       sc.backgrounds[k], vo, seed);
  CpuCounter cpu{state};
  for (auto _ : state) {
    c = (c + 1) % sc.statics.size();
    auto f = render_static_view(sc.posed, sc.board, sc.world_from_board, sc.statics[c].model,
                                *sc.statics[c].cam_from_world, sc.backgrounds[c], vo, ++seed);
    benchmark::DoNotOptimize(f.image_bgr8.data);
  }
  cpu.finish();
}
BENCHMARK(BM_StaticView1280)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_FullFrame10Views1280(benchmark::State& state) {
  Scene& sc = Scene::get();
  ViewOptions vo;
  uint64_t seed = 0;
  const auto frame = [&] {
    for (size_t c = 0; c < sc.statics.size(); ++c) {
      auto f = render_static_view(sc.posed, sc.board, sc.world_from_board, sc.statics[c].model,
                                  *sc.statics[c].cam_from_world, sc.backgrounds[c], vo, ++seed);
      benchmark::DoNotOptimize(f.image_bgr8.data);
    }
    for (int k = 0; k < 2; ++k) {
      auto f = render_fisheye_view(sc.posed, sc.rig.fisheyes[k].model,
                                   (sc.world_from_rig * sc.rig.rig_from_fisheye[k]).inverse(), vo, ++seed);
      benchmark::DoNotOptimize(f.image_bgr8.data);
    }
  };
  frame();
  CpuCounter cpu{state};
  for (auto _ : state) frame();
  cpu.finish();
}
BENCHMARK(BM_FullFrame10Views1280)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
