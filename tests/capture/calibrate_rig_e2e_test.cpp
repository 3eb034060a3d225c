// egocap calibrate rig end to end on `egocap synth` hand_eye sequences
// (fixtures handeye-<board>-s<seed>, tests/CMakeLists.txt): detection in
// rendered images, through the CLI, against truth/rig.json.
#include <cstdlib>
#include <filesystem>
#include <unistd.h>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "capture/rig.h"
#include "capture/session.h"
#include "core/camera_io.h"
#include "core/json_io.h"
#include "tests/capture/synth_util.h"
#include "tests/test_paths.h"

using namespace egocap;
using namespace egocap::capture;
namespace fs = std::filesystem;

// ---------------------------------------------------------------- synth e2e
namespace {

void calibrate_synth_session(const std::string& board, uint64_t seed) {
  const fs::path root = test::hand_eye_session(board, seed);
  ASSERT_TRUE(fs::exists(root / "session.json"));
  const std::string label = fmt::format("{}/seed{}", board, seed);
  const fs::path out = fs::path(EGOCAP_TEST_TMP) / fmt::format("calibrate_rig_{}_{}_{}", board, seed, ::getpid());
  fs::remove_all(out);
  const std::string log = (out.string() + ".log");
  const std::string cmd = fmt::format("'{}' --quiet calibrate rig '{}' --out '{}' > '{}' 2>&1", EGOCAP_CLI, root.string(),
                                      out.string(), log);
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd << "\n" << test::read_text(log);
  std::printf("%s:\n%s", label.c_str(), test::read_text(log).c_str());
  const nlohmann::json report = read_json_file(out / "rig_calibration.json");
  validate_json(report, "rig-calibration", "report");
  const RigDefinition rig = load_rig(out / "rig.json");
  const RigDefinition truth = load_rig(root / "truth/rig.json");
  for (const auto& [name, truth_rig_from_cam] : truth.rig_from_camera) {
    const Rigid3 truth_bfc = truth.rig_from_board.inverse() * truth_rig_from_cam;
    const Rigid3 bfc = rigid_from_json(read_json_file(out / ("board_from_" + name + ".json")), name);
    const double te = 1e3 * translation_distance_m(bfc, truth_bfc);
    const double re = rad_to_deg(rotation_distance_rad(bfc, truth_bfc));
    std::printf("  %s %s: board->fisheye error %.3f mm %.4f deg\n", label.c_str(), name.c_str(), te, re);
    // The target was 2 mm / 0.1°, both boards. Measured (left /
    // right, session 8): checkerboard seed 1 0.093 / 0.109 mm, 0.0170 /
    // 0.0156°, seed 2 0.197 / 0.188 mm, 0.0116 / 0.0108°; AprilGrid (140 mm
    // tags, model-fitted static corners, edge-refined fisheye corners) seed 1
    // 0.218 / 0.205 mm, 0.0167 / 0.0239°, seed 2 0.217 / 0.140 mm, 0.0091 /
    // 0.0107° (Ceres sigma 0.02-0.04°). Bounds about twice the worst: 0.5 mm,
    // 0.05° (the old 80 mm tags gave 0.11-0.12° and fail them).
    EXPECT_LE(te, 0.5) << label << " " << name;
    EXPECT_LE(re, 0.05) << label << " " << name;
    // rig.json keeps the session's rig frame (rig_from_board) and composes.
    ASSERT_TRUE(rig.rig_from_camera.count(name));
    EXPECT_LE(translation_distance_m(rig.rig_from_camera.at(name), truth_rig_from_cam), 2e-3);
  }
  for (const auto& c : report["cameras"]) {
    // Fisheye corners through the studio's true lens: detection noise only
    // (measured 0.053-0.170 px on a 2-level-noise render; 0.35 px bound).
    EXPECT_LT(c["rms_px"].get<double>(), 0.35) << label;
    EXPECT_GE(c["frames_used"].get<int>(), 10) << label;
  }
  fs::remove_all(out);
}

// `calibrate rig --update-session` on a manifest copy of a synth session
// (same images, its own folder): a failing run (an unknown sequence) leaves
// session.json byte-identical and writes nothing; a good run rewrites the
// manifest to name the written board_from_<camera>.json files and rig.json,
// which read back (read_session, load_rig) as the transforms the solve
// reported, within 2 mm / 0.1° of truth.
void update_session(const std::string& board, uint64_t seed) {
  const fs::path root = test::hand_eye_session(board, seed);
  ASSERT_TRUE(fs::exists(root / "session.json"));
  const std::string label = fmt::format("{}/seed{} --update-session", board, seed);
  const fs::path dir = fs::path(EGOCAP_TEST_TMP) / fmt::format("calibrate_rig_update_{}_{}_{}", board, seed, ::getpid());
  fs::remove_all(dir);
  fs::create_directories(dir);
  Session copy = read_session(root);
  copy.root = dir;
  write_session(copy, dir);
  const std::string before = test::read_text(dir / "session.json");
  const fs::path out = dir / "rig_out";
  const std::string log = (dir / "calibrate.log").string();
  const auto run = [&](const std::string& extra) {
    const std::string cmd = fmt::format("'{}' --quiet calibrate rig '{}' --out '{}' --update-session {} > '{}' 2>&1",
                                        EGOCAP_CLI, dir.string(), out.string(), extra, log);
    return std::system(cmd.c_str());
  };
  // A failing run: nothing changes.
  EXPECT_NE(run("--sequence no_such_sequence"), 0) << test::read_text(log);
  EXPECT_NE(test::read_text(log).find("no_such_sequence"), std::string::npos) << test::read_text(log);
  EXPECT_EQ(test::read_text(dir / "session.json"), before) << label << ": a failed run rewrote the manifest";
  EXPECT_FALSE(fs::exists(out)) << label;
  // A good run.
  ASSERT_EQ(run(""), 0) << test::read_text(log);
  const Session updated = read_session(dir);
  const nlohmann::json report = read_json_file(out / "rig_calibration.json");
  validate_json(report, "rig-calibration", "report");
  for (const auto& c : report["cameras"]) {
    // calibrate_synth_session's bounds (this run is AprilGridSeed1's too).
    EXPECT_LT(c["rms_px"].get<double>(), 0.35) << label;
    EXPECT_GE(c["frames_used"].get<int>(), 10) << label;
  }
  const RigDefinition truth = load_rig(root / "truth/rig.json");
  ASSERT_TRUE(updated.rig) << label << ": the manifest names no rig file";
  EXPECT_EQ(fs::weakly_canonical(*updated.rig), fs::weakly_canonical(out / "rig.json"));
  const RigDefinition rig = load_rig(*updated.rig);
  ASSERT_EQ(updated.fisheye_cameras.size(), copy.fisheye_cameras.size());
  EXPECT_EQ(updated.sequences.size(), copy.sequences.size());
  EXPECT_EQ(updated.static_cameras.size(), copy.static_cameras.size());
  int checked = 0;
  for (const auto& fc : updated.fisheye_cameras) {
    ASSERT_TRUE(fc.board_from_camera) << label << " " << fc.name;
    EXPECT_EQ(fs::weakly_canonical(*fc.board_from_camera), fs::weakly_canonical(out / ("board_from_" + fc.name + ".json")));
    const Rigid3 bfc = rigid_from_json(read_json_file(*fc.board_from_camera), fc.name);
    for (const auto& c : report["cameras"])
      if (c["name"] == fc.name) {
        // What the solve reported, as written (JSON round trip).
        const Rigid3 solved = rigid_from_json(c["board_from_camera"], fc.name);
        EXPECT_LE(translation_distance_m(bfc, solved), 1e-9) << fc.name;
        EXPECT_LE(rotation_distance_rad(bfc, solved), 1e-9) << fc.name;
        ++checked;
      }
    const Rigid3 truth_bfc = truth.rig_from_board.inverse() * truth.rig_from_camera.at(fc.name);
    // The same solve as CalibrateRigSynth.AprilGridSeed1: its bounds.
    EXPECT_LE(1e3 * translation_distance_m(bfc, truth_bfc), 0.5) << label << " " << fc.name;
    EXPECT_LE(rad_to_deg(rotation_distance_rad(bfc, truth_bfc)), 0.05) << label << " " << fc.name;
    // rig.json composes with the session's rig frame.
    ASSERT_TRUE(rig.rig_from_camera.count(fc.name));
    EXPECT_LE(translation_distance_m(rig.rig_from_camera.at(fc.name), rig.rig_from_board * bfc), 1e-9);
    EXPECT_LE(translation_distance_m(rig.rig_from_board, truth.rig_from_board), 1e-9);
  }
  EXPECT_EQ(checked, static_cast<int>(updated.fisheye_cameras.size()));
  fs::remove_all(dir);
}

}  // namespace

TEST(CalibrateRigSynth, UpdateSessionAprilGridSeed1) { update_session("aprilgrid", 1); }
TEST(CalibrateRigSynth, CheckerboardSeed1) { calibrate_synth_session("checkerboard", 1); }
TEST(CalibrateRigSynth, CheckerboardSeed2) { calibrate_synth_session("checkerboard", 2); }
// AprilGrid seed 1: UpdateSessionAprilGridSeed1 runs it, with every bound of
// calibrate_synth_session (one solve of the same session instead of two).
TEST(CalibrateRigSynth, AprilGridSeed2) { calibrate_synth_session("aprilgrid", 2); }
