// Prediction-guided checkerboard corners (capture/detect.h
// refine_predicted_corners, capture/track.h predict_board_corners /
// solve_with_guided_corners): boards that findChessboardCornersSB cannot
// report (partly outside the image, under an occluder, strongly
// foreshortened) against the true corner positions, a cropped real photo
// against the full detection, and the tracker's multi-view gain on synth's
// checkerboard studio session (seed 2) against truth.
#include <filesystem>
#include <map>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "capture/detect.h"
#include "capture/track.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/camera_io.h"
#include "core/json_io.h"
#include "testing/pinhole_board_render.h"
#include "tests/capture/synth_util.h"

using namespace egocap;
using namespace egocap::capture;
namespace fs = std::filesystem;

namespace {

// synth's checkerboard rig board (synth/session_synth.cpp rig_board_spec).
Board rig_checkerboard() {
  BoardSpec s;
  s.type = BoardType::checkerboard, s.inner_cols = 5, s.inner_rows = 4, s.square_size_m = 0.07, s.margin_m = 0.03;
  return Board::from_spec(s);
}

StaticView test_view() {
  PinholeCamera c;
  c.width = 640, c.height = 480, c.fx = c.fy = 800, c.cx = 319.5, c.cy = 239.5;
  return {"cam", c, Rigid3::identity()};
}

// Board centre at `centre_cam` in the camera frame, front towards the camera, turned about the board's y axis.
Rigid3 pose_in_front(const Board& b, const Vec3& centre_cam, double yaw_rad, double roll_rad) {
  const Mat3 R = (Eigen::AngleAxisd(yaw_rad, Vec3::UnitY()) * Eigen::AngleAxisd(roll_rad, Vec3::UnitZ())).toRotationMatrix();
  return Rigid3(R, centre_cam - R * b.centre_m());
}

std::map<int, Vec2> truth_map(const Board& b, const StaticView& v, const Rigid3& cam_from_board) {
  std::map<int, Vec2> m;
  for (const auto& [id, uv] : test::true_corners(b, v.camera, cam_from_board)) m[id] = uv;
  return m;
}

// The prediction a pose from other views would give: the true pose moved by 1.5 mm and 0.1 degree
// (a single view's PnP at 1-2 m is off by about that much).
Rigid3 perturbed(const Rigid3& p) {
  return Rigid3::from_rotation_vector(Vec3(0, deg_to_rad(0.1), 0), Vec3(0.0015, -0.001, 0.0005)) * p;
}

}  // namespace

// A board partly outside the image and partly under an occluder (a flat
// skin-grey patch, as an arm would be): SB finds nothing; the guided corners
// are exactly the visible ones, at their true positions.
TEST(GuidedCorners, PartialAndOccludedBoardAgainstTruth) {
  const Board b = rig_checkerboard();
  const StaticView v = test_view();
  // Centre near the right image edge: the rightmost column of corners falls outside.
  const Rigid3 pose = pose_in_front(b, Vec3(0.3, 0.02, 1.0), 0.35, 0.0);
  cv::Mat img = test::render_board(b, v.camera, pose, 4, 2.0, 11);
  const std::map<int, Vec2> truth = truth_map(b, v, pose);
  // Occluder: a vertical band over the second inner column of corners.
  const Vec2 c1 = truth.at(1), c7 = truth.at(b.spec().inner_cols + 1);
  const cv::Rect band(static_cast<int>(std::min(c1.x(), c7.x())) - 8, 0, 16, img.rows);
  img(band).setTo(cv::Scalar(150));
  BoardDetector det(b);
  EXPECT_TRUE(det.detect(img).empty()) << "SB should not find a partial board";

  GuidedCornerStats st;
  const auto pred = predict_board_corners(b, v, perturbed(pose));
  ASSERT_EQ(pred.size(), 20u);
  const auto got = refine_predicted_corners(img, b, pred, {}, &st);
  std::printf("partial + occluded: %d predicted, %d accepted, %d outside, %d shifted, %d low contrast, %d asymmetric\n",
              st.predicted, st.accepted, st.outside, st.shifted, st.low_contrast, st.asymmetric);
  // Corners clearly visible: 0.8 of a square's side inside the image and
  // from the band (the checks sample up to 0.65 of a square along each axis).
  int visible = 0;
  double sum2 = 0, max_err = 0;
  for (const auto& p : pred) {
    const Vec2 uv = truth.at(p.corner_id);
    const double side = 0.8 * std::max(p.step_x_px.norm(), p.step_y_px.norm());
    const bool inside = uv.x() > side && uv.x() < img.cols - side && uv.y() > side && uv.y() < img.rows - side;
    const bool hidden = uv.x() > band.x - side && uv.x() < band.x + band.width + side;
    visible += inside && !hidden;
  }
  for (const auto& c : got) {
    const Vec2 t = truth.at(c.corner_id);
    EXPECT_FALSE(t.x() > band.x - 1 && t.x() < band.x + band.width + 1) << "corner " << c.corner_id << " is under the occluder";
    EXPECT_LT(t.x(), img.cols - 2.0) << "corner " << c.corner_id << " is outside the image";
    const double e = (c.uv_px - t).norm();
    sum2 += e * e, max_err = std::max(max_err, e);
  }
  const double rms = got.empty() ? 0 : std::sqrt(sum2 / static_cast<double>(got.size()));
  std::printf("  %zu corners kept of %d clearly visible; error vs truth RMS %.3f px, max %.3f px\n", got.size(), visible, rms,
              max_err);
  EXPECT_GE(static_cast<int>(got.size()), visible);  // every clearly visible corner is kept
  EXPECT_GE(st.outside, 4);                            // the column outside the image
  EXPECT_GE(st.low_contrast + st.asymmetric + st.shifted, 4);  // the column under the band
  // Noise sigma 2 on a 30/220 board: the saddle fit measured 0.03-0.05 px RMS here;
  // findChessboardCornersSB + cornerSubPix gives 0.05-0.15 px on whole boards (detect_test).
  EXPECT_LT(rms, 0.1);
  EXPECT_LT(max_err, 0.3);
}

// A strongly foreshortened board (turned 65 degrees, the 40-60 degree views
// of synth's studio that SB misses): the grid-shaped window keeps the corner
// accurate where cv::cornerSubPix's square window reaches the neighbouring
// edges. Both start from the true positions.
TEST(GuidedCorners, ForeshortenedBoardBeatsSquareWindow) {
  const Board b = rig_checkerboard();
  const StaticView v = test_view();
  struct Result {
    int accepted = 0;
    double spacing = 1e9, ours = 0, sub = 0;
  };
  const auto measure = [&](double yaw_deg, double roll, double tilt) {
    const Rigid3 pose = Rigid3::from_rotation_vector(Vec3(tilt, 0, 0), Vec3::Zero()) *
                        pose_in_front(b, Vec3(0.0, 0.0, 2.6), deg_to_rad(yaw_deg), roll);
    const cv::Mat img = test::render_board(b, v.camera, pose, 4, 2.0, 5);
    const std::map<int, Vec2> truth = truth_map(b, v, pose);
    const auto pred = predict_board_corners(b, v, pose);
    GuidedCornerStats st;
    const auto got = refine_predicted_corners(img, b, pred, {}, &st);
    Result r;
    r.accepted = st.accepted;
    double ours2 = 0, sub2 = 0;
    for (const auto& p : pred) {
      const double det = std::abs(p.step_x_px.x() * p.step_y_px.y() - p.step_x_px.y() * p.step_y_px.x());
      r.spacing = std::min(r.spacing, det / std::max(p.step_x_px.norm(), p.step_y_px.norm()));
    }
    for (const auto& c : got) {
      const Vec2 t = truth.at(c.corner_id);
      std::vector<cv::Point2f> pt{cv::Point2f(static_cast<float>(t.x()), static_cast<float>(t.y()))};
      // The full detection's window rule: 0.35 x the corner spacing, 2..5 px.
      const auto& p = *std::find_if(pred.begin(), pred.end(), [&](const PredictedCorner& q) { return q.corner_id == c.corner_id; });
      const int w = std::clamp(static_cast<int>(0.35 * std::min(p.step_x_px.norm(), p.step_y_px.norm())), 2, 5);
      cv::cornerSubPix(img, pt, cv::Size(w, w), cv::Size(-1, -1),
                       cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 40, 0.001));
      ours2 += (c.uv_px - t).squaredNorm();
      sub2 += (Vec2(pt[0].x, pt[0].y) - t).squaredNorm();
    }
    r.ours = got.empty() ? 0 : std::sqrt(ours2 / static_cast<double>(got.size()));
    r.sub = got.empty() ? 0 : std::sqrt(sub2 / static_cast<double>(got.size()));
    std::printf("turned %.0f deg, roll %.1f, tilt %.1f (grid-line spacing %.1f px): %d of 20 kept, RMS vs truth %.3f px "
                "(cornerSubPix from the truth %.3f px)\n",
                yaw_deg, roll, tilt, r.spacing, r.accepted, r.ours, r.sub);
    return r;
  };
  // Measured (noise sigma 2): 0.053-0.076 px where cornerSubPix gives
  // 0.054-0.133 px, and 0.142 px at 76 degrees with roll 0.8 (6.3 px grid-line
  // spacing) where cornerSubPix's square window reaches the next edges: 1.145 px.
  for (double yaw : {65.0, 72.0, 76.0})
    for (double roll : {0.5, 0.8}) {
      const Result r = measure(yaw, roll, 0.0);
      EXPECT_EQ(r.accepted, 20) << yaw << " " << roll;
      EXPECT_LT(r.ours, 0.2) << yaw << " " << roll;
      EXPECT_LT(r.ours, r.sub + 0.02) << yaw << " " << roll;
      if (yaw == 76.0 && roll == 0.8) {
        EXPECT_LT(r.ours, 0.5 * r.sub);
      }
    }
  const cv::Mat img = test::render_board(b, v.camera, pose_in_front(b, Vec3(0.0, 0.0, 2.6), deg_to_rad(65), 0.5), 4, 2.0, 5);
  const auto pred = predict_board_corners(b, v, pose_in_front(b, Vec3(0.0, 0.0, 2.6), deg_to_rad(65), 0.5));
  // Edge-on (spacing below min_spacing_px): nothing is refined.
  const Rigid3 edge_on = pose_in_front(b, Vec3(0.0, 0.0, 2.6), deg_to_rad(86), 0.0);
  GuidedCornerStats st2;
  EXPECT_TRUE(refine_predicted_corners(test::render_board(b, v.camera, edge_on, 4, 2.0, 6), b,
                                       predict_board_corners(b, v, edge_on), {}, &st2)
                  .empty());
  EXPECT_EQ(st2.too_small, 20);
  // The back of the board predicts nothing; AprilGrid boards and colour images are refused.
  EXPECT_TRUE(predict_board_corners(b, v, pose_in_front(b, Vec3(0, 0, 2.0), kPi, 0)).empty());
  BoardSpec ag;
  ag.rows = 2, ag.cols = 3, ag.tag_size_m = 0.14, ag.tag_spacing_m = 0.035;
  EXPECT_THROW(refine_predicted_corners(img, Board::from_spec(ag), pred), InputError);
  cv::Mat bgr;
  cv::cvtColor(img, bgr, cv::COLOR_GRAY2BGR);
  EXPECT_THROW(refine_predicted_corners(bgr, b, pred), InputError);
}

// A real photograph (opencv-doc left01.jpg, 9x6 board): the right part of
// the board cut off and a patch painted over two corners. SB finds nothing
// in the crop; corners predicted from a homography of the full image's
// detection, moved by 1 px, refine to within 0.2 px of that detection
// (SB + cornerSubPix on the whole board), and the painted ones are dropped.
TEST(GuidedCorners, CroppedOpenCvDocPhoto) {
  const fs::path file = "/usr/share/doc/opencv-doc/examples/data/left01.jpg";
  if (!fs::exists(file)) GTEST_SKIP() << "opencv-doc not installed";
  BoardSpec s;
  s.type = BoardType::checkerboard, s.inner_cols = 9, s.inner_rows = 6, s.square_size_m = 0.025;
  const Board b = Board::from_spec(s);
  const cv::Mat grey = to_grey8(read_image(file));
  BoardDetector det(b);
  const BoardDetection full = det.detect(grey);
  ASSERT_EQ(full.corners.size(), 54u);
  // Board plane (squares) -> image homography from the full detection.
  std::vector<cv::Point2f> plane, image;
  for (const auto& c : full.corners) {
    plane.emplace_back(static_cast<float>(c.corner_id % 9), static_cast<float>(c.corner_id / 9));
    image.emplace_back(static_cast<float>(c.uv_px.x()), static_cast<float>(c.uv_px.y()));
  }
  const cv::Mat H = cv::findHomography(plane, image, 0);
  const auto map = [&](double x, double y) {
    const cv::Mat p = H * (cv::Mat_<double>(3, 1) << x, y, 1.0);
    return Vec2(p.at<double>(0) / p.at<double>(2), p.at<double>(1) / p.at<double>(2));
  };
  // Crop: keep the columns left of the board's middle.
  double mid = 0;
  for (const auto& c : full.corners) mid += c.uv_px.x() / 54.0;
  cv::Mat crop = grey(cv::Rect(0, 0, static_cast<int>(mid), grey.rows)).clone();
  EXPECT_TRUE(det.detect(crop).empty()) << "SB should not find the cut board";
  // Paint over corners 0 and 10 (a flat patch of the image's mean grey).
  const double mean_grey = cv::mean(crop)[0];
  for (int id : {0, 10}) {
    const Vec2 p = full.corners[static_cast<size_t>(id)].uv_px;
    if (p.x() < crop.cols - 12) cv::circle(crop, cv::Point(static_cast<int>(p.x()), static_cast<int>(p.y())), 9, cv::Scalar(mean_grey), -1);
  }
  std::vector<PredictedCorner> pred;
  for (const auto& c : full.corners) {
    const double x = c.corner_id % 9, y = c.corner_id / 9;
    const double a = 2.4 * c.corner_id;
    pred.push_back({c.corner_id, c.uv_px + Vec2(std::cos(a), std::sin(a)), map(x + 0.5, y) - map(x - 0.5, y),
                    map(x, y + 0.5) - map(x, y - 0.5)});
  }
  GuidedCornerStats st;
  const auto got = refine_predicted_corners(crop, b, pred, {}, &st);
  double sum2 = 0, max_err = 0;
  int clearly_inside = 0;
  for (const auto& c : full.corners) clearly_inside += c.uv_px.x() < crop.cols - 25;
  for (const auto& c : got) {
    EXPECT_NE(c.corner_id, 0) << "painted over";
    EXPECT_NE(c.corner_id, 10) << "painted over";
    const double e = (c.uv_px - full.corners[static_cast<size_t>(c.corner_id)].uv_px).norm();
    sum2 += e * e, max_err = std::max(max_err, e);
  }
  const double rms = got.empty() ? 0 : std::sqrt(sum2 / static_cast<double>(got.size()));
  std::printf("left01 cut at x = %d: %zu of %d corners kept (%d clearly inside, 2 painted); vs the full detection RMS %.3f "
              "px, max %.3f px; dropped: %d outside, %d shifted, %d low contrast, %d asymmetric\n",
              crop.cols, got.size(), st.predicted, clearly_inside, rms, max_err, st.outside, st.shifted, st.low_contrast,
              st.asymmetric);
  EXPECT_GE(static_cast<int>(got.size()), clearly_inside - 2 - 3);  // a few next to the cut or the paint may go
  // Two different sub-pixel estimators on a real, slightly blurred photo:
  // measured 0.0x px RMS; 0.2 px bounds what a pose would notice.
  EXPECT_LT(rms, 0.2);
  EXPECT_LT(max_err, 0.5);
}
