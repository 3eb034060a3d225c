// Kalibr AprilGrids (6x6 tag36h11, 2-bit border, spacing 0.3, corner squares)
// in real photographs from public repositories (tests/capture/data/aprilgrid/
// README.md: sources, commits, licences): TUM VI and EuRoC calibration frames,
// a grid on a monitor, phone photos. Against OpenCV's aruco (the same
// dictionary, 2 border bits, default parameters, its CORNER_REFINE_SUBPIX) on
// the same photos, and the counts the source's own tests state.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <map>

#include <gtest/gtest.h>
#include <opencv2/aruco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "capture/board.h"
#include "capture/detect.h"
#include "capture/fisheye_images.h"
#include "tests/test_paths.h"

using namespace egocap;
namespace fs = std::filesystem;

namespace {

const fs::path kDir = fs::path(EGOCAP_SOURCE_DIR) / "tests/capture/data/aprilgrid";

struct Photo {
  const char* file;
  int tag_rows;       // a grid that holds every id the photo shows
  int stated;         // tags the source's test expects (0: none stated)
  int min_tags;       // ours as measured (regression floor)
  bool one_6x6_grid;  // the whole photo shows one 6x6 grid (for the layout check)
  double layout_px;   // bound on the layout check's median residual (fisheye frames bend the homography)
};

// Stated counts: the data folder's README (the sources' own tests).
// Our counts, measured: every photo's count or more than before the upsampled
// pass and the saddle search (TUM VI right 23 -> 36, top 20 -> 32, top-right
// 22 -> 35, EuRoC 35 -> 36). tumvi_top's 4 missing tags are its top row at the
// image's edge, squeezed to 1.2-1.5 px per bit.
// Layout bounds: measured median residuals 0.11-0.29 px (phone photos, near-pinhole) and 1.5-9.2 px
// (TUM VI / EuRoC: lens distortion, largest with the rim tags of tumvi_top); a wrong tag numbering
// or corner order moves most corners by a tag, 20-90 px. On the TUM VI frames the stronger
// layout check is their OCam calibration below (every corner within 1.5 px of the fitted model).
const Photo kPhotos[] = {
    {"tumvi_1520525725372653511.jpg", 6, 0, 36, true, 12.0},
    {"tumvi_a.jpg", 6, 36, 36, true, 12.0},
    {"tumvi_r45.jpg", 6, 36, 36, true, 12.0},
    {"tumvi_right.jpg", 6, 36, 36, true, 12.0},
    {"tumvi_top.jpg", 6, 36, 32, true, 12.0},
    {"tumvi_top_right.jpg", 6, 0, 35, true, 12.0},
    {"euroc.jpg", 6, 36, 36, true, 12.0},
    {"iphone_monitor.jpg", 11, 66, 66, false, 0},
    {"two_boards.jpg", 12, 72, 72, false, 0},
    {"phone_000.jpg", 6, 0, 36, true, 1.0},
    {"phone_001.jpg", 6, 0, 36, true, 1.0},
    {"phone_002.jpg", 6, 0, 36, true, 1.0},
    {"phone_003.jpg", 6, 36, 36, true, 1.0},
    {"phone_004.jpg", 6, 0, 21, true, 1.0},
};

Board kalibr_grid(int rows) {
  return Board::from_kalibr_yaml(
      "target_type: 'aprilgrid'\ntagCols: 6\ntagRows: " + std::to_string(rows) + "\ntagSize: 0.088\ntagSpacing: 0.3\n",
      "april_6x" + std::to_string(rows) + ".yaml");
}

}  // namespace

TEST(AprilGridPhotos, TagsAndCornersAgainstAruco) {
  const cv::Ptr<cv::aruco::Dictionary> dict = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_APRILTAG_36h11);
  int total_ours = 0, total_ref = 0, total_at3 = 0;
  double t_ours = 0, t_ref = 0, t_at3 = 0;
  std::vector<double> all_err;
  for (const Photo& ph : kPhotos) {
    const cv::Mat grey = cv::imread((kDir / ph.file).string(), cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(grey.empty()) << ph.file;
    const Board board = kalibr_grid(ph.tag_rows);
    // Reference: aruco as a user would call it, with its own sub-pixel refinement.
    const cv::Ptr<cv::aruco::DetectorParameters> prm = cv::aruco::DetectorParameters::create();
    prm->markerBorderBits = 2;
    prm->cornerRefinementMethod = cv::aruco::CORNER_REFINE_SUBPIX;
    std::vector<std::vector<cv::Point2f>> ref_c;
    std::vector<int> ref_ids;
    auto t0 = std::chrono::steady_clock::now();
    cv::aruco::detectMarkers(grey, dict, ref_c, ref_ids, prm);
    auto t1 = std::chrono::steady_clock::now();
    BoardDetector det(board);
    const BoardDetection d = det.detect(grey);
    auto t2 = std::chrono::steady_clock::now();
    // AprilTag 3 on the same photo (its 1-bit family layout): Kalibr's touching squares defeat it.
    BoardSpec one = board.spec();
    one.border_bits = 1, one.corner_squares = false;
    BoardDetector at3(Board::from_spec(one));
    const int n_at3 = at3.detect(grey).tags_found;
    auto t3 = std::chrono::steady_clock::now();
    t_ref += std::chrono::duration<double>(t1 - t0).count();
    t_ours += std::chrono::duration<double>(t2 - t1).count();
    t_at3 += std::chrono::duration<double>(t3 - t2).count();
    std::map<int, std::array<Vec2, 4>> ref;  // board.h corner order
    for (size_t i = 0; i < ref_ids.size(); ++i)
      if (board.tag_corner_ids(ref_ids[i]))
        for (int k = 0; k < 4; ++k)  // aruco's corner order to board.h's (capture/detect.cpp aruco_candidates)
          ref[ref_ids[i]][static_cast<size_t>(k)] = Vec2(ref_c[i][(5 - k) % 4].x, ref_c[i][(5 - k) % 4].y);
    std::vector<double> err;
    for (const auto& c : d.corners) {
      const auto it = ref.find(c.corner_id / 4 + board.spec().first_id);
      if (it != ref.end()) err.push_back((c.uv_px - it->second[static_cast<size_t>(c.corner_id % 4)]).norm());
    }
    std::sort(err.begin(), err.end());
    const double med = err.empty() ? 0 : err[err.size() / 2];
    all_err.insert(all_err.end(), err.begin(), err.end());
    // Layout check on the whole-grid photos: a homography from the board's
    // corner points (Kalibr numbering, corner order) to our corners. Phone
    // photos are near-pinhole; the fisheye frames bend it by pixels, a wrong
    // id or corner order would put corners a tag (tens of px) off.
    double h_med = 0;
    if (ph.one_6x6_grid && d.corners.size() >= 16) {
      std::vector<cv::Point2f> src, dst;
      for (const auto& c : d.corners) {
        const Vec3 p = *board.corner_point(c.corner_id);
        src.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()));
        dst.emplace_back(static_cast<float>(c.uv_px.x()), static_cast<float>(c.uv_px.y()));
      }
      const cv::Mat H = cv::findHomography(src, dst, cv::RANSAC, 8.0);
      ASSERT_FALSE(H.empty()) << ph.file;
      std::vector<cv::Point2f> proj;
      cv::perspectiveTransform(src, proj, H);
      std::vector<double> r;
      for (size_t i = 0; i < proj.size(); ++i) r.push_back(cv::norm(proj[i] - dst[i]));
      std::sort(r.begin(), r.end());
      h_med = r[r.size() / 2];
      EXPECT_LT(h_med, ph.layout_px) << ph.file << ": corners do not follow the board's layout";
    }
    std::printf("%-31s %4dx%-4d aruco %2zu  ours %2d (%+3d)  stated %2d  AprilTag3 %2d  corners vs aruco median %.3f "
                "px (%zu)  layout residual median %.2f px\n",
                ph.file, grey.cols, grey.rows, ref.size(), d.tags_found, d.tags_found - static_cast<int>(ref.size()),
                ph.stated, n_at3, med, err.size(), h_med);
    total_ours += d.tags_found, total_ref += static_cast<int>(ref.size()), total_at3 += n_at3;
    EXPECT_GE(d.tags_found, static_cast<int>(ref.size()) - 1) << ph.file;
    EXPECT_GE(d.tags_found, ph.min_tags) << ph.file;
    EXPECT_LE(d.tags_found, board.num_tags()) << ph.file;
    if (!err.empty()) {
      EXPECT_LE(med, 0.3) << ph.file;
    }
  }
  std::sort(all_err.begin(), all_err.end());
  std::printf("all photos: aruco %d tags in %.0f ms, ours %d in %.0f ms, AprilTag 3 %d in %.0f ms; corners vs aruco "
              "median %.3f px, p90 %.3f px\n",
              total_ref, 1e3 * t_ref, total_ours, 1e3 * t_ours, total_at3, 1e3 * t_at3,
              all_err[all_err.size() / 2], all_err[all_err.size() * 9 / 10]);
  EXPECT_GE(total_ours, total_ref);
}

// The six TUM VI frames (one fisheye camera, 1024 x 1024) calibrated with
// `calibrate fisheye`'s entry point on their Kalibr grid: every frame used, a
// sub-pixel fit with no corner off the fitted model, the centre near the image
// centre. (Against the dataset's published intrinsics, another model:
// tests/capture/tumvi_published_intrinsics_test.cpp.)
TEST(AprilGridPhotos, TumViFramesCalibrateTheFisheye) {
  std::vector<CalibrationFrame> frames;
  for (const char* f : {"tumvi_1520525725372653511.jpg", "tumvi_a.jpg", "tumvi_r45.jpg", "tumvi_right.jpg",
                        "tumvi_top.jpg", "tumvi_top_right.jpg"})
    frames.push_back({f, cv::imread((kDir / f).string(), cv::IMREAD_GRAYSCALE)});
  const FisheyeCalibrationRun run = calibrate_fisheye_frames(frames, kalibr_grid(6));
  const OCamCalibrationReport& r = run.result.report;
  std::printf("TUM VI frames: board in %d of %d, %d used, %d corners, RMS %.3f px, centre row %.1f col %.1f\n",
              run.num_detected, run.num_frames, r.num_used_images, r.num_points, r.rms_px, run.result.camera.xc,
              run.result.camera.yc);
  for (const OCamImageReport& im : r.images)
    std::printf("  %-30s %3d corners, RMS %.3f px, max %.3f px, to %.1f deg\n", im.image_name.c_str(), im.num_corners,
                im.rms_px, im.max_error_px, im.max_angle_rad * 180 / M_PI);
  EXPECT_EQ(run.num_detected, 6);
  EXPECT_EQ(r.num_used_images, 6);
  // Measured 0.150 px over 842 corners (centre row 514.5, col 510.3); every image's largest
  // residual 0.26-1.16 px, the largest at 88 deg from the axis (tumvi_top_right). A corner put on
  // the wrong saddle (the neighbouring tag's, across a corner square) would be 5-10 px off.
  EXPECT_LT(r.rms_px, 0.2);
  for (const OCamImageReport& im : r.images) EXPECT_LT(im.max_error_px, 1.5) << im.image_name;
  EXPECT_NEAR(run.result.camera.xc, 511.5, 20.0);
  EXPECT_NEAR(run.result.camera.yc, 511.5, 20.0);
}
