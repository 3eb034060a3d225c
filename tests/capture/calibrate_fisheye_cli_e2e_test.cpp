// egocap calibrate fisheye --update-session end to end on a synth
// fisheye_calibration sequence (fixture fisheye-s1-640x512): a wrong camera
// name fails before any work and leaves the manifest as it was; a good run
// writes the lens and points the manifest's fisheye camera at it.
#include <unistd.h>

#include <filesystem>
#include <string>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "capture/session.h"
#include "core/camera_io.h"
#include "tests/capture/fisheye_synth_util.h"
#include "tests/shell_command.h"
#include "tests/test_paths.h"

namespace egocap {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

TEST(CalibrateFisheyeCli, UpdateSessionPointsTheCameraAtTheCalibratedLens) {
  const fs::path root = test::fisheye_synth_session(1, "640x512");
  const fs::path dir = fs::path(EGOCAP_TEST_TMP) / fmt::format("calibrate_fisheye_update_{}", ::getpid());
  fs::remove_all(dir);
  fs::create_directories(dir);
  capture::Session copy = capture::read_session(root);
  copy.root = dir;
  capture::write_session(copy, dir);
  const std::string before = test::read_text(dir / "session.json");
  const fs::path lens = dir / "fisheye_left.txt";
  const auto run = [&](const std::string& camera) {
    return test::run_shell(fmt::format(
        "'{}' -q calibrate fisheye --images '{}' --board '{}' --out '{}' --update-session '{}' --camera {} 2>&1",
        EGOCAP_CLI, (root / "sequences/fisheye_calibration/fisheye/fisheye_left").string(),
        (root / "boards/calib_board.json").string(), lens.string(), dir.string(), camera));
  };
  test::ShellResult r = run("fisheye_middle");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("no fisheye camera 'fisheye_middle' in the session")) << r.output;
  EXPECT_EQ(test::read_text(dir / "session.json"), before);
  EXPECT_FALSE(fs::exists(lens));

  r = run("fisheye_left");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const capture::Session updated = capture::read_session(dir);
  const capture::SessionFisheyeCamera* left = updated.find_fisheye_camera("fisheye_left");
  const capture::SessionFisheyeCamera* right = updated.find_fisheye_camera("fisheye_right");
  ASSERT_TRUE(left && right);
  EXPECT_EQ(fs::weakly_canonical(left->calibration.value()), fs::weakly_canonical(lens));
  EXPECT_EQ(fs::weakly_canonical(right->calibration.value()),
            fs::weakly_canonical(copy.find_fisheye_camera("fisheye_right")->calibration.value()));
  // The file the manifest names is the lens written, and close to the true one.
  const OCamCamera written = load_ocam_txt(left->calibration.value());
  const OCamCamera truth = load_ocam_txt(root / "calibration/fisheye/fisheye_left.txt");
  EXPECT_NEAR(written.xc, truth.xc, 1.0);
  EXPECT_NEAR(written.yc, truth.yc, 1.0);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace egocap
