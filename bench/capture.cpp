// Capture benchmark: one 8-view frame at 1280x1024 (the paper's studio size),
// detection (8 images, 2 threads as RigTracker does) and the pose solve
// (PnP init + Ceres + covariance) measured separately.
//   build-*/bench/bench_capture --benchmark_min_time=2
#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include "capture/rig_pose.h"
#include "capture/track.h"
#include "tests/capture/render_util.h"

using namespace egocap;

namespace {

struct Frame {
  Board board;
  std::vector<StaticView> views;
  std::vector<cv::Mat> images;
};

Frame make_frame(BoardType type) {
  BoardSpec s;
  if (type == BoardType::aprilgrid) {
    s.rows = 4, s.cols = 6, s.tag_size_m = 0.06, s.tag_spacing_m = 0.018;
  } else {
    s.type = BoardType::checkerboard, s.inner_cols = 9, s.inner_rows = 6, s.square_size_m = 0.05;
  }
  Frame f{Board::from_spec(s), {}, {}};
  const Rigid3 world_from_board =
      test::board_pose_facing(f.board, Vec3(0.05, 0.0, 1.7), Vec3(0.6, 0.2, 0.8), 0.2);
  for (int i = 0; i < 8; ++i) {
    const double az = 2 * kPi * i / 8;
    PinholeCamera c;
    c.width = 1280, c.height = 1024, c.fx = c.fy = 1400, c.cx = 639.5, c.cy = 511.5;
    const Vec3 eye(3.0 * std::cos(az), 3.0 * std::sin(az), 2.4);
    f.views.push_back({fmt::format("cam{:02d}", i), c, look_at(eye, Vec3(0, 0, 1.5), Vec3::UnitZ())});
    f.images.push_back(test::render_board(f.board, c, f.views.back().cam_from_world * world_from_board, 2, 2.0, i));
  }
  return f;
}

void BM_Detect8Views(benchmark::State& state) {
  const Frame f = make_frame(state.range(0) == 0 ? BoardType::aprilgrid : BoardType::checkerboard);
  std::vector<BoardDetector> det;
  for (int i = 0; i < 8; ++i) det.emplace_back(f.board);
  int views_seeing = 0;
  for (auto _ : state) {
    const auto obs = detect_parallel(det, f.images, 2);
    views_seeing = 0;
    for (const auto& o : obs) views_seeing += o.corners.empty() ? 0 : 1;
    benchmark::DoNotOptimize(obs);
  }
  state.counters["views_with_board"] = views_seeing;
  state.SetLabel(state.range(0) == 0 ? "aprilgrid 4x6" : "checkerboard 9x6");
}

void BM_Solve(benchmark::State& state) {
  const Frame f = make_frame(state.range(0) == 0 ? BoardType::aprilgrid : BoardType::checkerboard);
  std::vector<BoardDetector> det;
  for (int i = 0; i < 8; ++i) det.emplace_back(f.board);
  auto obs = detect_parallel(det, f.images, 2);
  std::erase_if(obs, [](const ViewObservations& o) { return o.corners.empty(); });
  int corners = 0;
  for (auto _ : state) {
    const FramePose p = solve_board_pose(f.board, f.views, obs, Rigid3::identity());
    corners = p.num_corners;
    benchmark::DoNotOptimize(p);
  }
  state.counters["corners"] = corners;
  state.counters["views"] = static_cast<double>(obs.size());
  state.SetLabel(state.range(0) == 0 ? "aprilgrid 4x6" : "checkerboard 9x6");
}

}  // namespace

BENCHMARK(BM_Detect8Views)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Solve)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_MAIN();
