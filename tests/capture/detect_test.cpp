// Detection on rendered boards with known corner positions, and on Debian's
// opencv-doc photographs (left01..14.jpg, 9x6 inner corners).
#include <filesystem>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "capture/detect.h"
#include "core/image_io.h"
#include "testing/pinhole_board_render.h"
#include "tests/capture/fisheye_synth_util.h"
#include "tests/capture/synth_util.h"

using namespace egocap;
using namespace egocap::capture;
namespace fs = std::filesystem;

namespace {

PinholeCamera test_camera() {
  PinholeCamera c;
  c.width = 640, c.height = 480, c.fx = c.fy = 700, c.cx = 319.5, c.cy = 239.5;
  return c;
}

// Board facing the camera (board axes = camera axes at identity), centre at distance_m, tilted.
Rigid3 facing_pose(const Board& b, double distance_m, double tilt_x_rad, double tilt_y_rad, double roll_rad) {
  const Mat3 R = (Eigen::AngleAxisd(tilt_y_rad, Vec3::UnitY()) * Eigen::AngleAxisd(tilt_x_rad, Vec3::UnitX()) *
                  Eigen::AngleAxisd(roll_rad, Vec3::UnitZ()))
                     .toRotationMatrix();
  return Rigid3(R, Vec3(0, 0, distance_m) - R * b.centre_m());
}

struct ErrorStats {
  int matched = 0;
  double rms = 0, max = 0;
};

ErrorStats compare(const BoardDetection& det, const std::vector<std::pair<int, Vec2>>& truth) {
  ErrorStats s;
  double sum2 = 0;
  for (const auto& c : det.corners) {
    for (const auto& [id, uv] : truth)
      if (id == c.corner_id) {
        const double e = (c.uv_px - uv).norm();
        sum2 += e * e, s.max = std::max(s.max, e), ++s.matched;
      }
  }
  s.rms = s.matched ? std::sqrt(sum2 / s.matched) : 0;
  return s;
}

Board grid_board() {
  BoardSpec s;
  s.rows = 4, s.cols = 6, s.tag_size_m = 0.04, s.tag_spacing_m = 0.012;
  return Board::from_spec(s);
}

}  // namespace

TEST(Detect, AprilGridCornersSubPixelAccurate) {
  const Board b = grid_board();
  const PinholeCamera cam = test_camera();
  for (int k = 0; k < 3; ++k) {
    const Rigid3 pose = facing_pose(b, 0.6 + 0.1 * k, 0.3 - 0.2 * k, -0.25 + 0.2 * k, 0.4 * k);
    const cv::Mat img = test::render_board(b, cam, pose, 4, 2.0, 10 + k);
    BoardDetector det(b);
    const BoardDetection d = det.detect(img);
    const ErrorStats e = compare(d, test::true_corners(b, cam, pose));
    DetectorOptions sub;
    sub.refine_subpix = true;
    BoardDetector det_sub(b, sub);
    const ErrorStats es = compare(det_sub.detect(img), test::true_corners(b, cam, pose));
    std::printf("aprilgrid view %d: %d tags, corner RMS %.3f px (max %.3f); with cornerSubPix RMS %.3f px (max %.3f)\n",
                k, d.tags_found, e.rms, e.max, es.rms, es.max);
    EXPECT_EQ(d.tags_found, 24);
    EXPECT_EQ(e.matched, 96);  // every detected id is a true id
    // Tags ~30-45 px wide, noise sigma 2 grey levels: AprilTag's edge fit reaches ~0.05 px;
    // 0.15 px RMS leaves margin while catching a half-pixel convention error.
    EXPECT_LT(e.rms, 0.15);
    EXPECT_LT(e.max, 0.5);
  }
}

TEST(Detect, AprilGridPartiallyOccluded) {
  const Board b = grid_board();
  const PinholeCamera cam = test_camera();
  const Rigid3 pose = facing_pose(b, 0.7, 0.2, 0.1, 0.0);
  cv::Mat img = test::render_board(b, cam, pose, 3, 2.0, 5);
  // An "arm" across the board, and the board partly out of the frame.
  cv::rectangle(img, cv::Rect(250, 0, 70, 480), cv::Scalar(150), cv::FILLED);
  cv::rectangle(img, cv::Rect(0, 0, 200, 480), cv::Scalar(0), cv::FILLED);
  BoardDetector det(b);
  const BoardDetection d = det.detect(img);
  const ErrorStats e = compare(d, test::true_corners(b, cam, pose));
  EXPECT_GT(d.tags_found, 4);
  EXPECT_LT(d.tags_found, 24);
  EXPECT_EQ(e.matched, static_cast<int>(d.corners.size()));
  EXPECT_LT(e.max, 0.5);
  // Nothing on a blank image.
  EXPECT_TRUE(det.detect(cv::Mat(480, 640, CV_8U, cv::Scalar(128))).empty());
}

TEST(Detect, CheckerboardOrientationFromLayout) {
  BoardSpec s;
  s.type = BoardType::checkerboard, s.inner_cols = 9, s.inner_rows = 6, s.square_size_m = 0.025;
  const Board b = Board::from_spec(s);
  const PinholeCamera cam = test_camera();
  BoardDetector det(b);
  // In-plane rolls around the full circle: the corner order must follow the board, not the image.
  for (double roll : {0.0, 1.6, 3.14159, 4.7, 0.5}) {
    const Rigid3 pose = facing_pose(b, 0.55, 0.2, -0.15, roll);
    const cv::Mat img = test::render_board(b, cam, pose, 4, 2.0, 7);
    const BoardDetection d = det.detect(img);
    const ErrorStats e = compare(d, test::true_corners(b, cam, pose));
    std::printf("checkerboard roll %.2f: %zu corners, RMS %.3f px (max %.3f)\n", roll, d.corners.size(), e.rms, e.max);
    ASSERT_EQ(d.corners.size(), 54u) << "roll " << roll;
    EXPECT_LT(e.max, 0.5) << "roll " << roll;  // a wrong orientation would be off by many squares
    EXPECT_LT(e.rms, 0.15) << "roll " << roll;
  }
}

TEST(Detect, OpenCvDocPhotos) {
  const fs::path dir = "/usr/share/doc/opencv-doc/examples/data";
  if (!fs::exists(dir / "left01.jpg")) GTEST_SKIP() << "opencv-doc not installed";
  BoardSpec s;
  s.type = BoardType::checkerboard, s.inner_cols = 9, s.inner_rows = 6, s.square_size_m = 0.025;
  BoardDetector det(Board::from_spec(s));
  int found = 0;
  for (int i = 1; i <= 14; ++i) {
    const fs::path p = dir / fmt::format("left{:02d}.jpg", i);
    if (!fs::exists(p)) continue;  // left10 is not shipped
    if (det.detect(read_image(p)).corners.size() == 54) ++found;
  }
  EXPECT_GE(found, 12);
}
