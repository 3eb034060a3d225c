// egocap calibrate rig: the hand–eye solver on exact synthetic measurements
// (known geometry, Gaussian corner noise, no rendering) — accuracy, outlier
// frames, and the bad inputs. End to end on `egocap synth` sessions:
// calibrate_rig_e2e_test.cpp.

#include <cmath>
#include <random>
#include <unistd.h>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "capture/calibrate_rig.h"
#include "capture/rig.h"
#include "capture/session.h"
#include "core/camera_io.h"
#include "core/error.h"
#include "core/json_io.h"
#include "ocam_test_lens.h"
#include "synth_util.h"
#include "tests/test_paths.h"

using namespace egocap;
using namespace egocap::capture;
namespace fs = std::filesystem;

namespace {

Mat3 axes(const Vec3& x, const Vec3& y, const Vec3& z) {
  Mat3 r;
  r.col(0) = x.normalized(), r.col(1) = y.normalized(), r.col(2) = z.normalized();
  return r;
}

struct Scene {
  HandEyeProblem problem;
  std::map<std::string, Rigid3> board_from_camera;  // truth
  Rigid3 world_from_calib;
};

/// A studio like synth's: four ring cameras behind the wearer, the rig board
/// above and behind the head facing up and back, two down-looking fisheyes, a
/// horizontal calibration board in front at table height. `axis_mask` selects
/// which head rotations vary (yaw, pitch, roll).
Scene make_scene(int frames, Vec3 axis_mask = Vec3(1, 1, 1), double noise_px = 0.1, unsigned seed = 7) {
  BoardSpec rb;
  rb.type = BoardType::checkerboard, rb.inner_cols = 5, rb.inner_rows = 4, rb.square_size_m = 0.07, rb.margin_m = 0.03;
  BoardSpec cb;
  cb.type = BoardType::checkerboard, cb.inner_cols = 9, cb.inner_rows = 6, cb.square_size_m = 0.06, cb.margin_m = 0.03;
  Scene s{HandEyeProblem(Board::from_spec(rb), Board::from_spec(cb)), {}, {}};
  HandEyeProblem& p = s.problem;
  for (double az_deg : {150.0, 180.0, 210.0, 235.0}) {
    PinholeCamera cam;
    cam.width = 1280, cam.height = 1024, cam.fx = cam.fy = 1100, cam.cx = 640, cam.cy = 512;
    cam.distortion[0] = -0.05;
    const double az = deg_to_rad(az_deg);
    const Vec3 eye(3.7 * std::cos(az), 3.7 * std::sin(az), 2.0);
    p.static_views.push_back({fmt::format("cam{:.0f}", az_deg), cam, look_at(eye, Vec3(0, 0, 1.6), Vec3::UnitZ())});
  }
  const OCamCamera lens = test::true_fisheye();
  p.fisheyes = {{"fisheye_left", lens}, {"fisheye_right", lens}};
  // Head-level geometry (world): head centre, rig board, fisheyes.
  const Vec3 head(-0.05, 0, 1.63);
  const Vec3 zb = Vec3(1, 0, -1).normalized(), xb(0, -1, 0);
  const Mat3 rbw = axes(xb, zb.cross(xb), zb);
  const Rigid3 world_from_board0(rbw, head + Vec3(-0.12, 0, 0.22) - rbw * p.rig_board.centre_m());
  const double tilt = 0.2;
  const Mat3 rfw = axes(Vec3(0, 1, 0), Vec3(std::cos(tilt), 0, -std::sin(tilt)), Vec3(-std::sin(tilt), 0, -std::cos(tilt)));
  std::map<std::string, Rigid3> world_from_fish0 = {{"fisheye_left", Rigid3(rfw, head + Vec3(0.25, 0.175, -0.04))},
                                                    {"fisheye_right", Rigid3(rfw, head + Vec3(0.25, -0.175, -0.04))}};
  for (const auto& [n, w] : world_from_fish0) s.board_from_camera[n] = world_from_board0.inverse() * w;
  const Mat3 rc = axes(Vec3(0, 1, 0), Vec3(1, 0, 0), Vec3(0, 0, -1));
  s.world_from_calib = Rigid3(rc, Vec3(0.65, 0, 0.9) - rc * p.calibration_board.centre_m());

  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, noise_px);
  for (int i = 0; i < frames; ++i) {
    const double t = i * 0.1333;
    const double yaw = axis_mask[0] * 0.55 * std::sin(2 * kPi * t / 1.6);
    const double pitch = axis_mask[1] * 0.26 * std::sin(2 * kPi * t / 1.15 + 0.6);
    const double roll = axis_mask[2] * 0.30 * std::sin(2 * kPi * t / 0.9 + 1.1);
    const Mat3 r = (Eigen::AngleAxisd(yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3::UnitY()) *
                    Eigen::AngleAxisd(roll, Vec3::UnitX())).toRotationMatrix();
    const Rigid3 h(r, head - r * head);  // rotation about the head centre
    const Rigid3 wfb = h * world_from_board0;
    HandEyeFrame f;
    f.frame = i;
    f.rig_status = storage::RigPoseStatus::kOk;
    for (size_t v = 0; v < p.static_views.size(); ++v) {
      ViewObservations vo;
      vo.view = static_cast<int>(v);
      const Rigid3 cfb = p.static_views[v].cam_from_world * wfb;
      if (cfb.inverse().translation.z() >= 0) continue;
      for (size_t k = 0; k < p.rig_board.corner_ids().size(); ++k) {
        const auto uv = p.static_views[v].camera.project(cfb * p.rig_board.corner_points()[k]);
        if (uv) vo.corners.push_back({p.rig_board.corner_ids()[k], *uv + Vec2(noise(rng), noise(rng))});
      }
      if (!vo.corners.empty()) f.static_observations.push_back(vo);
    }
    // The rig-pose solver's estimate: a millimetre and 0.05° off (refined jointly).
    f.world_from_board = Rigid3::from_rotation_vector(Vec3(0.0008, -0.0005, 0.0003), Vec3(0.001, -0.0007, 0.0005)) * wfb;
    for (const auto& fe : p.fisheyes) {
      const Rigid3 cfc = (wfb * s.board_from_camera[fe.name]).inverse() * s.world_from_calib;
      for (size_t k = 0; k < p.calibration_board.corner_ids().size(); ++k) {
        const auto uv = project(fe.model, cfc * p.calibration_board.corner_points()[k]);
        if (uv && in_image(fe.model, *uv))
          f.fisheye_corners[fe.name].push_back({p.calibration_board.corner_ids()[k], *uv + Vec2(noise(rng), noise(rng))});
      }
    }
    p.frames.push_back(f);
  }
  return s;
}

void expect_near_truth(const Scene& s, const RigCalibrationResult& r, double mm, double deg) {
  ASSERT_EQ(r.cameras.size(), 2u);
  for (const auto& c : r.cameras) {
    const Rigid3& truth = s.board_from_camera.at(c.camera);
    const double te = 1e3 * translation_distance_m(c.board_from_camera, truth);
    const double re = rad_to_deg(rotation_distance_rad(c.board_from_camera, truth));
    const double te0 = 1e3 * translation_distance_m(c.board_from_camera_initial, truth);
    const double re0 = rad_to_deg(rotation_distance_rad(c.board_from_camera_initial, truth));
    std::printf("  %s: closed form %.3f mm %.4f deg -> refined %.3f mm %.4f deg (sigma %.3f mm %.4f deg), rms %.3f px, "
                "%d frames\n", c.camera.c_str(), te0, re0, te, re, 1e3 * c.sigma_translation_m,
                rad_to_deg(c.sigma_rotation_rad), c.rms_px, c.frames_used);
    EXPECT_LE(te, mm) << c.camera;
    EXPECT_LE(re, deg) << c.camera;
  }
}

}  // namespace

TEST(CalibrateRigSolver, ExactMeasurementsWithNoise) {
  const Scene s = make_scene(16);
  const RigCalibrationResult r = solve_rig_calibration(s.problem);
  // 0.1 px corner noise per axis (synth's checkerboard corners come out at
  // 0.05-0.08 px RMS, calibrate rig's report), 16 frames: the Ceres sigma of
  // the estimate is ~0.4 mm / 0.05° (printed); 1.2 mm / 0.15° is 3 sigma.
  expect_near_truth(s, r, 1.2, 0.15);
  EXPECT_LT(r.static_rms_px, 0.2);
  for (const auto& c : r.cameras) {
    EXPECT_LT(c.rms_px, 0.2) << c.camera;  // 0.1 px noise per axis: ~0.14 px RMS per corner
    EXPECT_EQ(c.frames_used, 16) << c.camera;
  }
  EXPECT_GT(r.rotation_spread_deg[2], 5.0);
  EXPECT_LE(1e3 * translation_distance_m(r.world_from_calibration_board, s.world_from_calib), 1.0);
}

TEST(CalibrateRigSolver, OutlierFrameDroppedAndReported) {
  Scene s = make_scene(16);
  for (auto& c : s.problem.frames[5].fisheye_corners.at("fisheye_left")) c.uv_px += Vec2(6.0, -4.0);  // a bad frame
  const RigCalibrationResult r = solve_rig_calibration(s.problem);
  expect_near_truth(s, r, 1.2, 0.15);
  for (const auto& c : r.cameras)
    for (const auto& f : c.frames) {
      const bool bad = c.camera == "fisheye_left" && f.frame == 5;
      EXPECT_EQ(f.outlier, bad) << c.camera << " frame " << f.frame << " rms " << f.rms_px;
    }
}

TEST(CalibrateRigSolver, BadInputsGiveClearMessages) {
  const auto message = [](const HandEyeProblem& p) {
    try {
      solve_rig_calibration(p);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  {  // The static ring never posed the rig board.
    Scene s = make_scene(8);
    for (auto& f : s.problem.frames) f.world_from_board.reset();
    const std::string m = message(s.problem);
    EXPECT_NE(m.find("no frame where the static views see the rig board and fisheye 'fisheye_left'"), std::string::npos) << m;
  }
  {  // Too few poses.
    Scene s = make_scene(8);
    s.problem.frames.resize(2);
    const std::string m = message(s.problem);
    EXPECT_NE(m.find("only 2 frame(s)"), std::string::npos) << m;
  }
  {  // Yaw only: rotations about one axis.
    const Scene s = make_scene(12, Vec3(1, 0, 0));
    const std::string m = message(s.problem);
    EXPECT_NE(m.find("degenerate rotations"), std::string::npos) << m;
  }
  {  // No fisheye.
    Scene s = make_scene(4);
    s.problem.fisheyes.clear();
    EXPECT_NE(message(s.problem).find("no fisheye views"), std::string::npos);
  }
}

// The rig frame calibrate rig writes: kept from the session's rig file, and
// without one the board's axes with the origin midway between the fisheye
// cameras (what register-mocap interpolates the rig's poses about; the board's
// own origin, 0.4 m from the head, doubled the blind chain's world error).
TEST(CalibrateRigSolver, TheRigFrameIsTheSessionsOrMidwayBetweenTheFisheyes) {
  const Scene s = make_scene(16);
  const RigCalibrationResult r = solve_rig_calibration(s.problem);
  ASSERT_EQ(r.cameras.size(), 2u);
  const fs::path dir = fs::path(EGOCAP_TEST_TMP) / fmt::format("rig_frame_{}", ::getpid());
  fs::remove_all(dir);
  Session session;
  session.root = dir;
  write_rig_calibration(session, r, dir / "default", false);
  const RigDefinition def = load_rig(dir / "default" / "rig.json");
  EXPECT_LT(def.rig_from_board.rotation.angularDistance(Eigen::Quaterniond::Identity()), 1e-12);
  const Vec3 left = def.rig_from_camera.at("fisheye_left").translation;
  const Vec3 right = def.rig_from_camera.at("fisheye_right").translation;
  EXPECT_LT((left + right).norm(), 1e-9) << left.transpose() << " / " << right.transpose();
  // The baseline as the truth has it (the solve's 1.2 mm bound, per camera).
  const double true_baseline = (s.board_from_camera.at("fisheye_left").translation -
                                s.board_from_camera.at("fisheye_right").translation).norm();
  EXPECT_NEAR((left - right).norm(), true_baseline, 2.4e-3);

  // A session's rig file keeps its rig_from_board.
  RigDefinition own;
  own.rig_from_board = Rigid3(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Vec3::UnitZ())), Vec3(0.1, -0.2, 0.05));
  save_rig(own, dir / "own_rig.json");
  session.rig = dir / "own_rig.json";
  write_rig_calibration(session, r, dir / "kept", false);
  const RigDefinition kept = load_rig(dir / "kept" / "rig.json");
  EXPECT_LT(kept.rig_from_board.rotation.angularDistance(own.rig_from_board.rotation), 1e-9);
  EXPECT_LT((kept.rig_from_board.translation - own.rig_from_board.translation).norm(), 1e-12);
  fs::remove_all(dir);
}
