// Issue 5's "Must show" on synth's own fisheye_calibration sequence with
// controlled corner noise: `egocap synth` stages the calibration board in front
// of each rig fisheye (synth/session_synth.cpp) and writes the corners projected
// through the true lens (truth/fisheye_calibration/board_corners.json); here
// they get Gaussian noise σ = 0.2 px per axis, are calibrated, and the recovered
// model is compared with truth/studio.json's model on a dense grid of rays over
// the observed field of view (tests/capture/ocam_test_lens.h aligned_difference).
// The image path (rendered images, detection) is fisheye_synth_images_test.cpp.

#include <filesystem>
#include <random>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "capture/board.h"
#include "capture/ocam_calibration.h"
#include "tests/capture/fisheye_synth_util.h"
#include "tests/capture/ocam_test_lens.h"

namespace egocap::capture {
namespace {
namespace fs = std::filesystem;

// 40 frames: the rig placed for each of the 2 lenses in turn (20 staged views
// per lens, plus the views the other lens gets of the same board). Rendered at
// 640×512: the truth corners are the true model's projections, and with σ fixed
// in pixels the model error in pixels does not depend on the image scale (the
// lens scales with the image), so the half-size render measures the studio's
// 1280×1024 design at a quarter of the render time.
constexpr int kCalibFrames = test::kFisheyeFixtureFrames;
constexpr const char* kResolution = "640x512";

TEST(FisheyeSynthCalibration, TrueCornersWithNoiseRecoverTheStudioLens) {
  for (uint64_t seed : {1u, 2u, 3u}) {
    const fs::path root = test::fisheye_synth_session(seed, kResolution);
    ASSERT_TRUE(fs::exists(root / "session.json")) << root;
    const Board board = Board::load(root / "boards/calib_board.json");
    std::map<int, Vec3> points;
    for (size_t i = 0; i < board.corner_ids().size(); ++i) points[board.corner_ids()[i]] = board.corner_points()[i];
    // One lens per seed (alternating, chosen before measuring) to keep the test
    // time down; all six measured (seeds 1-3, both lenses): model max 0.041-0.063 px
    // over the 92° observed, RMS per axis 0.198 px.
    for (const std::string cam : {seed % 2 ? "fisheye_left" : "fisheye_right"}) {
      SCOPED_TRACE(fmt::format("seed {} {}", seed, cam));
      const OCamCamera truth = test::truth_fisheye_model(root, cam);
      const auto views = test::truth_board_corners(root, "fisheye_calibration", "fisheye_views", cam);
      ASSERT_EQ(views.size(), static_cast<size_t>(kCalibFrames));
      std::mt19937 rng(static_cast<unsigned>(100 + seed));
      std::normal_distribution<double> noise(0.0, 0.2);
      std::vector<BoardObservation> obs;
      for (size_t f = 0; f < views.size(); ++f) {
        if (views[f].size() < 20) continue;  // a board barely in view: a detector would not report it either
        BoardObservation o;
        o.image_name = fmt::format("{:06d}", f);
        for (const auto& [id, uv] : views[f]) {
          // Corners up to 92° off axis, as ocam_test_lens.h make_views keeps: the
          // lens images up to ~105°, but beyond 90° the board is seen edge-on and
          // the detector finds no tags there (fisheye_synth_images_test: observed
          // field of view ≤ 92°); with them the model's error grows at 95-105°.
          const auto ray = truth.unproject(uv);
          if (!ray || std::atan2(std::hypot(ray->x(), ray->y()), ray->z()) > deg_to_rad(92.0)) continue;
          o.corners_px.push_back(uv + Vec2(noise(rng), noise(rng)));
          o.points_in_board.push_back(points.at(id));
        }
        obs.push_back(std::move(o));
      }
      // The staged views plus most of the other lens's views show the board.
      EXPECT_GE(obs.size(), 25u);
      OCamCalibrationOptions opt;
      opt.num_threads = 2;
      const OCamCalibrationResult res = calibrate_ocam(obs, truth.width, truth.height, opt);
      // σ = 0.2 px per axis: a converged fit leaves ≈ σ·sqrt(1 − params/obs) ≈ 0.2 px per
      // axis; the 0.25 px is that per-axis RMS (ocam_calibration_test.cpp).
      EXPECT_LE(res.rms_per_axis_px, 0.25) << res.brief();
      EXPECT_GT(res.observed_max_angle_rad, deg_to_rad(85.0));  // the staging reaches the rim
      // The bound on the model over the observed field of view, dense
      // 0.5° ray grid, after the unobservable frame rotation (ocam_test_lens.h).
      const double diff = test::aligned_difference(truth, res.camera, res.observed_max_angle_rad);
      EXPECT_LE(diff, 0.1) << res.brief();
      std::printf("seed %d %s: %zu views, %s; model vs truth max %.4f px over %.1f deg\n", static_cast<int>(seed),
                  cam.c_str(), obs.size(), res.brief().c_str(), diff, rad_to_deg(res.observed_max_angle_rad));
    }
  }
}

}  // namespace
}  // namespace egocap::capture
