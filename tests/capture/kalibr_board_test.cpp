// Kalibr-style boards: target YAML, the 2-bit border, tag numbering and
// corner squares as printed; symmetric checkerboards accepted for intrinsics
// and refused with the reason where the origin matters. Detection of a
// rendered Kalibr grid against the corners' true positions.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <opencv2/aruco.hpp>

#include "capture/board.h"
#include "capture/calibrate_rig.h"
#include "capture/detect.h"
#include "capture/rig_pose.h"
#include "core/error.h"
#include "testing/pinhole_board_render.h"
#include "tests/test_paths.h"

using namespace egocap;
using namespace egocap::capture;
namespace fs = std::filesystem;

namespace {

std::string input_error_message(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

constexpr const char* kKalibrAprilgrid = R"(target_type: 'aprilgrid' #gridtype
tagCols: 6               #number of apriltags
tagRows: 6               #number of apriltags
tagSize: 0.088           #size of apriltag, edge to edge [m]
tagSpacing: 0.3          #ratio of space between tags to tagSize
)";

Board kalibr6x6() { return Board::from_kalibr_yaml(kKalibrAprilgrid, "april_6x6.yaml"); }

}  // namespace

TEST(KalibrBoard, AprilgridYamlAsKalibrPrintsIt) {
  const Board b = kalibr6x6();
  const BoardSpec& s = b.spec();
  EXPECT_EQ(s.type, BoardType::aprilgrid);
  EXPECT_EQ(s.rows, 6);
  EXPECT_EQ(s.cols, 6);
  EXPECT_DOUBLE_EQ(s.tag_size_m, 0.088);
  EXPECT_NEAR(s.tag_spacing_m, 0.0264, 1e-12);
  EXPECT_EQ(s.border_bits, 2);
  EXPECT_EQ(s.first_tag, FirstTag::bottom_left);
  EXPECT_TRUE(s.corner_squares);
  EXPECT_EQ(b.tag_black_bits(), 10);  // 6 data bits + 2 x 2 border bits
  EXPECT_NEAR(b.feature_size_m(), 0.0088, 1e-12);
  // Tag 0 bottom-left (largest y in the board frame, y down), tag 5 bottom-right, tag 30 top-left.
  const double p = 0.088 * 1.3;
  EXPECT_NEAR(b.corner_point(0 * 4 + 3)->x(), 0.0, 1e-12);         // tag 0 top-left corner
  EXPECT_NEAR(b.corner_point(0 * 4 + 3)->y(), 5 * p, 1e-12);
  EXPECT_NEAR(b.corner_point(5 * 4 + 3)->x(), 5 * p, 1e-12);
  EXPECT_NEAR(b.corner_point(30 * 4 + 3)->y(), 0.0, 1e-12);
  // Corner order per tag (as printed): bottom-left, bottom-right, top-right, top-left.
  const Vec3 c0 = *b.corner_point(0), c1 = *b.corner_point(1), c2 = *b.corner_point(2), c3 = *b.corner_point(3);
  EXPECT_GT(c1.x(), c0.x());
  EXPECT_NEAR(c1.y(), c0.y(), 1e-12);
  EXPECT_LT(c2.y(), c1.y());  // up as printed = smaller y
  EXPECT_NEAR(c3.x(), c0.x(), 1e-12);
  // Printed pattern: the outer black ring of the 2-bit border, the corner squares, white gaps.
  const double bit = 0.0088, g = 0.0264;
  EXPECT_EQ(b.albedo(Vec2(1.5 * bit, 5 * p + 0.5 * 0.088)), 0.0);  // second border ring of tag 0 (left side)
  EXPECT_EQ(b.albedo(Vec2(-0.5 * g, -0.5 * g)), 0.0);               // outer corner square
  EXPECT_EQ(b.albedo(Vec2(0.088 + 0.5 * g, 0.088 + 0.5 * g)), 0.0); // inner crossing
  EXPECT_EQ(b.albedo(Vec2(0.088 + 0.5 * g, 0.5 * 0.088)), 1.0);     // gap between two tags
  EXPECT_EQ(b.albedo(Vec2(-0.5 * g, 0.5 * 0.088)), 1.0);            // outer gap beside a tag
  EXPECT_LT(b.min_xy_m().x(), -g);                                  // margin beyond the squares
  // Round trip through the project's JSON keeps everything.
  const Board j = Board::from_json(b.to_json(), "round trip");
  EXPECT_EQ(j.corner_points(), b.corner_points());
  EXPECT_EQ(j.spec().corner_squares, true);
  EXPECT_EQ(j.spec().border_bits, 2);
  EXPECT_EQ(j.spec().first_tag, FirstTag::bottom_left);
}

TEST(KalibrBoard, CheckerboardYamlAndLoadByExtension) {
  const fs::path d = fs::path(EGOCAP_TEST_TMP) / "kalibr_board";
  fs::create_directories(d);
  std::ofstream(d / "checkerboard.yaml") << "target_type: 'checkerboard' #gridtype\ntargetCols: 6\ntargetRows: 7\n"
                                            "rowSpacingMeters: 0.06\ncolSpacingMeters: 0.06\n";
  const Board c = Board::load(d / "checkerboard.yaml");
  EXPECT_EQ(c.type(), BoardType::checkerboard);
  EXPECT_EQ(c.spec().inner_cols, 6);
  EXPECT_EQ(c.spec().inner_rows, 7);
  EXPECT_DOUBLE_EQ(c.spec().square_size_m, 0.06);
  EXPECT_FALSE(c.symmetric());
  std::ofstream(d / "april.yml") << kKalibrAprilgrid;
  EXPECT_EQ(Board::load(d / "april.yml").num_tags(), 36);
}

TEST(KalibrBoard, YamlErrorsNameFileAndField) {
  const auto msg = [](const std::string& text) {
    return input_error_message([&] { Board::from_kalibr_yaml(text, "target.yaml"); });
  };
  std::string m = msg("target_type: 'aprilgrid'\ntagCols: 6\ntagRows: 6\ntagSpacing: 0.3\n");
  EXPECT_NE(m.find("target.yaml"), std::string::npos) << m;
  EXPECT_NE(m.find("tagSize: missing"), std::string::npos) << m;
  m = msg("target_type: aprilgrid\ntagCols: six\ntagRows: 6\ntagSize: 0.1\ntagSpacing: 0.3\n");
  EXPECT_NE(m.find("field tagCols: expected a number, got 'six'"), std::string::npos) << m;
  m = msg("target_type: aprilgrid\ntagCols: 6.5\ntagRows: 6\ntagSize: 0.1\ntagSpacing: 0.3\n");
  EXPECT_NE(m.find("field tagCols: expected an integer"), std::string::npos) << m;
  m = msg("target_type: 'circlegrid'\ntargetCols: 6\n");
  EXPECT_NE(m.find("target_type: 'circlegrid' is not supported"), std::string::npos) << m;
  m = msg("target_type: checkerboard\ntargetCols: 6\ntargetRows: 7\nrowSpacingMeters: 0.06\ncolSpacingMeters: 0.05\n");
  EXPECT_NE(m.find("only square squares"), std::string::npos) << m;
  m = msg("target_type: aprilgrid\ntagCols: 6\ntagRows: 6\ntagSize: 0.1\ntagSpacing: 0.05\n");  // below one bit
  EXPECT_NE(m.find("/tag_spacing_m"), std::string::npos) << m;
  // JSON: border_bits 3 and a bad first_tag are refused with the field.
  m = input_error_message([] {
    Board::from_json(nlohmann::json::parse(R"({"type":"aprilgrid","rows":2,"cols":2,"tag_size_m":0.1,
        "tag_spacing_m":0.03,"border_bits":3})"), "b.json");
  });
  EXPECT_NE(m.find("field /border_bits"), std::string::npos) << m;
  m = input_error_message([] {
    Board::from_json(nlohmann::json::parse(R"({"type":"aprilgrid","rows":2,"cols":2,"tag_size_m":0.1,
        "tag_spacing_m":0.03,"first_tag":"centre"})"), "b.json");
  });
  EXPECT_NE(m.find("field /first_tag"), std::string::npos) << m;
}

// A rendered Kalibr grid: every tag found, ids and corner order as the board
// says (checked against the true corners), saddle-refined corners sub-pixel.
TEST(KalibrBoard, DetectsRenderedKalibrGrid) {
  const Board b = kalibr6x6();
  PinholeCamera cam;
  cam.width = 1024, cam.height = 768, cam.fx = cam.fy = 900, cam.cx = 511.5, cam.cy = 383.5;
  BoardDetector det(b);
  BoardSpec one = b.spec();
  one.border_bits = 1, one.corner_squares = false, one.first_tag = FirstTag::top_left;
  BoardDetector apriltag3(Board::from_spec(one));  // AprilTag 3 on the same photos-like images
  for (int k = 0; k < 3; ++k) {
    const Mat3 R = (Eigen::AngleAxisd(0.35 * (k - 1), Vec3::UnitY()) * Eigen::AngleAxisd(0.25 * k, Vec3::UnitX()) *
                    Eigen::AngleAxisd(0.5 * k - 0.3, Vec3::UnitZ()))
                       .toRotationMatrix();
    const Rigid3 pose(R, Vec3(0, 0, 0.95) - R * b.centre_m());
    const cv::Mat img = test::render_board(b, cam, pose, 4, 2.0, 20 + k);
    const BoardDetection d = det.detect(img);
    const auto truth = test::true_corners(b, cam, pose);
    std::vector<double> err;
    for (const auto& c : d.corners)
      for (const auto& [id, uv] : truth)
        if (id == c.corner_id) err.push_back((c.uv_px - uv).norm());
    std::sort(err.begin(), err.end());
    const double med = err.empty() ? 1e9 : err[err.size() / 2], mx = err.empty() ? 1e9 : err.back();
    const int at3 = apriltag3.detect(img).tags_found;
    // Tags wholly inside the image (3 px margin): the ones a detector can find.
    int visible = 0;
    for (int t = 0; t < 36; ++t) {
      int in = 0;
      for (const auto& [id, uv] : truth)
        if (id / 4 == t && uv.x() > 3 && uv.y() > 3 && uv.x() < cam.width - 4 && uv.y() < cam.height - 4) ++in;
      visible += in == 4;
    }
    std::string missing;
    for (int t = 0; t < 36; ++t)
      if (std::none_of(d.corners.begin(), d.corners.end(), [&](const CornerObservation& c) { return c.corner_id / 4 == t; }))
        missing += " " + std::to_string(t);
    std::printf("kalibr 6x6 view %d: %d tags of %d wholly in the image (missing:%s; AprilTag 3 with a 1-bit board: %d), "
                "corner error median %.3f max %.3f px\n",
                k, d.tags_found, visible, missing.c_str(), at3, med, mx);
    EXPECT_EQ(d.tags_found, visible) << "view " << k;
    EXPECT_EQ(at3, 0) << "view " << k;  // the touching corner squares defeat AprilTag 3 (no white border, no quad)
    EXPECT_EQ(err.size(), d.corners.size()) << "view " << k;
    EXPECT_LT(med, 0.1) << "view " << k;  // measured 0.038-0.045 px
    EXPECT_LT(mx, 0.2) << "view " << k;   // measured 0.090-0.095 px
  }
}

// Symmetric checkerboards (OCamCalib's 6 x 8 and 7 x 11): accepted and
// detected for intrinsics; refused, with the reason, where the origin matters.
TEST(KalibrBoard, SymmetricCheckerboardAcceptedForIntrinsicsRefusedForRigPose) {
  for (const auto& [cols, rows] : {std::pair{8, 6}, std::pair{11, 7}}) {
    BoardSpec s;
    s.type = BoardType::checkerboard, s.inner_cols = cols, s.inner_rows = rows, s.square_size_m = 0.03;
    const Board b = Board::from_spec(s, "sym.json");
    EXPECT_TRUE(b.symmetric());
    PinholeCamera cam;
    cam.width = 640, cam.height = 480, cam.fx = cam.fy = 600, cam.cx = 319.5, cam.cy = 239.5;
    // Seen upright and after a half turn: both detected, and the reported
    // corner 0 is the end nearer the image's top-left either way.
    for (double roll : {0.1, M_PI + 0.1}) {
      const Mat3 R = Eigen::AngleAxisd(roll, Vec3::UnitZ()).toRotationMatrix() *
                     Eigen::AngleAxisd(0.3, Vec3::UnitX()).toRotationMatrix();
      const Rigid3 pose(R, Vec3(0, 0, 0.55) - R * b.centre_m());
      const cv::Mat img = test::render_board(b, cam, pose, 4, 2.0, 3);
      BoardDetector det(b);
      const BoardDetection d = det.detect(img);
      ASSERT_EQ(static_cast<int>(d.corners.size()), cols * rows) << cols << "x" << rows << " roll " << roll;
      const Vec2 first = d.corners.front().uv_px, last = d.corners.back().uv_px;
      EXPECT_LE(first.x() + first.y(), last.x() + last.y());
    }
    // Rig pose refuses it, naming the counts and the reason.
    const std::string m = input_error_message([&] { require_unambiguous_origin(b, "rig.json", "rig pose"); });
    EXPECT_NE(m.find("rig.json"), std::string::npos) << m;
    EXPECT_NE(m.find("rig pose needs a board whose origin corner can be told apart"), std::string::npos) << m;
    EXPECT_NE(m.find("half turn"), std::string::npos) << m;
    const std::string mp = input_error_message([&] { solve_board_pose(b, {}, {}, Rigid3::identity(), {}); });
    EXPECT_NE(mp.find("rig pose"), std::string::npos) << mp;
    BoardSpec ok = s;
    ok.inner_rows = rows + 1;
    HandEyeProblem pb(Board::from_spec(ok), b);  // symmetric calibration board
    pb.static_views.resize(1);
    pb.fisheyes.resize(1);
    const std::string mh = input_error_message([&] { solve_rig_calibration(pb); });
    EXPECT_NE(mh.find("calibration board"), std::string::npos) << mh;
    EXPECT_NE(mh.find("hand-eye calibration"), std::string::npos) << mh;
  }
}
