// Studio intrinsics on Debian's opencv-doc photographs (left01..14.jpg, 9x6
// inner corners, 25 mm squares; left10 is not shipped) against the shipped
// left_intrinsics.yml (fx = fy = 535.9, RMS 0.393 px, fixed aspect ratio).
#include <filesystem>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "capture/calibrate_studio.h"

using namespace egocap;
using namespace egocap::capture;
namespace fs = std::filesystem;

TEST(CalibrateStudio, MatchesOpenCvDocReference) {
  const fs::path dir = "/usr/share/doc/opencv-doc/examples/data";
  if (!fs::exists(dir / "left01.jpg")) GTEST_SKIP() << "opencv-doc not installed";
  std::vector<fs::path> images;
  for (int i = 1; i <= 14; ++i)
    if (fs::exists(dir / fmt::format("left{:02d}.jpg", i))) images.push_back(dir / fmt::format("left{:02d}.jpg", i));
  BoardSpec s;
  s.type = BoardType::checkerboard, s.inner_cols = 9, s.inner_rows = 6, s.square_size_m = 0.025;
  IntrinsicsOptions opt;
  opt.fix_aspect_ratio = true;  // as the reference was made
  const IntrinsicsResult r = calibrate_intrinsics(Board::from_spec(s), images, opt);
  std::printf("opencv-doc left: %zu images used, RMS %.4f px, fx %.2f fy %.2f cx %.2f cy %.2f\n",
              r.images_used.size(), r.rms_px, r.camera.fx, r.camera.fy, r.camera.cx, r.camera.cy);
  EXPECT_GE(r.images_used.size(), 12u);
  EXPECT_LE(r.rms_px, 0.393);                      // same or better than the shipped calibration
  EXPECT_NEAR(r.camera.fx, 535.9, 0.01 * 535.9);   // focal within 1 %
  EXPECT_NEAR(r.camera.fy, 535.9, 0.01 * 535.9);
  EXPECT_NEAR(r.camera.cx, 342.3, 10.0);
  EXPECT_NEAR(r.camera.cy, 235.6, 10.0);
}
