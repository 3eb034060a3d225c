// egocap calibrate studio (the ring) end to end on a synth studio_calibration
// take (fixture studio-aprilgrid-s1, tests/CMakeLists.txt): detection in the
// rendered images, the joint bundle adjustment, through the CLI, then
// --update-session, and ingest and track-rig with the calibrated cameras on
// the walk of the same studio (fixture walk-aprilgrid-s1: seed, cameras and
// resolution make the ring, synth/studio.h); only then truth/studio.json
// (every camera's true intrinsics and pose) and truth/walk/rig_poses.json.
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <map>
#include <string>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "capture/session.h"
#include "core/camera_io.h"
#include "core/json_io.h"
#include "storage/store.h"
#include "tests/capture/synth_util.h"
#include "tests/shell_command.h"
#include "tests/test_paths.h"

namespace egocap {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

fs::path studio_session() { return test::fixture_session("studio-aprilgrid-s1"); }

// A copy of the fixture's manifest in a folder of its own (the images stay
// where they are): a test may rewrite it.
fs::path manifest_copy(const std::string& name) {
  const fs::path dir = fs::path(EGOCAP_TEST_TMP) / fmt::format("{}_{}", name, ::getpid());
  fs::remove_all(dir);
  fs::create_directories(dir);
  capture::Session copy = capture::read_session(studio_session());
  copy.root = dir;
  capture::write_session(copy, dir);
  return dir;
}

Rigid3 truth_rigid(const nlohmann::json& j) {
  const auto& q = j["rotation_wxyz"];
  const auto& t = j["translation_m"];
  return Rigid3(Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized(), Vec3(t[0], t[1], t[2]));
}

// The whole chain of a lab's first day with the ring: calibrate studio
// --update-session, ingest, track-rig; every figure against truth afterwards.
TEST(CalibrateStudioSynth, RingFromTheTakeThenTrackRig) {
  const fs::path root = studio_session();
  const fs::path dir = manifest_copy("calibrate_studio");
  const fs::path out = dir / "studio";
  test::ShellResult r =
      test::run_egocap(fmt::format("calibrate studio '{}' --out '{}' --update-session", dir.string(), out.string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::printf("%s", r.output.c_str());
  const nlohmann::json report = read_json_file(out / "studio_calibration.json");
  validate_json(report, "studio-calibration", "report");
  // AprilGrid 4 x 6 of 120 mm at 1280x1024, 30 frames: every board placed,
  // no outlier view, 0.030 px RMS over 7756 corners (measured). Bound 2x.
  EXPECT_EQ(report["frames_posed"].get<int>(), 30);
  EXPECT_EQ(report["outlier_views"].get<int>(), 0);
  EXPECT_LT(report["rms_px"].get<double>(), 0.06);

  const nlohmann::json truth = read_json_file(root / "truth/studio.json");
  const capture::Session updated = capture::read_session(dir);
  ASSERT_EQ(updated.static_cameras.size(), truth["static_cameras"].size());
  double worst_mm = 0, worst_deg = 0, worst_focal = 0;
  for (const auto& tc : truth["static_cameras"]) {
    const std::string name = tc["name"];
    const capture::SessionStaticCamera* sc = updated.find_static_camera(name);
    ASSERT_NE(sc, nullptr) << name;
    // The manifest names the calibrated file, which reads back.
    EXPECT_EQ(fs::weakly_canonical(sc->calibration.value()), fs::weakly_canonical(out / (name + ".yml"))) << name;
    const CameraCalibration est = load_camera_file(sc->calibration.value());
    ASSERT_TRUE(est.cam_from_world) << name;
    const Rigid3 true_cfw = truth_rigid(tc["cam_from_world"]);
    const Vec3 centre = est.cam_from_world->inverse().translation, true_centre = true_cfw.inverse().translation;
    const double mm = 1e3 * (centre - true_centre).norm();
    const double deg = rad_to_deg(rotation_distance_rad(*est.cam_from_world, true_cfw));
    const auto& p = std::get<PinholeCamera>(est.model);
    const auto truth_model = std::get<PinholeCamera>(camera_model_from_json(tc["calibration"], name));
    const double focal = std::max(std::abs(p.fx - truth_model.fx), std::abs(p.fy - truth_model.fy));
    std::printf("  %s: centre %.3f mm, rotation %.4f deg, focal %.3f px, cx %+.3f cy %+.3f px\n", name.c_str(), mm,
                deg, focal, p.cx - truth_model.cx, p.cy - truth_model.cy);
    worst_mm = std::max(worst_mm, mm), worst_deg = std::max(worst_deg, deg), worst_focal = std::max(worst_focal, focal);
  }
  // The target, 1 mm / 0.05 degrees per camera in the world that the
  // reference board (frame 0, flat on the floor) sets, is the bound. Measured
  // on this take (k1 k2 p1 p2, the default): worst centre 0.47 mm, rotation
  // 0.023 deg, focal 0.20 px (Ceres' 1-sigma 0.23-0.45 mm); focal bound 0.5 px.
  EXPECT_LE(worst_mm, 1.0);
  EXPECT_LE(worst_deg, 0.05);
  EXPECT_LE(worst_focal, 0.5);

  // The walk of the same studio, its manifest copied and pointed at the
  // calibrated cameras, then ingest and track-rig.
  const fs::path walk = test::walk_session("aprilgrid", 1);
  const nlohmann::json walk_truth = read_json_file(walk / "truth/studio.json");
  ASSERT_EQ(walk_truth["static_cameras"], truth["static_cameras"]) << "walk-aprilgrid-s1 is another studio";
  capture::Session walk_copy = capture::read_session(walk);
  walk_copy.root = dir / "walk";
  fs::create_directories(walk_copy.root);
  for (auto& sc : walk_copy.static_cameras) sc.calibration = updated.find_static_camera(sc.name)->calibration;
  capture::write_session(walk_copy, walk_copy.root);
  const fs::path db = dir / "walk.db";
  r = test::run_egocap(fmt::format("ingest '{}' --db '{}'", walk_copy.root.string(), db.string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = test::run_egocap(fmt::format("track-rig --db '{}'", db.string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json true_poses = read_json_file(walk / "truth/walk/rig_poses.json");
  storage::OpenOptions ro;
  ro.read_only = true;
  auto store = storage::Store::open(db, ro);
  const auto seq = store.find_sequence(store.sessions().at(0).id, "walk");
  ASSERT_TRUE(seq);
  std::map<storage::FrameId, int64_t> index_of;
  for (const auto& f : store.frames(*seq)) index_of[f.id] = f.row.index;
  int solved = 0;
  double worst_pose_mm = 0;
  for (const auto& row : store.rig_poses(*seq)) {
    if (row.status != storage::RigPoseStatus::kOk) continue;
    const Rigid3 truth_pose =
        truth_rigid(true_poses["frames"][static_cast<size_t>(index_of.at(row.frame))]["world_from_rig"]);
    worst_pose_mm = std::max(worst_pose_mm, 1e3 * translation_distance_m(*row.world_from_rig, truth_pose));
    ++solved;
  }
  std::printf("  track-rig with the calibrated ring: %d of %d frames solved, worst %.3f mm\n", solved,
              test::kWalkFrames, worst_pose_mm);
  EXPECT_EQ(solved, test::kWalkFrames);
  // Measured: worst 0.335 mm with the calibrated ring (0.184 mm with the
  // true one, the same three frames). Bound 2x.
  EXPECT_LE(worst_pose_mm, 0.7);
  fs::remove_all(dir);
}

// A camera whose view of the take never shows the board is named, the run
// fails, and the manifest is left as it was.
TEST(CalibrateStudioSynth, ACameraThatNeverSeesTheBoardIsNamed) {
  const fs::path dir = manifest_copy("calibrate_studio_blind_camera");
  capture::Session s = capture::read_session(dir);
  capture::SessionSequence* seq = nullptr;
  for (auto& q : s.sequences)
    if (q.kind == storage::SequenceKind::kStudioCalibration) seq = &q;
  ASSERT_NE(seq, nullptr);
  // The first 8 frames of the take (every camera sees the board in them but
  // cam03), and cam03 recorded a wall: grey frames of the right size.
  seq->num_frames = 8;
  const fs::path blank = dir / "cam03_blank";
  fs::create_directories(blank);
  for (int i = 0; i < seq->num_frames; ++i)
    ASSERT_TRUE(cv::imwrite((blank / fmt::format("{:06d}.png", i)).string(), cv::Mat(1024, 1280, CV_8UC3, cv::Scalar(90, 90, 90))));
  seq->static_views["cam03"].images = (blank / "%06d.png").string();
  capture::write_session(s, dir);
  const std::string before = test::read_text(dir / "session.json");
  const test::ShellResult r = test::run_egocap(fmt::format("calibrate studio '{}' --out '{}' --update-session", dir.string(),
                                                  (dir / "studio").string()));
  EXPECT_NE(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("camera 'cam03' never sees the board")) << r.output;
  EXPECT_THAT(r.output, HasSubstr("sequence 'studio_calibration'")) << r.output;
  EXPECT_EQ(test::read_text(dir / "session.json"), before);
  EXPECT_FALSE(fs::exists(dir / "studio" / "studio_calibration.json"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace egocap
