// Prediction-guided checkerboard corners (capture/track.h
// solve_with_guided_corners): the tracker's multi-view gain on synth's
// checkerboard studio session (fixture walk-checkerboard-s2) against truth.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "capture/session.h"
#include "capture/track.h"
#include "core/camera_io.h"
#include "core/json_io.h"
#include "tests/capture/synth_util.h"

using namespace egocap;
using namespace egocap::capture;
namespace fs = std::filesystem;

// synth's checkerboard studio, seed 2 (3 frames): SB alone finds the whole
// board in one view on frames 1 and 2 (single-view, weak); with the guided
// corners every frame is solved from several views, the guided views'
// corners lie at the true positions, no corner hidden by the body or outside
// the image is used, and the rig pose is no worse than the whole-board views alone.
TEST(GuidedCorners, SynthCheckerboardSeed2MultiViewAgainstTruth) {
  const fs::path root = test::walk_session("checkerboard", 2);
  const Session s = read_session(root);
  const nlohmann::json truth = read_json_file(root / "truth/walk/rig_poses.json");
  const nlohmann::json corners = read_json_file(root / "truth/walk/board_corners.json");
  int multi[2] = {0, 0};
  double worst_mm[2] = {0, 0};
  for (int guided = 0; guided <= 1; ++guided) {
    TrackOptions opt;
    opt.guided_corners = guided == 1;
    RigTracker tracker(s, "walk", opt);
    for (int i = 0; i < tracker.num_frames(); ++i) {
      const TrackedFrame t = tracker.track(i);
      const Rigid3 tr = rigid_from_json(truth["frames"][static_cast<size_t>(i)]["world_from_rig"], "truth");
      const double te = 1e3 * translation_distance_m(t.pose.world_from_rig, tr);
      const double re = rad_to_deg(rotation_distance_rad(t.pose.world_from_rig, tr));
      multi[guided] += t.pose.status == storage::RigPoseStatus::kOk;
      worst_mm[guided] = std::max(worst_mm[guided], te);
      std::printf("guided %d frame %d: %s, %d views (%zu guided), %d corners, error %.3f mm %.4f deg\n", guided, i,
                  to_string(t.pose.status).c_str(), t.pose.num_views, t.guided_views.size(), t.pose.num_corners, te, re);
      if (!guided) {
        EXPECT_TRUE(t.guided_views.empty());
        continue;
      }
      for (const auto& o : t.observations) {
        const std::string& cam = tracker.views()[static_cast<size_t>(o.view)].name;
        if (std::find(t.guided_views.begin(), t.guided_views.end(), cam) == t.guided_views.end()) continue;
        std::map<int, std::pair<Vec2, int>> tc;
        for (const auto& c : corners["frames"][static_cast<size_t>(i)]["static_views"][cam])
          tc[c[0].get<int>()] = {Vec2(c[1].get<double>(), c[2].get<double>()), c[3].get<int>()};
        double s2 = 0, mx = 0;
        for (const auto& c : o.corners) {
          EXPECT_EQ(tc.at(c.corner_id).second, 2) << cam << " frame " << i << " corner " << c.corner_id << " is not visible";
          const double e = (c.uv_px - tc.at(c.corner_id).first).norm();
          s2 += e * e, mx = std::max(mx, e);
        }
        const double rms = std::sqrt(s2 / static_cast<double>(o.corners.size()));
        std::printf("   guided %s: %zu corners, error vs truth RMS %.3f px, max %.3f px\n", cam.c_str(), o.corners.size(), rms,
                    mx);
        // Measured 0.04-0.18 px RMS (40-60 degree views with 4-8 px grid-line
        // spacing are the worst); SB + cornerSubPix views are held to 0.3 px in SynthE2E.
        EXPECT_LT(rms, 0.3) << cam << " frame " << i;
        EXPECT_LT(mx, 0.8) << cam << " frame " << i;
      }
    }
  }
  std::printf("seed 2: multi-view frames %d of 3 without guided corners, %d of 3 with; worst error %.3f -> %.3f mm\n",
              multi[0], multi[1], worst_mm[0], worst_mm[1]);
  EXPECT_EQ(multi[1], 3);
  EXPECT_GT(multi[1], multi[0]);
  // Measured 2.03 mm (single view) -> 0.40 mm; the target was 1 mm
  // per frame, the bound is 1.5x the measured worst.
  EXPECT_LT(worst_mm[1], 0.6);
}
