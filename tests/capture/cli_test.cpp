// The capture commands end to end through the egocap binary: ingest and
// track-rig on a rendered session (poses read back with sqlite3), calibrate
// studio on the opencv-doc photos, and bad input exit codes.
// Needs `egocap` built (the full build does; `ninja test_capture egocap` by hand).
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "capture/session.h"
#include "core/camera_io.h"
#include "core/image_io.h"
#include "testing/pinhole_board_render.h"
#include "tests/test_paths.h"

using namespace egocap;
using namespace egocap::capture;
namespace fs = std::filesystem;

namespace {

int run(const std::string& cmd, std::string* out = nullptr) {
  // One log per process: ctest runs the tests of this file in parallel processes.
  const fs::path log = fs::path(EGOCAP_TEST_TMP) / fmt::format("capture_cli_last_{}.txt", ::getpid());
  const int rc = std::system((cmd + " > '" + log.string() + "' 2>&1").c_str());
  std::ifstream f(log);
  const std::string text((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  if (out) *out = text;
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

// A 3-camera, n-frame session; `frames_with_board` < n renders the later frames without the board.
fs::path make_session(const std::string& name, int n, int frames_with_board) {
  const fs::path root = fs::path(EGOCAP_TEST_TMP) / ("capture_cli_" + name);
  fs::remove_all(root);
  fs::create_directories(root / "boards");
  BoardSpec bs;
  bs.rows = 3, bs.cols = 4, bs.tag_size_m = 0.08, bs.tag_spacing_m = 0.024;
  const Board board = Board::from_spec(bs);
  board.save(root / "boards/rig_board.json");
  Session s;
  s.name = name;
  s.subjects = {{"s01", "train"}};
  s.board = root / "boards/rig_board.json";
  SessionSequence q;
  q.name = "walk", q.subject = "s01", q.num_frames = n;
  for (int c = 0; c < 3; ++c) {
    PinholeCamera cam;
    cam.width = 640, cam.height = 480, cam.fx = cam.fy = 750, cam.cx = 319.5, cam.cy = 239.5;
    const double az = -0.6 + 0.6 * c;
    const Rigid3 cw = look_at(Vec3(2.2 * std::cos(az), 2.2 * std::sin(az), 2.0), Vec3(0, 0, 1.6), Vec3::UnitZ());
    const std::string cname = fmt::format("cam{:02d}", c);
    save_camera_file(CameraCalibration{cname, cam, cw}, root / (cname + ".yml"));
    s.static_cameras.push_back({cname, root / (cname + ".yml")});
    q.static_views[cname].images = root / "frames" / cname / "%04d.png";
    fs::create_directories(root / "frames" / cname);
    for (int i = 0; i < n; ++i) {
      const Rigid3 wb = test::board_pose_facing(board, Vec3(0.01 * i, 0, 1.6), Vec3(1, 0.1 * i, 0.5));
      const cv::Mat img = i < frames_with_board ? test::render_board(board, cam, cw * wb, 2, 2.0, 10 * i + c)
                                                : cv::Mat(480, 640, CV_8U, cv::Scalar(128));
      write_image(q.static_views[cname].frame_path(i), img);
    }
  }
  s.sequences.push_back(q);
  write_session(s, root);
  return root;
}

std::string sql(const fs::path& db, const std::string& query) {
  std::string out;
  run("sqlite3 '" + db.string() + "' \"" + query + "\"", &out);
  while (!out.empty() && (out.back() == '\n' || out.back() == ' ')) out.pop_back();
  return out;
}

}  // namespace

TEST(CaptureCli, IngestTrackRigGapsAndResume) {
  ASSERT_TRUE(fs::exists(EGOCAP_CLI)) << EGOCAP_CLI << ": every test target depends on egocap";
  const fs::path root = make_session("ingest", 6, 6);
  // Frame 3 loses the board in every view (an arm over it): interpolated; frame 4 of cam02 is corrupt.
  for (int c = 0; c < 3; ++c) write_image(root / fmt::format("frames/cam{:02d}/0003.png", c), cv::Mat(480, 640, CV_8U, cv::Scalar(128)));
  std::ofstream(root / "frames/cam02/0004.png", std::ios::trunc) << "garbage";
  fs::remove(root / "frames/cam01/0005.png");
  const fs::path db = root / "store.db";
  std::string out;
  ASSERT_EQ(run(fmt::format("'{}' ingest '{}' --db '{}'", EGOCAP_CLI, root.string(), db.string()), &out), 0) << out;
  EXPECT_EQ(sql(db, "select count(*) from frames"), "6");
  EXPECT_EQ(sql(db, "select count(*) from frame_images where status='missing'"), "1");
  ASSERT_EQ(run(fmt::format("'{}' track-rig --db '{}'", EGOCAP_CLI, db.string()), &out), 0) << out;
  EXPECT_EQ(sql(db, "select group_concat(status) from (select status from rig_poses order by frame_id)"),
            "ok,ok,ok,interpolated,ok,ok");
  EXPECT_EQ(sql(db, "select count(*) from frame_images where status='unreadable'"), "1");
  EXPECT_EQ(sql(db, "select status from jobs"), "done");
  // Resumable: a second run finds the job done and changes nothing.
  ASSERT_EQ(run(fmt::format("'{}' track-rig --db '{}'", EGOCAP_CLI, db.string()), &out), 0) << out;
  EXPECT_NE(out.find("already done"), std::string::npos) << out;
}

TEST(CaptureCli, BadInputs) {
  ASSERT_TRUE(fs::exists(EGOCAP_CLI)) << EGOCAP_CLI << ": every test target depends on egocap";
  std::string out;
  // No view ever sees the board: a clear failure (exit 1), not a crash.
  const fs::path blind = make_session("blind", 2, 0);
  const fs::path db = blind / "store.db";
  ASSERT_EQ(run(fmt::format("'{}' ingest '{}' --db '{}'", EGOCAP_CLI, blind.string(), db.string()), &out), 0) << out;
  EXPECT_EQ(run(fmt::format("'{}' track-rig --db '{}'", EGOCAP_CLI, db.string()), &out), 1) << out;
  EXPECT_NE(out.find("board was not found in any view"), std::string::npos) << out;
  // A view whose camera is not in the calibration list: exit 2 naming the field.
  nlohmann::json j = nlohmann::json::parse(std::ifstream(blind / "session.json"));
  j["sequences"][0]["static_views"]["cam07"] = {{"images", "frames/cam07/%04d.png"}};
  std::ofstream(blind / "session.json", std::ios::trunc) << j.dump(2);
  EXPECT_EQ(run(fmt::format("'{}' ingest '{}' --db '{}'", EGOCAP_CLI, blind.string(), db.string()), &out), 2) << out;
  EXPECT_NE(out.find("cam07"), std::string::npos) << out;
  // An impossible board file.
  std::ofstream(blind / "bad_board.json", std::ios::trunc)
      << R"({"type":"aprilgrid","rows":2,"cols":2,"tag_size_m":0.1,"tag_spacing_m":0.03,"border_bits":3})";
  EXPECT_EQ(run(fmt::format("'{}' calibrate studio --board '{}' --out '{}' x.png", EGOCAP_CLI,
                            (blind / "bad_board.json").string(), (blind / "o.yml").string()),
                &out),
            2)
      << out;
  EXPECT_NE(out.find("/border_bits"), std::string::npos) << out;
}

TEST(CaptureCli, CalibrateStudioWritesYaml) {
  ASSERT_TRUE(fs::exists(EGOCAP_CLI)) << EGOCAP_CLI << ": every test target depends on egocap";
  const fs::path dir = "/usr/share/doc/opencv-doc/examples/data";
  if (!fs::exists(dir / "left01.jpg")) GTEST_SKIP() << "opencv-doc not installed";
  const fs::path tmp = fs::path(EGOCAP_TEST_TMP) / "capture_cli_calib";
  fs::create_directories(tmp);
  std::ofstream(tmp / "board.json", std::ios::trunc)
      << R"({"type":"checkerboard","inner_cols":9,"inner_rows":6,"square_size_m":0.025})";
  std::string out;
  ASSERT_EQ(run(fmt::format("'{}' calibrate studio --fix-aspect-ratio --board '{}' --out '{}' {}/left0*.jpg {}/left1*.jpg",
                            EGOCAP_CLI, (tmp / "board.json").string(), (tmp / "left.yml").string(), dir.string(),
                            dir.string()),
                &out),
            0)
      << out;
  const CameraCalibration c = load_camera_file(tmp / "left.yml");
  const auto& p = std::get<PinholeCamera>(c.model);
  EXPECT_NEAR(p.fx, 535.9, 5.359);  // within 1 % of left_intrinsics.yml
}
