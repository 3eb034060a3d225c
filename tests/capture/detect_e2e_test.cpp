// Detection on synth's studio views against truth/walk/board_corners.json
// (fixture walk-aprilgrid-s1, tests/CMakeLists.txt).
#include <filesystem>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "capture/detect.h"
#include "core/image_io.h"
#include "tests/capture/fisheye_synth_util.h"
#include "tests/capture/synth_util.h"

using namespace egocap;
using namespace egocap::capture;
namespace fs = std::filesystem;

// AprilTag corners on synth's studio views (the rig board's 140 mm tags, ~35 px
// and slanted in the static cameras) against truth/walk/board_corners.json, as
// tracking detects them (inside a window around the board): AprilTag 3 alone,
// with the edge refinement, and with the model fit on top (the default).
// Same session as SynthE2E (fixture walk-aprilgrid-s1).
TEST(Detect, AprilGridCornersOnSynthStudioViews) {
  const fs::path root = test::walk_session("aprilgrid", 1);
  ASSERT_TRUE(fs::exists(root / "session.json"));
  const Board board = Board::load(root / "boards/rig_board.json");
  DetectorOptions raw_opt;
  raw_opt.refine_tag_edges = false;
  raw_opt.refine_tag_model = false;
  DetectorOptions edge_opt = raw_opt;
  edge_opt.refine_tag_edges = true;
  const DetectorOptions model_opt;  // defaults: edges, then the model fit
  BoardDetector raw(board, raw_opt), edges(board, edge_opt), model(board, model_opt);
  std::vector<double> e_raw, e_edge, e_model;
  for (int c = 0; c < 8; ++c) {
    const std::string cam = fmt::format("cam{:02d}", c);
    const auto truth = test::truth_board_corners(root, "walk", "static_views", cam);
    for (size_t f = 0; f < truth.size(); ++f) {
      if (truth[f].size() < 4) continue;
      const cv::Mat img = read_image(root / fmt::format("sequences/walk/static/{}/{:06d}.png", cam, f));
      double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
      for (const auto& [id, uv] : truth[f])
        x0 = std::min(x0, uv.x()), y0 = std::min(y0, uv.y()), x1 = std::max(x1, uv.x()), y1 = std::max(y1, uv.y());
      const cv::Rect roi(static_cast<int>(x0) - 40, static_cast<int>(y0) - 40, static_cast<int>(x1 - x0) + 80,
                         static_cast<int>(y1 - y0) + 80);
      for (auto* errs : {&e_raw, &e_edge, &e_model}) {
        BoardDetector& det = errs == &e_raw ? raw : errs == &e_edge ? edges : model;
        for (const CornerObservation& o : det.detect(img, roi).corners) {
          const auto it = truth[f].find(o.corner_id);
          ASSERT_NE(it, truth[f].end()) << cam << " frame " << f << " corner " << o.corner_id;
          errs->push_back((o.uv_px - it->second).norm());
        }
      }
    }
  }
  const auto a = test::percentiles(e_raw), b = test::percentiles(e_edge), m = test::percentiles(e_model);
  std::printf("rig board in the studio views: AprilTag median %.3f p95 %.3f max %.3f px (%zu corners); edge-refined "
              "median %.3f p95 %.3f max %.3f px (%zu); model fit median %.3f p95 %.3f max %.3f px (%zu)\n",
              a.median, a.p95, a.max, a.count, b.median, b.p95, b.max, b.count, m.median, m.p95, m.max, m.count);
  EXPECT_EQ(b.count, a.count);  // refinement never drops a corner
  EXPECT_EQ(m.count, a.count);
  EXPECT_GT(m.count, 100u);
  // Measured (seed 1, 244 corners): AprilTag median 0.181 p95 0.713 px,
  // edge-refined 0.179 / 0.573 px, model fit 0.081 / 0.220 px (max 0.327).
  // Bounds ~1.5x the model fit's figures; the edge refinement alone fails them.
  EXPECT_LT(m.median, 0.12);
  EXPECT_LT(m.p95, 0.35);
  EXPECT_LT(m.median, b.median);
}
