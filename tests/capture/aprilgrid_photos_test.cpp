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
using namespace egocap::capture;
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
// pass, the saddle search and the recovery of tags with two measured corners
// and blurred bits (TUM VI right 23 -> 36, top 20 -> 36, top-right 22 -> 36,
// EuRoC 35 -> 36). tumvi_top's top row lies at the image's edge, squeezed to
// 1.2-1.5 px per bit: its upper corners are not reported (the saddle window
// leaves the image).
// Layout bounds: measured median residuals 0.11-0.29 px (phone photos, near-pinhole) and 1.5-9.2 px
// (TUM VI / EuRoC: lens distortion, largest with the rim tags of tumvi_top); a wrong tag numbering
// or corner order moves most corners by a tag, 20-90 px. On the TUM VI frames the stronger
// layout check is their OCam calibration below (every corner within 1.5 px of the fitted model).
const Photo kPhotos[] = {
    {"tumvi_1520525725372653511.jpg", 6, 0, 36, true, 12.0},
    {"tumvi_a.jpg", 6, 36, 36, true, 12.0},
    {"tumvi_r45.jpg", 6, 36, 36, true, 12.0},
    {"tumvi_right.jpg", 6, 36, 36, true, 12.0},
    {"tumvi_top.jpg", 6, 36, 36, true, 12.0},
    {"tumvi_top_right.jpg", 6, 0, 36, true, 12.0},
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
        for (int k = 0; k < 4; ++k)  // aruco's corner order to board.h's (capture/aprilgrid_detector.cpp aruco_candidates)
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
    if (ph.stated > 0) {
      EXPECT_NEAR(d.tags_found, ph.stated, 1) << ph.file << ": the source's tests state " << ph.stated;
    }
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
  const FisheyeCalibrationResult run = calibrate_fisheye_frames(frames, kalibr_grid(6));
  const OCamCalibrationResult& r = run.result;
  std::printf("TUM VI frames: board in %d of %d, %d used, %d corners, RMS %.3f px, centre row %.1f col %.1f\n",
              run.num_detected, run.num_frames, r.num_used_images, r.num_points, r.rms_px, run.result.camera.xc,
              run.result.camera.yc);
  for (const OCamImageResult& im : r.images)
    std::printf("  %-30s %3d corners, RMS %.3f px, max %.3f px, to %.1f deg\n", im.image_name.c_str(), im.num_corners,
                im.rms_px, im.max_error_px, im.max_angle_rad * 180 / M_PI);
  EXPECT_EQ(run.num_detected, 6);
  EXPECT_EQ(r.num_used_images, 6);
  // Measured 0.178 px over 860 corners (centre row 514.5, col 510.2); every image's largest
  // residual 0.28-1.63 px, the largest at 91 deg from the axis (tumvi_top_right), where the
  // degree-4 polynomial bends least well (degree 5: RMS 0.111 px). A corner put on the wrong
  // saddle (the neighbouring tag's, across a corner square) would be 5-10 px off.
  EXPECT_LT(r.rms_px, 0.21);
  for (const OCamImageResult& im : r.images) EXPECT_LT(im.max_error_px, 2.0) << im.image_name;
  EXPECT_NEAR(run.result.camera.xc, 511.5, 20.0);
  EXPECT_NEAR(run.result.camera.yc, 511.5, 20.0);
}

// The layout recovery adds only tags that read as printed where the layout
// puts them. phone_003 (all 36 found; aruco alone finds 31) doctored: tag 14
// painted over with the paper's white, tag 27 blurred past reading (Gaussian,
// σ = 1.5 bits), tag 8's image warped onto tag 21's place (a wrong code where
// 21 belongs). None of 14, 21, 27 may be reported, and no reported corner may
// move from where the untouched photo has it (a tag at another tag's place).
TEST(AprilGridPhotos, RecoveryKeepsOnlyTagsThatReadAsPrinted) {
  const cv::Mat photo = cv::imread((kDir / "phone_003.jpg").string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(photo.empty());
  const Board board = kalibr_grid(6);
  const BoardDetection before = BoardDetector(board).detect(photo);
  ASSERT_EQ(before.tags_found, 36);
  std::map<int, std::array<cv::Point2f, 4>> quad;  // tag index -> its 4 corners, board.h order
  std::map<int, Vec2> where;                        // corner id -> px in the untouched photo
  for (const CornerObservation& c : before.corners) {
    quad[c.corner_id / 4][static_cast<size_t>(c.corner_id % 4)] =
        cv::Point2f(static_cast<float>(c.uv_px.x()), static_cast<float>(c.uv_px.y()));
    where[c.corner_id] = c.uv_px;
  }
  ASSERT_EQ(quad.size(), 36u);
  cv::Mat doctored = photo.clone();
  const auto mask_of = [&](int tag) {
    cv::Mat m = cv::Mat::zeros(photo.size(), CV_8U);
    std::vector<cv::Point> poly;
    for (const cv::Point2f& p : quad[tag]) poly.emplace_back(cvRound(p.x), cvRound(p.y));
    cv::fillConvexPoly(m, poly, 255);
    cv::dilate(m, m, cv::Mat(), cv::Point(-1, -1), 1);  // the tag's outer edge too
    return m;
  };
  // 14: white paper (the 95th percentile of the photo's grey levels).
  std::vector<uint8_t> px(photo.datastart, photo.dataend);
  std::nth_element(px.begin(), px.begin() + static_cast<long>(px.size() * 95 / 100), px.end());
  doctored.setTo(px[px.size() * 95 / 100], mask_of(14));
  // 27: blurred (σ 1.5 bits of its side).
  const double side_px = cv::norm(quad[27][0] - quad[27][1]);
  cv::Mat blurred;
  cv::GaussianBlur(photo, blurred, cv::Size(), 1.5 * side_px / board.tag_black_bits());
  blurred.copyTo(doctored, mask_of(27));
  // 21: tag 8's image, warped onto 21's corners (same corner order: the same orientation).
  const cv::Mat H = cv::getPerspectiveTransform(quad[8].data(), quad[21].data());
  cv::Mat moved;
  cv::warpPerspective(photo, moved, H, photo.size(), cv::INTER_LINEAR);
  moved.copyTo(doctored, mask_of(21));

  const BoardDetection after = BoardDetector(board).detect(doctored);
  std::map<int, int> corners_of;
  double worst_move = 0;
  for (const CornerObservation& c : after.corners) {
    ++corners_of[c.corner_id / 4];
    const auto it = where.find(c.corner_id);
    if (it != where.end()) worst_move = std::max(worst_move, (c.uv_px - it->second).norm());
  }
  const auto reported = [&](int tag) { return corners_of.count(tag) ? corners_of.at(tag) : 0; };
  std::printf("phone_003 doctored: %d tags (14, 21, 27 changed), reported: 8 %d, 14 %d, 21 %d, 27 %d corners; "
              "largest move of a reported corner %.3f px\n",
              after.tags_found, reported(8), reported(14), reported(21), reported(27), worst_move);
  EXPECT_EQ(reported(14), 0);
  EXPECT_EQ(reported(21), 0);
  EXPECT_EQ(reported(27), 0);
  // A corner shared with a doctored tag's neighbourhood can shift by the
  // blur's reach; a misplaced tag would move its corners a tag or more (> 40 px here).
  EXPECT_LT(worst_move, 2.0);
  EXPECT_GE(after.tags_found, 32);  // 36 less the three, less at most tag 8 (seen twice: dropped)
}
