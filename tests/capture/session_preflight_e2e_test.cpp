// egocap qc session (capture/session_preflight.h) on the lens-aprilgrid-s1
// fixture (one walk frame from 8 static cameras at 1280x1024, a 16-frame
// fisheye calibration sequence per lens), as rendered and with faults a
// studio floor makes: a static camera's frame missing (two cameras, so the
// board is seen by one camera only), a lens file that is not one, a fisheye
// calibration sequence's frames gone.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <set>

#include <fmt/format.h>

#include "core/json_io.h"
#include "tests/capture/synth_util.h"
#include "tests/shell_command.h"
#include "tests/test_paths.h"

namespace egocap {
namespace session_preflight_test {

namespace fs = std::filesystem;

/// `dst` as a tree of directories and symlinks to `src`'s files, leaving out
/// the paths (relative to src) in `skip`; session.json is copied.
void mirror(const fs::path& src, const fs::path& dst, const std::set<std::string>& skip) {
  fs::create_directories(dst);
  for (auto it = fs::recursive_directory_iterator(src); it != fs::recursive_directory_iterator(); ++it) {
    const fs::path rel = fs::relative(it->path(), src);
    if (skip.count(rel.generic_string())) {
      if (it->is_directory()) it.disable_recursion_pending();
      continue;
    }
    if (it->is_directory()) {
      fs::create_directories(dst / rel);
    } else if (rel == "session.json") {
      fs::copy_file(it->path(), dst / rel);
    } else {
      fs::create_symlink(it->path(), dst / rel);
    }
  }
}

TEST(SessionPreflight, CleanSessionPassesAndEachFloorFaultIsNamed) {
  const fs::path fixture = test::fixture_session("lens-aprilgrid-s1");
  ASSERT_FALSE(fixture.empty());
  const fs::path dir = fs::path(test_paths::kTestTmp) / "session_preflight";
  fs::remove_all(dir);
  fs::create_directories(dir);

  // As rendered: no problem; every figure as the fixture makes it.
  const fs::path clean_json = dir / "clean.json";
  auto r = test::run_shell(fmt::format("'{}' -q qc session '{}' --json '{}'", EGOCAP_CLI, fixture.string(), clean_json.string()));
  std::printf("%s\n", r.output.c_str());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto clean = read_json_file(clean_json);
  EXPECT_TRUE(clean.at("ok").get<bool>());
  EXPECT_EQ(clean.at("camera_files").size(), 10u);
  for (const auto& f : clean.at("camera_files")) EXPECT_TRUE(f.at("readable").get<bool>()) << f.dump();
  int frames = 0, present = 0;
  for (const auto& v : clean.at("views")) frames += v.at("frames").get<int>(), present += v.at("present").get<int>();
  EXPECT_EQ(frames, 8 * 1 + 2 * 1 + 2 * 16);
  EXPECT_EQ(present, frames);
  ASSERT_EQ(clean.at("boards").size(), 1u);
  EXPECT_EQ(clean.at("boards")[0].at("frames_two_views"), 1);  // cam06 and cam07 see it (measured)
  ASSERT_EQ(clean.at("lenses").size(), 2u);
  for (const auto& l : clean.at("lenses")) {
    EXPECT_EQ(l.at("circle_source"), "measured") << l.dump();
    EXPECT_GE(l.at("frames_with_board").get<int>(), 12) << l.dump();  // measured 13 and 14 of 16
    EXPECT_GE(l.at("coverage").get<double>(), 0.9) << l.dump();        // measured 0.97 and 1.00
    EXPECT_GE(l.at("max_radius_fraction").get<double>(), 0.95) << l.dump();
  }

  // The faults.
  const fs::path broken = dir / "broken";
  mirror(fixture, broken,
         {"sequences/walk/static/cam07/000000.png", "sequences/walk/static/cam03/000000.png",
          "calibration/fisheye/fisheye_left.txt", "sequences/fisheye_calibration/fisheye/fisheye_right", "truth"});
  fs::create_directories(broken / "sequences/fisheye_calibration/fisheye/fisheye_right");
  { std::ofstream(broken / "calibration/fisheye/fisheye_left.txt") << "not an OCamCalib file\n"; }
  const fs::path broken_json = dir / "broken.json";
  r = test::run_shell(fmt::format("'{}' -q qc session '{}' --json '{}'", EGOCAP_CLI, broken.string(), broken_json.string()));
  std::printf("%s\n", r.output.c_str());
  EXPECT_EQ(r.exit_code, 3) << r.output;
  const auto report = read_json_file(broken_json);
  EXPECT_FALSE(report.at("ok").get<bool>());
  const std::string problems = report.at("problems").dump();
  for (const std::string expected :
       {"sequence 'walk', camera 'cam03': 1 of 1 frames missing (first: 0)", "sequence 'walk', camera 'cam07': 1 of 1",
        "camera 'fisheye_left': its calibration does not read", "fisheye_left.txt",
        "sequence 'walk': the rig's board is seen by 2 or more static cameras in 0 of 1 sampled frames",
        "sequence 'fisheye_calibration', camera 'fisheye_right': 16 of 16 frames missing",
        "fisheye camera 'fisheye_right': no frame of sequence 'fisheye_calibration' decodes"})
    EXPECT_NE(problems.find(expected), std::string::npos) << expected << "\n" << problems;
  EXPECT_EQ(report.at("lenses")[0].at("camera"), "fisheye_left");  // its frames are there: still measured
  EXPECT_GE(report.at("lenses")[0].at("coverage").get<double>(), 0.9);

  // A folder with no manifest: exit 2, named.
  r = test::run_shell(fmt::format("'{}' -q qc session '{}'", EGOCAP_CLI, dir.string()));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("session.json"), std::string::npos) << r.output;
}

}  // namespace session_preflight_test
}  // namespace egocap
