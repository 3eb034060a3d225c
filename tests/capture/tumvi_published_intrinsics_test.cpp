// The six TUM VI calibration frames of tests/capture/data/aprilgrid (1024 x
// 1024, 16-bit originals) calibrated with our OCamCalib calibrator and compared
// with the intrinsics TUM VI publishes for the same camera: its Kalibr camchain
// (pinhole + equidistant = Kannala-Brandt, k1..k4), copied with every digit in
// public repositories (the data folder's README names the copy, path and commit).
//
// The published calibration is for the dataset's 512 x 512 images. The photos
// are the 1024 x 1024 version of the same sensor; the 512 images are its 2 x 2
// downsampling, so pixel centres map as u_1024 = 2 u_512 + 0.5 (both in
// OpenCV's convention, the centre of the top-left pixel at (0, 0): a 2 x 2
// block of 1024 pixels with centres 2u and 2u + 1 becomes the 512 pixel u).
// Kalibr, like OpenCV, puts pixel centres at integer coordinates, and our
// OCamCamera is fitted to OpenCV-convention corners (capture/ocam_calibration.h),
// so no other offset applies. Which camera: TUM VI has two (cam0 left, cam1
// right) and the source does not say; both published models are compared and
// the distortion centre decides (cam0's principal point at 1024 is
// (510.36, 514.29), cam1's (505.70, 510.33)).
//
// The comparison: a grid of ray directions, 1 degree apart in the
// equidistant plane (theta cos phi, theta sin phi), out to the largest angle
// from the axis at which a board corner was observed, projected with both
// models; and the rays through every corner of the six posed boards (the
// region the photos constrain).
#include <algorithm>
#include <cmath>
#include <filesystem>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "capture/board.h"
#include "capture/fisheye_images.h"
#include "tests/test_paths.h"

using namespace egocap;
using namespace egocap::capture;
namespace fs = std::filesystem;

namespace {

/// Kannala-Brandt (Kalibr's pinhole + equidistant, OpenCV's cv::fisheye):
///   theta = atan2(|(X, Y)|, Z),  theta_d = theta (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸),
///   u = fx theta_d X / |(X, Y)| + cx,  v = fy theta_d Y / |(X, Y)| + cy.
/// OpenCV camera frame and pixels. On the axis: (cx, cy).
struct KannalaBrandt {
  double fx, fy, cx, cy, k1, k2, k3, k4;

  Vec2 project(const Vec3& p) const {
    const double r = std::hypot(p.x(), p.y());
    if (r == 0) return {cx, cy};
    const double th = std::atan2(r, p.z()), t2 = th * th;
    const double thd = th * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))));
    return {fx * thd * p.x() / r + cx, fy * thd * p.y() / r + cy};
  }
  /// The same camera's model for images downsampled 2 x 2 -> upsampled: u' = 2u + 0.5.
  KannalaBrandt at_double_resolution() const { return {2 * fx, 2 * fy, 2 * cx + 0.5, 2 * cy + 0.5, k1, k2, k3, k4}; }
};

// TUM VI's published camchain, 512 x 512 (tests/capture/data/aprilgrid/README.md: the copy used).
constexpr KannalaBrandt kTumViCam0_512{190.97847715128717,    190.9733070521226,      254.93170605935475,
                                       256.8974428996504,     0.0034823894022493434,  0.0007150348452162257,
                                       -0.0020532361418706202, 0.00020293673591811182};
constexpr KannalaBrandt kTumViCam1_512{190.44236969414825,  190.4344384721956,    252.59949716835982,
                                       254.91723064636983,  0.0034003170790442797, 0.001766278153469831,
                                       -0.00266312569781606, 0.0003299517423931039};

struct Diff {
  double median_px = 0, p90_px = 0, max_px = 0;
  size_t n = 0;
};

Diff compare(const OCamCamera& ocam, const KannalaBrandt& kb, const std::vector<Vec3>& rays) {
  std::vector<double> d;
  for (const Vec3& r : rays)
    if (const auto uv = ocam.project(r)) d.push_back((*uv - kb.project(r)).norm());
  std::sort(d.begin(), d.end());
  if (d.empty()) return {};
  return {d[d.size() / 2], d[d.size() * 9 / 10], d.back(), d.size()};
}

}  // namespace

TEST(TumViPublishedIntrinsics, OCamFitMatchesTheCamchain) {
  const fs::path dir = fs::path(EGOCAP_SOURCE_DIR) / "tests/capture/data/aprilgrid";
  std::vector<CalibrationFrame> frames;
  for (const char* f : {"tumvi_1520525725372653511.jpg", "tumvi_a.jpg", "tumvi_r45.jpg", "tumvi_right.jpg",
                        "tumvi_top.jpg", "tumvi_top_right.jpg"}) {
    frames.push_back({f, cv::imread((dir / f).string(), cv::IMREAD_GRAYSCALE)});
    ASSERT_FALSE(frames.back().gray.empty()) << f;
    ASSERT_EQ(frames.back().gray.cols, 1024) << f;  // the published model is scaled to this size
    ASSERT_EQ(frames.back().gray.rows, 1024) << f;
  }
  const Board board = Board::from_kalibr_yaml(
      "target_type: 'aprilgrid'\ntagCols: 6\ntagRows: 6\ntagSize: 0.088\ntagSpacing: 0.3\n", "april_6x6.yaml");
  const FisheyeCalibrationResult run = calibrate_fisheye_frames(frames, board);
  const OCamCamera& cam = run.result.camera;
  const OCamCalibrationResult& rep = run.result;
  ASSERT_EQ(rep.num_used_images, 6);
  const double max_angle = rep.observed_max_angle_rad;

  // Rays: the grid over the observed field of view, and the posed boards' corners.
  std::vector<Vec3> grid, boards;
  const double step = M_PI / 180.0;
  const int n = static_cast<int>(std::floor(max_angle / step));
  for (int i = -n; i <= n; ++i)
    for (int j = -n; j <= n; ++j) {
      const double a = i * step, b = j * step, th = std::hypot(a, b);
      if (th > max_angle) continue;
      const double phi = std::atan2(b, a);
      grid.emplace_back(std::sin(th) * std::cos(phi), std::sin(th) * std::sin(phi), std::cos(th));
    }
  for (const OCamImageResult& im : rep.images) {
    if (!im.used) continue;
    for (const Vec3& p : board.corner_points()) {
      const Vec3 x = im.cam_from_board * p;
      if (std::atan2(std::hypot(x.x(), x.y()), x.z()) <= max_angle) boards.push_back(x);
    }
  }

  const KannalaBrandt cam0 = kTumViCam0_512.at_double_resolution(), cam1 = kTumViCam1_512.at_double_resolution();
  const Diff g0 = compare(cam, cam0, grid), b0 = compare(cam, cam0, boards);
  const Diff g1 = compare(cam, cam1, grid), b1 = compare(cam, cam1, boards);
  std::printf("OCam fit: RMS %.3f px, centre (u %.2f, v %.2f), observed to %.1f deg from the axis\n", rep.rms_px,
              cam.yc, cam.xc, rep.observed_max_angle_rad * 180 / M_PI);
  std::printf("TUM VI cam0 at 1024: principal point (%.2f, %.2f); cam1 (%.2f, %.2f)\n", cam0.cx, cam0.cy, cam1.cx,
              cam1.cy);
  // The pixel convention, checked: scaled without the half-pixel shift (u_1024 = 2 u_512) the
  // published model moves 0.5 px along both axes and agrees less.
  KannalaBrandt cam0_no_shift = cam0;
  cam0_no_shift.cx -= 0.5, cam0_no_shift.cy -= 0.5;
  const Diff g0n = compare(cam, cam0_no_shift, grid), b0n = compare(cam, cam0_no_shift, boards);
  for (const auto& [name, g, b] : {std::tuple{"cam0", g0, b0}, std::tuple{"cam1", g1, b1},
                                   std::tuple{"cam0 scaled as 2u (no +0.5)", g0n, b0n}})
    std::printf("vs TUM VI %s: grid (%zu rays) median %.3f p90 %.3f max %.3f px; board corners (%zu) median %.3f "
                "p90 %.3f max %.3f px\n",
                name, g.n, g.median_px, g.p90_px, g.max_px, b.n, b.median_px, b.p90_px, b.max_px);

  ASSERT_GT(g0.n, 1000u);
  ASSERT_GT(b0.n, 500u);
  // The camera is cam0: its model is the nearer one everywhere.
  EXPECT_LT(g0.median_px, g1.median_px);
  EXPECT_LT(b0.median_px, b1.median_px);
  EXPECT_LT(g0.median_px, g0n.median_px);
  // Measured against cam0: grid median 0.328, p90 0.676, max 2.182 px (the max at the grid's rim,
  // 91 deg from the axis, where only tumvi_top_right's and tumvi_top's corners constrain the fit);
  // board corners median 0.324, max 1.514 px. Bounds about 1.25x those; cam1 is 6 px off. (The
  // degree-4 polynomial, OCamCalib's default, is what limits it at the rim: with pol_degree 5 the
  // same corners fit to 0.111 px RMS, max 0.94 px from cam0, median 0.41 px.)
  EXPECT_LT(g0.median_px, 0.4);
  EXPECT_LT(g0.max_px, 2.8);
  EXPECT_LT(b0.median_px, 0.4);
  EXPECT_LT(b0.max_px, 2.0);
}
