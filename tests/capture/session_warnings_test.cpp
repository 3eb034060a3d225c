// What ingest warns about in a valid manifest (capture/session.h session_warnings).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include <fmt/format.h>
#include <unistd.h>

#include "capture/session.h"
#include "tests/test_paths.h"

using namespace egocap;
using namespace egocap::capture;
namespace fs = std::filesystem;

// Issue 15 item 15: both fisheye cameras naming one calibration file was
// accepted without comment (a copied manifest line: one lens for two cameras).
TEST(SessionWarnings, TwoFisheyeCamerasWithOneCalibrationFile) {
  const fs::path dir = fs::path(EGOCAP_TEST_TMP) / fmt::format("session_warnings_{}", ::getpid());
  fs::create_directories(dir / "calib");
  for (const char* name : {"left.txt", "right.txt"}) std::ofstream(dir / "calib" / name) << "lens\n";
  fs::remove(dir / "same_as_left.txt");
  fs::create_symlink(dir / "calib/left.txt", dir / "same_as_left.txt");
  Session s;
  s.fisheye_cameras = {{"fisheye_left", dir / "calib/left.txt", std::nullopt},
                       {"fisheye_right", dir / "calib/right.txt", std::nullopt}};
  EXPECT_TRUE(session_warnings(s).empty());
  // The same file, spelled the same, another way, or through a link.
  for (const fs::path& right : {dir / "calib/left.txt", dir / "calib/../calib/left.txt", dir / "same_as_left.txt"}) {
    s.fisheye_cameras[1].calibration = right;
    const auto w = session_warnings(s);
    ASSERT_EQ(w.size(), 1u) << right;
    EXPECT_NE(w[0].find("fisheye cameras 'fisheye_left' and 'fisheye_right' name the same calibration file"),
              std::string::npos)
        << w[0];
  }
  fs::remove_all(dir);
}
