// Capture benchmark: one 8-view frame at 1280x1024 (the paper's studio size),
// detection (8 images, 2 threads as RigTracker does) and the pose solve
// (PnP init + Ceres + covariance) measured separately.
// Detection variants side by side (same frame, same run):
//   full      every view searched in the whole image (the first frame, or lost);
//   roi       each view searched only around the board's predicted position
//             (predict_board_roi from the previous frame's pose, here the true
//             pose moved by 2 cm and 1 degree, as between two 30 Hz frames);
//             views that see the board's back are skipped;
//   roi_dec3  roi with AprilTag quad_decimate = 3.
// BM_TrackCheckerboardFrame: the checkerboard frame step (ROI detection +
// solve) without and with the prediction-guided corners, side by side.
//   build-*/bench/bench_capture --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include "capture/rig_pose.h"
#include "capture/track.h"
#include "testing/pinhole_board_render.h"

using namespace egocap;
using namespace egocap::capture;

namespace {

struct Frame {
  Board board;
  std::vector<StaticView> views;
  std::vector<cv::Mat> images;
  Rigid3 world_from_board;
};

// Eight 1280x1024 pinhole cameras on a ring of `radius_m` at 2.4 m height,
// looking at (0, 0, 1.5), around a board at (0.05, 0, 1.7) facing `facing`.
Frame ring_frame(Board board, const Vec3& facing, double radius_m, double focal_px) {
  Frame f{std::move(board), {}, {}, {}};
  f.world_from_board = test::board_pose_facing(f.board, Vec3(0.05, 0.0, 1.7), facing, 0.2);
  for (int i = 0; i < 8; ++i) {
    const double az = 2 * kPi * i / 8;
    PinholeCamera c;
    c.width = 1280, c.height = 1024, c.fx = c.fy = focal_px, c.cx = 639.5, c.cy = 511.5;
    const Vec3 eye(radius_m * std::cos(az), radius_m * std::sin(az), 2.4);
    f.views.push_back({fmt::format("cam{:02d}", i), c, look_at(eye, Vec3(0, 0, 1.5), Vec3::UnitZ())});
    f.images.push_back(test::render_board(f.board, c, f.views.back().cam_from_world * f.world_from_board, 2, 2.0, i));
  }
  return f;
}

Frame make_frame(BoardType type) {
  BoardSpec s;
  if (type == BoardType::aprilgrid) {
    // synth's rig board (synth/session_synth.cpp rig_board_spec)
    s.rows = 2, s.cols = 3, s.tag_size_m = 0.14, s.tag_spacing_m = 0.035, s.margin_m = 0.03;
  } else {
    s.type = BoardType::checkerboard, s.inner_cols = 9, s.inner_rows = 6, s.square_size_m = 0.05;
  }
  return ring_frame(Board::from_spec(s), Vec3(0.6, 0.2, 0.8), 3.0, 1400);
}

// range(0): 0 aprilgrid / 1 checkerboard; range(1): 0 full, 1 roi, 2 roi + quad_decimate 3,
// 3 roi without the tag model fit (AprilTag + edge refinement only).
void BM_Detect8Views(benchmark::State& state) {
  const Frame f = make_frame(state.range(0) == 0 ? BoardType::aprilgrid : BoardType::checkerboard);
  DetectorOptions opt;
  if (state.range(1) == 2) opt.quad_decimate = opt.roi_quad_decimate = 3.0f;
  if (state.range(1) == 3) opt.refine_tag_model = false;
  std::vector<BoardDetector> det;
  for (int i = 0; i < 8; ++i) det.emplace_back(f.board, opt);
  // Previous frame's pose: 2 cm and 1 degree away from this frame's.
  const Rigid3 previous = Rigid3::from_rotation_vector(Vec3(0, 0, deg_to_rad(1.0)), Vec3(0.02, 0.0, 0.0)) *
                          f.world_from_board;
  std::vector<cv::Rect> rois;
  for (const auto& v : f.views) rois.push_back(predict_board_roi(f.board, v, previous, 0.5, 24));
  const std::vector<cv::Rect>* use_rois = state.range(1) == 0 ? nullptr : &rois;
  int views_seeing = 0;
  for (auto _ : state) {
    const auto obs = detect_parallel(det, f.images, 2, use_rois);
    views_seeing = 0;
    for (const auto& o : obs) views_seeing += o.corners.empty() ? 0 : 1;
    benchmark::DoNotOptimize(obs);
  }
  state.counters["views_with_board"] = views_seeing;
  state.SetLabel(fmt::format("{} {}", state.range(0) == 0 ? "aprilgrid 2x3" : "checkerboard 9x6",
                             state.range(1) == 0   ? "full"
                             : state.range(1) == 1 ? "roi"
                             : state.range(1) == 2 ? "roi_dec3"
                                                   : "roi_no_model_fit"));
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
  state.SetLabel(state.range(0) == 0 ? "aprilgrid 2x3" : "checkerboard 9x6");
}

// The checkerboard tracking step per frame with synth's 5 x 4 rig board (70 mm
// squares): ROI detection (SB) in 8 views + solve, then (range(0) = 1) the
// prediction-guided corners in the views SB missed and the second solve
// (solve_with_guided_corners, what RigTracker::track runs); range(0) = 0 is
// the old behaviour (TrackOptions::guided_corners off). The board is turned
// so that several views see it at 40-70 degrees, where SB misses it.
void BM_TrackCheckerboardFrame(benchmark::State& state) {
  BoardSpec s;
  s.type = BoardType::checkerboard, s.inner_cols = 5, s.inner_rows = 4, s.square_size_m = 0.07, s.margin_m = 0.03;
  const Frame f = ring_frame(Board::from_spec(s), Vec3(0.6, 0.2, 0.3), 4.0, 1035);
  std::vector<BoardDetector> det;
  for (int i = 0; i < 8; ++i) det.emplace_back(f.board);
  const Rigid3 previous = Rigid3::from_rotation_vector(Vec3(0, 0, deg_to_rad(1.0)), Vec3(0.02, 0.0, 0.0)) *
                          f.world_from_board;
  std::vector<cv::Rect> rois;
  for (const auto& v : f.views) rois.push_back(predict_board_roi(f.board, v, previous, 0.5, 24));
  TrackOptions opt;
  opt.guided_corners = state.range(0) == 1;
  int views = 0, sb_views = 0;
  for (auto _ : state) {
    auto obs = detect_parallel(det, f.images, 2, &rois);
    std::erase_if(obs, [](const ViewObservations& o) { return o.corners.empty(); });
    FramePose p = solve_board_pose(f.board, f.views, obs, Rigid3::identity());
    sb_views = p.num_views;
    if (opt.guided_corners && p.status != storage::RigPoseStatus::kMissing)
      p = solve_with_guided_corners(f.board, f.views, f.images, obs, p, p.world_from_board, Rigid3::identity(), opt,
                                    nullptr, nullptr);
    views = p.num_views;
    benchmark::DoNotOptimize(p);
  }
  state.counters["views_sb"] = sb_views;
  state.counters["views_used"] = views;
  state.SetLabel(opt.guided_corners ? "checkerboard 5x4, guided corners" : "checkerboard 5x4, SB only (old)");
}

}  // namespace

BENCHMARK(BM_TrackCheckerboardFrame)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Detect8Views)
    ->Args({0, 0})->Args({0, 1})->Args({0, 2})->Args({0, 3})->Args({1, 0})->Args({1, 1})
    ->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Solve)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_MAIN();
