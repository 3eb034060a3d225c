// synth's static views at the studio's 1280x1024, all eight cameras: the
// board corners of truth land on the rendered corners. A few seconds here but
// ~30 s under ASan+UBSan, so it is e2e tier (the renderer's own tests stay in
// the unit tier, tests/tracker/render_test.cpp).
#include <algorithm>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "capture/board.h"
#include "synth/session_synth.h"
#include "synth/studio.h"
#include "synth/views.h"

namespace egocap::synth {
namespace {

// Board corners from truth land on the rendered corners: a checkerboard on the
// rig seen by a 1280×1024 static camera, corners refined with cornerSubPix
// around the truth projection.
TEST(StaticView, BoardCornersInTruthLandOnTheImage) {
  StaticCameraOptions sco;
  const auto cams = make_static_cameras(sco, 21);
  const capture::Board board = capture::Board::from_spec(rig_board_spec("checkerboard"));
  HeadRigOptions hro;
  hro.board_min_m = board.min_xy_m();
  hro.board_max_m = board.max_xy_m();
  const HeadRig rig = make_head_rig(hro, 21);
  const tracker::BodyModel body = subject_body(21, 0);
  const Motion motion = make_builtin_motion("walk", body);
  const MotionSample ms = motion(0.0);
  const auto posed = body.forward(ms.world_from_head, ms.pose);
  const Rigid3 world_from_board = ms.world_from_head * rig.head_from_rig * rig.rig_from_board;
  ViewOptions vo;
  vo.noise_sigma = 2.0;
  int tested = 0;
  double worst = 0, sum = 0;
  for (const auto& c : cams) {
    const cv::Mat bg = static_background(c.model, *c.cam_from_world);
    const StaticFrame f = render_static_view(posed, board, world_from_board, c.model, *c.cam_from_world, bg, vo, 5);
    cv::Mat grey;
    cv::cvtColor(f.image_bgr8, grey, cv::COLOR_BGR2GRAY);
    // Only views that see the board well enough to have distinct squares.
    std::vector<cv::Point2f> pts;
    std::vector<Vec2> truth;
    for (const CornerView& cv_ : f.corners)
      if (cv_.visibility == 2) {
        pts.emplace_back(static_cast<float>(cv_.uv.x() + 0.6), static_cast<float>(cv_.uv.y() - 0.6));
        truth.push_back(cv_.uv);
      }
    if (pts.size() < board.corner_ids().size()) continue;
    // Skip grazing views: cornerSubPix's 7×7 window (half-size 3) must stay
    // inside the four squares around a corner, so the closest two corners
    // (the most foreshortened square side) must be ≥ 12 px apart; on steeper
    // views the window straddles a neighbouring edge and the saddle is biased
    // (measured: 0.5 px at 10.7 px sides).
    double min_side = 1e9;
    for (size_t i = 0; i < truth.size(); ++i)
      for (size_t j = i + 1; j < truth.size(); ++j) min_side = std::min(min_side, (truth[i] - truth[j]).norm());
    if (min_side < 12.0) continue;
    cv::cornerSubPix(grey, pts, cv::Size(3, 3), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-3));
    for (size_t i = 0; i < pts.size(); ++i) {
      const double e = (Vec2(pts[i].x, pts[i].y) - truth[i]).norm();
      worst = std::max(worst, e);
      sum += e;
      ++tested;
    }
  }
  ASSERT_GE(tested, static_cast<int>(board.corner_ids().size())) << "no static camera saw the whole board well";
  // Supersampled (4×4) edges + blur σ 0.6 + noise σ 2: cornerSubPix's saddle
  // estimate is unbiased; mean 0.1 px, any corner within 0.35 px.
  EXPECT_LT(sum / tested, 0.1);
  EXPECT_LT(worst, 0.35);
}

}  // namespace
}  // namespace egocap::synth
