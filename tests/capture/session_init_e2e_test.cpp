// egocap session init end to end on a synth session's recordings (fixture
// lens-aprilgrid-s1: a walk take and a fisheye_calibration take, stills):
// its boards/ and sequences/ linked into a folder with no manifest, as a lab
// has them. The manifest init writes must be synth's own, less the
// calibrations a lab does not have yet; with calibration/ linked too, synth's
// own to the path; and ingest of the uncalibrated one must name what to run.
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <string>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/json_io.h"
#include "tests/capture/synth_util.h"
#include "tests/shell_command.h"
#include "tests/test_paths.h"

namespace egocap {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using ::testing::HasSubstr;

// `fixture`'s recordings (and, when asked, its calibration files) linked into
// a new folder `name`, with no session.json.
fs::path recordings_of(const fs::path& fixture, const std::string& name, bool with_calibration) {
  const fs::path dir = fs::path(EGOCAP_TEST_TMP) / fmt::format("session_init_e2e_{}_{}", name, ::getpid());
  fs::remove_all(dir);
  fs::create_directories(dir);
  fs::create_directory_symlink(fixture / "boards", dir / "boards");
  fs::create_directory_symlink(fixture / "sequences", dir / "sequences");
  if (with_calibration) fs::create_directory_symlink(fixture / "calibration", dir / "calibration");
  return dir;
}

// The manifest without what differs by design: its name, its author and the
// order of its takes (init lists them by name, synth in the order it renders).
json comparable(json j) {
  j.erase("name");
  j.erase("created_by");
  std::sort(j["sequences"].begin(), j["sequences"].end(),
            [](const json& a, const json& b) { return a.at("name") < b.at("name"); });
  return j;
}

TEST(SessionInitCli, ASynthSessionsRecordingsGiveItsManifest) {
  const fs::path fixture = test::fixture_session("lens-aprilgrid-s1");
  const json synth_manifest = read_json_file(fixture / "session.json");

  // As a lab has it: recordings, boards, no calibration.
  const fs::path bare = recordings_of(fixture, "bare", false);
  test::ShellResult r = test::run_egocap(fmt::format("session init '{}' --frame-rate 30", bare.string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("found: take 'walk': capture, 1 frames at 30 frames/s, 8 static and 2 fisheye views, "
                                  "stills, mocap sequences/walk/mocap.bvh"));
  EXPECT_THAT(r.output, HasSubstr("found: take 'fisheye_calibration': fisheye_calibration, 16 frames"));
  EXPECT_THAT(r.output, HasSubstr("missing: static cameras cam00, cam01, cam02, cam03, cam04, cam05, cam06, cam07 not "
                                  "calibrated, and no studio_calibration take"));
  EXPECT_THAT(r.output, HasSubstr(fmt::format("missing: fisheye camera 'fisheye_left' not calibrated: egocap calibrate "
                                              "fisheye --images '{}'",
                                              (bare / "sequences/fisheye_calibration/fisheye/fisheye_left").string())));
  EXPECT_THAT(r.output, HasSubstr("missing: the rig (board -> fisheye cameras) is not calibrated, and no hand_eye take"));
  EXPECT_THAT(r.output, HasSubstr("4 thing(s) missing"));
  json expected = comparable(synth_manifest);
  expected.erase("rig");
  for (auto& c : expected["static_cameras"]) c.erase("calibration");
  for (auto& c : expected["fisheye_cameras"]) c.erase("calibration");
  EXPECT_EQ(comparable(read_json_file(bare / "session.json")), expected);

  // Ingest of it says which cameras to calibrate and how, and stores nothing.
  const fs::path db = bare / "labels.sqlite";
  r = test::run_egocap(fmt::format("ingest '{}' --db '{}'", bare.string(), db.string()));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("ingest needs every camera calibrated; not calibrated yet: static cameras cam00, "
                                  "cam01, cam02, cam03, cam04, cam05, cam06, cam07: `egocap calibrate studio"));
  EXPECT_THAT(r.output, HasSubstr("fisheye camera fisheye_right: `egocap calibrate fisheye"));

  // A second init does not overwrite the manifest unless told to.
  r = test::run_egocap(fmt::format("session init '{}' --frame-rate 30", bare.string()));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("session.json: a manifest is already there (--force replaces it)"));

  // With the studio's calibration files in their places: synth's manifest.
  const fs::path calibrated = recordings_of(fixture, "calibrated", true);
  r = test::run_egocap(fmt::format("session init '{}' --frame-rate 30", calibrated.string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("ready to ingest"));
  EXPECT_EQ(comparable(read_json_file(calibrated / "session.json")), comparable(synth_manifest));
  r = test::run_egocap(fmt::format("ingest '{}' --db '{}'", calibrated.string(), (calibrated / "labels.sqlite").string()));
  EXPECT_EQ(r.exit_code, 0) << r.output;

  fs::remove_all(bare);
  fs::remove_all(calibrated);
}

}  // namespace
}  // namespace egocap
