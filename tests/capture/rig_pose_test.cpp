// Rig-board pose from several rendered static views, against the true pose.
#include <random>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>

#include "capture/rig_pose.h"
#include "testing/pinhole_board_render.h"

using namespace egocap;
using namespace egocap::capture;

namespace {

struct Studio {
  Board board;
  std::vector<StaticView> views;
};

Studio make_studio(const Board& board, int n_cams, int width = 800, int height = 600) {
  Studio s{board, {}};
  for (int i = 0; i < n_cams; ++i) {
    const double az = 2 * kPi * i / n_cams;
    PinholeCamera c;
    c.width = width, c.height = height, c.fx = c.fy = 1100, c.cx = width / 2.0 - 0.5, c.cy = height / 2.0 - 0.5;
    const Vec3 eye(2.5 * std::cos(az), 2.5 * std::sin(az), 2.2 + 0.3 * (i % 2));
    s.views.push_back({fmt::format("cam{:02d}", i), c, look_at(eye, Vec3(0, 0, 1.6), Vec3::UnitZ())});
  }
  return s;
}

Board rig_board() {
  BoardSpec s;
  s.rows = 3, s.cols = 4, s.tag_size_m = 0.08, s.tag_spacing_m = 0.024;
  return Board::from_spec(s);
}

std::vector<ViewObservations> observe(Studio& st, const Rigid3& world_from_board, uint64_t seed) {
  BoardDetector det(st.board);
  std::vector<ViewObservations> obs;
  for (size_t v = 0; v < st.views.size(); ++v) {
    const auto& view = st.views[v];
    const cv::Mat img = test::render_board(st.board, view.camera, view.cam_from_world * world_from_board, 3, 2.0,
                                           seed * 100 + v);
    ViewObservations o;
    o.view = static_cast<int>(v);
    o.corners = det.detect(img).corners;
    if (!o.corners.empty()) obs.push_back(o);
  }
  return obs;
}

}  // namespace

TEST(RigPose, TemplatedProjectionMatchesCore) {
  PinholeCamera c;
  c.width = 800, c.height = 600, c.fx = 900, c.fy = 905, c.cx = 401, c.cy = 299;
  c.distortion = {-0.2, 0.05, 0.001, -0.002, 0.01, 0.02, 0.003, 0.001};
  for (const Vec3& p : {Vec3(0.1, -0.2, 1.5), Vec3(-0.4, 0.3, 1.0), Vec3(0, 0, 2)}) {
    double pc[3] = {p.x(), p.y(), p.z()}, uv[2];
    ASSERT_TRUE(project_pinhole(c, pc, uv));
    const auto ref = c.project(p);
    ASSERT_TRUE(ref);
    EXPECT_NEAR(uv[0], ref->x(), 1e-9);
    EXPECT_NEAR(uv[1], ref->y(), 1e-9);
  }
}

TEST(RigPose, MultiViewAccuracyOutliersSingleViewAndMissing) {
  Studio st = make_studio(rig_board(), 8);
  const Rigid3 board_from_rig = Rigid3::from_rotation_vector(Vec3(0.1, 0, 0), Vec3(0.2, 0.1, -0.05));
  std::vector<double> terr, rerr;
  for (int k = 0; k < 3; ++k) {
    const Rigid3 truth = test::board_pose_facing(st.board, Vec3(0.1 * k, -0.05 * k, 1.7),
                                                 Vec3(std::cos(0.7 * k), std::sin(0.7 * k), 0.6), 0.3 * k);
    const auto obs = observe(st, truth, k + 1);
    const FramePose f = solve_board_pose(st.board, st.views, obs, board_from_rig);
    ASSERT_EQ(f.status, storage::RigPoseStatus::kOk);
    EXPECT_GE(f.num_views, 2);
    const double te = translation_distance_m(f.world_from_board, truth);
    const double re = rotation_distance_rad(f.world_from_board, truth);
    std::printf("pose %d: %d views, %d corners, RMS %.3f px, error %.3f mm %.4f deg, sigma %.3f mm %.4f deg\n", k,
                f.num_views, f.num_corners, f.rms_px, te * 1e3, rad_to_deg(re), f.sigma_translation_m * 1e3,
                rad_to_deg(f.sigma_rotation_rad));
    // Paper-level target for the rig trajectory: 1 mm / 0.05 deg.
    EXPECT_LT(te, 1e-3);
    EXPECT_LT(rad_to_deg(re), 0.05);
    EXPECT_GT(f.sigma_translation_m, 0);
    EXPECT_LT(f.sigma_translation_m, 2e-3);
    EXPECT_LT(translation_distance_m(f.world_from_rig, truth * board_from_rig), 1e-3);

    if (k == 0) {
      // A view with wrong extrinsics (camera moved 3 cm after calibration) is rejected.
      Studio bad = st;
      const int moved = obs[0].view;
      bad.views[static_cast<size_t>(moved)].cam_from_world =
          Rigid3::from_rotation_vector(Vec3::Zero(), Vec3(0.03, 0, 0)) * bad.views[static_cast<size_t>(moved)].cam_from_world;
      const FramePose g = solve_board_pose(bad.board, bad.views, obs, board_from_rig);
      ASSERT_EQ(g.views_rejected.size(), 1u);
      EXPECT_EQ(g.views_rejected[0], bad.views[static_cast<size_t>(moved)].name);
      EXPECT_LT(translation_distance_m(g.world_from_board, truth), 1.5e-3);
      // One view only: weak but flagged.
      const FramePose one = solve_board_pose(st.board, st.views, {obs[0]}, board_from_rig);
      EXPECT_EQ(one.status, storage::RigPoseStatus::kSingleView);
      EXPECT_EQ(one.num_views, 1);
      EXPECT_LT(translation_distance_m(one.world_from_board, truth), 0.02);  // depth from one view: cm level
      EXPECT_GT(one.sigma_translation_m, f.sigma_translation_m);
      // No view: missing.
      EXPECT_EQ(solve_board_pose(st.board, st.views, {}, board_from_rig).status, storage::RigPoseStatus::kMissing);
    }
  }
}

// One view of a planar board has two poses that fit it (IPPE's pair). Given a
// pose the motion expects (`near`), solve_board_pose refines the candidate
// nearest it: each of the pair comes back when asked for, and the one nearer
// the truth is the truth. board_pose_distance's units: 0.1 m and 20 degrees.
TEST(RigPose, ASingleViewRefinesThePlanarTwinNearestTheExpectedPose) {
  Studio st = make_studio(rig_board(), 8);
  const Rigid3 board_from_rig = Rigid3::identity();
  // Oblique and far: the pair is distinct and fits almost equally.
  const Rigid3 truth = test::board_pose_facing(st.board, Vec3(0.2, -0.1, 1.6), Vec3(0.9, 0.3, 0.25), 0.4);
  const auto obs = observe(st, truth, 11);
  ASSERT_FALSE(obs.empty());
  const ViewObservations& one = obs[0];
  const StaticView& v = st.views[static_cast<size_t>(one.view)];
  std::vector<cv::Point3d> object;
  std::vector<cv::Point2d> image;
  for (const auto& c : one.corners)
    if (const auto p = st.board.corner_point(c.corner_id)) {
      object.emplace_back(p->x(), p->y(), p->z());
      image.emplace_back(c.uv_px.x(), c.uv_px.y());
    }
  const cv::Mat k = (cv::Mat_<double>(3, 3) << v.camera.fx, 0, v.camera.cx, 0, v.camera.fy, v.camera.cy, 0, 0, 1);
  cv::Mat d(1, 8, CV_64F);
  for (int i = 0; i < 8; ++i) d.at<double>(i) = v.camera.distortion[static_cast<size_t>(i)];
  std::vector<cv::Mat> rvecs, tvecs;
  cv::solvePnPGeneric(object, image, k, d, rvecs, tvecs, false, cv::SOLVEPNP_IPPE);
  ASSERT_EQ(rvecs.size(), 2u);
  std::vector<Rigid3> pair;
  for (size_t i = 0; i < 2; ++i)
    pair.push_back(v.cam_from_world.inverse() *
                   Rigid3::from_rotation_vector(Vec3(rvecs[i].at<double>(0), rvecs[i].at<double>(1), rvecs[i].at<double>(2)),
                                                Vec3(tvecs[i].at<double>(0), tvecs[i].at<double>(1), tvecs[i].at<double>(2))));
  const double apart = board_pose_distance(st.board, pair[0], pair[1]);
  std::printf("IPPE pair %.2f apart (units of 0.1 m / 20 deg)\n", apart);
  ASSERT_GT(apart, 1.0) << "the scene should make the two fits distinct";
  const size_t right = board_pose_distance(st.board, pair[0], truth) < board_pose_distance(st.board, pair[1], truth) ? 0 : 1;
  for (size_t i = 0; i < 2; ++i) {
    const FramePose f = solve_board_pose(st.board, st.views, {one}, board_from_rig, {}, &pair[i]);
    if (i == right) {
      ASSERT_EQ(f.status, storage::RigPoseStatus::kSingleView);
      EXPECT_LT(translation_distance_m(f.world_from_board, truth), 0.02);  // one view: cm in depth
    } else if (f.status == storage::RigPoseStatus::kSingleView) {
      // The wrong one, refined from where it was asked for (it stays there),
      // or refused (here: its RMS after refinement is above 1 px).
      EXPECT_LT(board_pose_distance(st.board, f.world_from_board, pair[i]), 0.5);
    } else {
      EXPECT_EQ(f.status, storage::RigPoseStatus::kMissing);
    }
  }
  // The distance's units.
  EXPECT_NEAR(board_pose_distance(st.board, truth, truth), 0.0, 1e-12);
  const Vec3 centre = truth * st.board.centre_m();
  const Rigid3 shifted = Rigid3::from_rotation_vector(Vec3::Zero(), Vec3(0.0, 0.1, 0.0)) * truth;
  EXPECT_NEAR(board_pose_distance(st.board, truth, shifted), 1.0, 1e-9);
  const Rigid3 spun_about_centre = Rigid3::from_rotation_vector(Vec3::Zero(), centre) *
                                   Rigid3::from_rotation_vector(Vec3(0, 0, 20.0 * kPi / 180.0), Vec3::Zero()) *
                                   Rigid3::from_rotation_vector(Vec3::Zero(), -centre) * truth;
  EXPECT_NEAR(board_pose_distance(st.board, truth, spun_about_centre), 1.0, 1e-9);
}

TEST(RigPose, BridgeShortGapsOnly) {
  std::vector<FramePose> f(12);
  for (int i = 0; i < 12; ++i) f[static_cast<size_t>(i)].frame = i;
  const auto set = [&](int i, double x) {
    f[static_cast<size_t>(i)].status = storage::RigPoseStatus::kOk;
    f[static_cast<size_t>(i)].world_from_board = Rigid3::from_rotation_vector(Vec3(0, 0, x), Vec3(x, 0, 0));
  };
  set(0, 0.0), set(3, 0.3), set(11, 1.1);  // gap of 2 (bridged), gap of 7 (not)
  bridge_gaps(f, 5, Rigid3::identity());
  EXPECT_EQ(f[1].status, storage::RigPoseStatus::kInterpolated);
  EXPECT_NEAR(f[2].world_from_board.translation.x(), 0.2, 1e-12);
  EXPECT_NEAR(f[2].world_from_board.rotation_vector().z(), 0.2, 1e-12);
  EXPECT_EQ(f[5].status, storage::RigPoseStatus::kMissing);
}
