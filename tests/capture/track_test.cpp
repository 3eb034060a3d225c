// A small studio session rendered to disk (PNG frames, OpenCV YAML
// calibrations, session.json through write_session), tracked with RigTracker:
// poses against truth, a corrupt frame, a missing frame, bad calibrations, a
// session whose views never see the board.
#include <filesystem>
#include <fstream>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "capture/rig.h"
#include "capture/track.h"
#include "core/camera_io.h"
#include "core/error.h"
#include "core/image_io.h"
#include "testing/pinhole_board_render.h"
#include "tests/test_paths.h"

using namespace egocap;
using namespace egocap::capture;
namespace fs = std::filesystem;

namespace {

struct DiskSession {
  fs::path root;
  std::vector<Rigid3> truth_world_from_board;
  Rigid3 rig_from_board;
};

Rigid3 truth_pose(const Board& b, int i) {
  return test::board_pose_facing(b, Vec3(0.02 * i, 0.01 * i, 1.6 + 0.01 * i), Vec3(1.0, 0.2 * i, 0.5), 0.05 * i);
}

// n_cams cameras on a half ring in front of the board; frames where `hide_board` is true render no board.
DiskSession write_session_on_disk(const std::string& name, int n_frames, bool hide_board = false) {
  DiskSession d;
  d.root = fs::path(EGOCAP_TEST_TMP) / ("capture_track_" + name);
  fs::remove_all(d.root);
  fs::create_directories(d.root / "boards");
  BoardSpec bs;
  bs.rows = 3, bs.cols = 4, bs.tag_size_m = 0.08, bs.tag_spacing_m = 0.024;
  const Board board = Board::from_spec(bs);
  board.save(d.root / "boards/rig_board.json");
  d.rig_from_board = Rigid3::from_rotation_vector(Vec3(0.2, -0.1, 0.05), Vec3(0.0, -0.1, 0.15));
  RigDefinition rig;
  rig.rig_from_board = d.rig_from_board;
  fs::create_directories(d.root / "calibration/rig");
  save_rig(rig, d.root / "calibration/rig/rig.json");

  Session s;
  s.name = name;
  s.created_by = "capture track_test";
  s.subjects = {{"s01", "train"}};
  s.board = d.root / "boards/rig_board.json";
  s.rig = d.root / "calibration/rig/rig.json";
  SessionSequence q;
  q.name = "walk";
  q.subject = "s01";
  q.num_frames = n_frames;
  std::vector<StaticView> views;
  for (int c = 0; c < 4; ++c) {
    const double az = -0.9 + 0.6 * c;
    PinholeCamera cam;
    cam.width = 640, cam.height = 480, cam.fx = cam.fy = 750, cam.cx = 319.5, cam.cy = 239.5;
    const Vec3 eye(2.2 * std::cos(az), 2.2 * std::sin(az), 2.0 + 0.2 * (c % 2));
    const std::string cname = fmt::format("cam{:02d}", c);
    views.push_back({cname, cam, look_at(eye, Vec3(0, 0, 1.6), Vec3::UnitZ())});
    const fs::path yml = d.root / "calibration/static" / (cname + ".yml");
    fs::create_directories(yml.parent_path());
    save_camera_file(CameraCalibration{cname, cam, views.back().cam_from_world}, yml);
    s.static_cameras.push_back({cname, yml});
    q.static_views[cname].images = d.root / "sequences/walk/static" / cname / "%06d.png";
  }
  for (int i = 0; i < n_frames; ++i) {
    const Rigid3 wb = truth_pose(board, i);
    d.truth_world_from_board.push_back(wb);
    for (const auto& v : views) {
      cv::Mat img = hide_board ? cv::Mat(480, 640, CV_8U, cv::Scalar(128))
                               : test::render_board(board, v.camera, v.cam_from_world * wb, 2, 2.0, 100 * i + v.name.back());
      const fs::path p = q.static_views[v.name].frame_path(i);
      fs::create_directories(p.parent_path());
      write_image(p, img);
    }
  }
  s.sequences.push_back(q);
  write_session(s, d.root);
  return d;
}

}  // namespace

TEST(Track, SessionOnDiskAgainstTruthWithCorruptAndMissingFrames) {
  const DiskSession d = write_session_on_disk("basic", 4);
  // Corrupt frame 1 of cam01, delete frame 2 of cam02.
  std::ofstream(d.root / "sequences/walk/static/cam01/000001.png", std::ios::binary | std::ios::trunc) << "not a png";
  fs::remove(d.root / "sequences/walk/static/cam02/000002.png");
  const Session s = read_session(d.root);
  RigTracker tracker(s, "walk");
  ASSERT_EQ(tracker.num_frames(), 4);
  for (int i = 0; i < 4; ++i) {
    const TrackedFrame t = tracker.track(i);
    const double te = translation_distance_m(t.pose.world_from_board, d.truth_world_from_board[i]);
    const double re = rad_to_deg(rotation_distance_rad(t.pose.world_from_board, d.truth_world_from_board[i]));
    std::printf("frame %d: %s, %d views, RMS %.3f px, error %.3f mm %.4f deg\n", i, to_string(t.pose.status).c_str(),
                t.pose.num_views, t.pose.rms_px, te * 1e3, re);
    for (const auto& [cam, n] : t.corners_seen) std::printf("  %s: %d corners%s\n", cam.c_str(), n, t.roi_search ? " (roi)" : "");
    EXPECT_EQ(t.pose.status, storage::RigPoseStatus::kOk);
    EXPECT_LT(te, 1e-3);
    // Measured 0.004-0.051 deg: frame 1 loses cam01 to the corrupt file and its
    // third view (cam00) sees the board grazing; 1.5x the worst.
    EXPECT_LT(re, 0.075);
    // world_from_rig = world_from_board * board_from_rig, with the rig file's rig_from_board.
    EXPECT_LT(translation_distance_m(t.pose.world_from_rig, d.truth_world_from_board[i] * d.rig_from_board.inverse()),
              1.5e-3);
    if (i == 1) {
      EXPECT_EQ(t.image_status.at("cam01"), storage::ImageStatus::kUnreadable);
      EXPECT_NE(t.image_message.at("cam01").find("000001.png"), std::string::npos);
    }
    if (i == 2) {
      EXPECT_EQ(t.image_status.at("cam02"), storage::ImageStatus::kMissing);
    }
    if (i == 0) {
      EXPECT_EQ(t.image_status.at("cam01"), storage::ImageStatus::kOk);
    }
  }
  FrameReader r(s.sequences[0].static_views.at("cam02"));
  EXPECT_EQ(r.probe(2), storage::ImageStatus::kMissing);
  EXPECT_EQ(r.probe(3), storage::ImageStatus::kOk);
}

TEST(Track, BadCalibrationsAndBoardNeverSeen) {
  const DiskSession d = write_session_on_disk("never_seen", 2, /*hide_board=*/true);
  {
    const Session s = read_session(d.root);
    RigTracker tracker(s, "walk");
    for (int i = 0; i < 2; ++i) EXPECT_EQ(tracker.track(i).pose.status, storage::RigPoseStatus::kMissing);
    try {
      RigTracker bad(s, "run");
      ADD_FAILURE() << "no error for an unknown sequence";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("no sequence 'run'"), std::string::npos);
    }
  }
  // A calibration without extrinsics: clear message naming the file.
  const fs::path yml = d.root / "calibration/static/cam00.yml";
  PinholeCamera cam;
  cam.width = 640, cam.height = 480, cam.fx = cam.fy = 750, cam.cx = 319.5, cam.cy = 239.5;
  save_camera_file(CameraCalibration{"cam00", cam, std::nullopt}, yml);
  const Session s = read_session(d.root);
  try {
    RigTracker bad(s, "walk");
    ADD_FAILURE() << "no error for missing extrinsics";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("cam00.yml"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("extrinsics"), std::string::npos) << e.what();
  }
}
