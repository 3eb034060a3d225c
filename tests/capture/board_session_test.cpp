// Board definitions and session manifests: geometry, albedo, schema round trips, bad input.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>

#include <gtest/gtest.h>

#include "capture/board.h"
#include "capture/rig.h"
#include "capture/session.h"
#include "core/error.h"
#include "core/json_io.h"
#include "tests/test_paths.h"

namespace fs = std::filesystem;
using namespace egocap;
using namespace egocap::capture;
using nlohmann::json;

namespace {

fs::path tmp_dir(const std::string& name) {
  const fs::path d = fs::path(EGOCAP_TEST_TMP) / ("capture_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

void touch(const fs::path& p) {
  fs::create_directories(p.parent_path());
  std::ofstream(p) << "x\n";
}

std::string input_error_message(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

// Validates a JSON file with Debian's python3-jsonschema (a second, independent validator).
void python_validate(const fs::path& file, const std::string& schema) {
  const std::string cmd = "/usr/bin/python3 -c \"import json,jsonschema,sys; "
                          "jsonschema.validate(json.load(open(sys.argv[1])), json.load(open(sys.argv[2])))\" '" +
                          file.string() + "' '" + (fs::path(EGOCAP_SCHEMA_DIR) / (schema + ".schema.json")).string() +
                          "'";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
}

}  // namespace

TEST(Board, AprilGridGeometryAndIds) {
  const Board b = Board::from_json(json::parse(R"({"type": "aprilgrid", "family": "tag36h11", "rows": 4, "cols": 6,
      "tag_size_m": 0.04, "tag_spacing_m": 0.012, "first_id": 0, "border_bits": 1})"),
                                   "test");
  EXPECT_EQ(b.num_tags(), 24);
  EXPECT_EQ(b.num_corners(), 96);
  // Tag 7 = row 1, col 1: black square [0.052, 0.092]^2; corner 3 = top-left.
  const auto ids = b.tag_corner_ids(7);
  ASSERT_TRUE(ids);
  EXPECT_EQ((*ids)[0], 28);
  EXPECT_NEAR((*b.corner_point(28) - Vec3(0.052, 0.092, 0)).norm(), 0, 1e-12);  // bottom-left
  EXPECT_NEAR((*b.corner_point(31) - Vec3(0.052, 0.052, 0)).norm(), 0, 1e-12);  // top-left
  EXPECT_FALSE(b.corner_point(96));
  EXPECT_FALSE(b.tag_corner_ids(24));
  // Extent: 6*0.052-0.012 = 0.30 by 4*0.052-0.012 = 0.196, plus a 0.04 margin.
  EXPECT_NEAR(b.size_m().x(), 0.38, 1e-12);
  EXPECT_NEAR(b.size_m().y(), 0.276, 1e-12);
}

TEST(Board, AprilGridAlbedoMatchesTagImage) {
  BoardSpec s;
  s.rows = 2;
  s.cols = 3;
  s.tag_size_m = 0.08;
  s.tag_spacing_m = 0.02;
  const Board b = Board::from_spec(s);
  const double bit = 0.01;  // 0.08 / 8
  // The black border ring (bit 0 of the 8-bit-wide square) is black for every tag.
  for (int t = 0; t < 6; ++t) {
    const double x0 = (t % 3) * 0.1, y0 = (t / 3) * 0.1;
    EXPECT_EQ(b.albedo({x0 + bit / 2, y0 + 4.5 * bit}), 0.0);
    EXPECT_EQ(b.albedo({x0 + 7.5 * bit, y0 + 2.5 * bit}), 0.0);
    EXPECT_EQ(b.albedo({x0 - bit / 2, y0 + 4.5 * bit}), 1.0);  // quiet zone
  }
  EXPECT_EQ(b.albedo({0.085, 0.05}), 1.0);     // spacing
  EXPECT_EQ(b.albedo({-0.07, 0.0}), 1.0);      // margin (0.08)
  EXPECT_EQ(b.albedo({-0.09, 0.0}), kOffBoard);
  EXPECT_EQ(b.albedo({0.0, 0.30}), kOffBoard);
  // Interior bits: tag 0's data bits hold both colours.
  int black = 0, white = 0;
  for (int by = 1; by < 7; ++by)
    for (int bx = 1; bx < 7; ++bx) (b.albedo({(bx + 0.5) * bit, (by + 0.5) * bit}) == 0.0 ? black : white)++;
  EXPECT_GT(black, 5);
  EXPECT_GT(white, 5);
}

TEST(Board, CheckerboardGeometryAndAlbedo) {
  const Board b = Board::from_json(json::parse(R"({"type": "checkerboard", "inner_cols": 9, "inner_rows": 6,
      "square_size_m": 0.025})"),
                                   "test");
  EXPECT_EQ(b.num_corners(), 54);
  EXPECT_NEAR((*b.corner_point(10) - Vec3(0.025, 0.025, 0)).norm(), 0, 1e-12);
  EXPECT_EQ(b.albedo({-0.01, -0.01}), 0.0);   // top-left outer square: black
  EXPECT_EQ(b.albedo({0.01, -0.01}), 1.0);
  EXPECT_EQ(b.albedo({0.01, 0.01}), 0.0);
  EXPECT_EQ(b.albedo({0.215, 0.14}), 1.0);    // bottom-right outer square (8+5 odd): white
  EXPECT_EQ(b.albedo({-0.04, 0.0}), 1.0);     // margin
  EXPECT_EQ(b.albedo({-0.06, 0.0}), kOffBoard);
  EXPECT_NEAR(b.size_m().x(), 0.025 * 12, 1e-12);
}

// The schema says which colour the top-left square is (a printed board must
// match: detection reads the origin corner from the colours); it must say
// what Board::albedo, which synth renders and detection correlates, does.
TEST(Board, SchemaStatesTheCheckerboardSquareColours) {
  const json schema = read_json_file(fs::path(EGOCAP_SCHEMA_DIR) / "board.schema.json");
  std::string text;
  for (const auto& branch : schema.at("oneOf"))
    if (branch.at("properties").at("type").value("const", "") == "checkerboard") text = branch.value("description", "");
  std::smatch top_left, rule;
  ASSERT_TRUE(std::regex_search(text, top_left, std::regex(R"(top-left outer square[^;]*\) is (black|white))")))
      << "the checkerboard branch of board.schema.json does not state the top-left square's colour: '" << text << "'";
  ASSERT_TRUE(std::regex_search(text, rule, std::regex(R"(is (black|white) when sx \+ sy is (even|odd))"))) << text;
  const Board b = Board::from_json(json::parse(R"({"type": "checkerboard", "inner_cols": 7, "inner_rows": 4,
      "square_size_m": 0.03})"),
                                   "test");
  const double s = 0.03;
  EXPECT_EQ(top_left[1].str(), b.albedo({-s / 2, -s / 2}) == 0.0 ? "black" : "white");
  for (int sy = -1; sy <= 3; ++sy)
    for (int sx = -1; sx <= 6; ++sx) {
      const bool stated = (rule[1].str() == "black") == ((((sx + sy) % 2 + 2) % 2 == 0) == (rule[2].str() == "even"));
      EXPECT_EQ(b.albedo({(sx + 0.5) * s, (sy + 0.5) * s}) == 0.0, stated) << "square " << sx << ", " << sy;
    }
}

TEST(Board, RefusesImpossibleGeometry) {
  const auto msg = [](const std::string& text) {
    return input_error_message([&] { Board::from_json(json::parse(text), "bad_board.json"); });
  };
  // Symmetric checkerboards load (refused later by rig pose / hand-eye: tests/capture/kalibr_board_test.cpp).
  EXPECT_TRUE(Board::from_json(json::parse(R"({"type":"checkerboard","inner_cols":8,"inner_rows":6,"square_size_m":0.03})"),
                               "even.json").symmetric());
  EXPECT_TRUE(Board::from_json(json::parse(R"({"type":"checkerboard","inner_cols":9,"inner_rows":7,"square_size_m":0.03})"),
                               "odd.json").symmetric());
  EXPECT_NE(msg(R"({"type":"checkerboard","inner_cols":9,"inner_rows":6,"square_size_m":-0.03})").find("/square_size_m"),
            std::string::npos);
  EXPECT_NE(msg(R"({"type":"aprilgrid","rows":4,"cols":6,"tag_size_m":0,"tag_spacing_m":0.01})").find("/tag_size_m"),
            std::string::npos);
  EXPECT_NE(msg(R"({"type":"aprilgrid","rows":4,"cols":6,"tag_size_m":0.04,"tag_spacing_m":0.001})").find("one tag bit"),
            std::string::npos);
  EXPECT_NE(msg(R"({"type":"aprilgrid","rows":30,"cols":30,"tag_size_m":0.04,"tag_spacing_m":0.01})").find("has only 587"),
            std::string::npos);
  EXPECT_NE(msg(R"({"type":"aprilgrid","family":"tag99","rows":1,"cols":1,"tag_size_m":0.04,"tag_spacing_m":0.01})").find("unsupported tag family"),
            std::string::npos);
  EXPECT_NE(msg(R"({"type":"aprilgrid","rows":4,"tag_size_m":0.04,"tag_spacing_m":0.01})").find("/cols: missing"),
            std::string::npos);
  EXPECT_NE(msg(R"({"type":"hexagons"})").find("unknown board type"), std::string::npos);
  EXPECT_NE(msg(R"({"type":"checkerboard","inner_cols":9,"inner_rows":6,"square_size_m":0.03,"colour":1})").find("bad_board.json"),
            std::string::npos);
}

TEST(Board, SaveLoadRoundTripValidatesWithPython) {
  const fs::path d = tmp_dir("board_rt");
  BoardSpec s;
  s.rows = 3;
  s.cols = 5;
  s.tag_size_m = 0.05;
  s.tag_spacing_m = 0.015;
  s.first_id = 10;
  const Board b = Board::from_spec(s);
  b.save(d / "grid.json");
  python_validate(d / "grid.json", "board");
  const Board c = Board::load(d / "grid.json");
  EXPECT_EQ(c.corner_points(), b.corner_points());
  EXPECT_EQ(c.spec().first_id, 10);
  EXPECT_TRUE(c.tag_corner_ids(10));
  EXPECT_FALSE(c.tag_corner_ids(9));
}

namespace {

Session example_session(const fs::path& root) {
  Session s;
  s.name = "unit";
  s.created_by = "test";
  s.subjects = {{"s01", "train"}, {"s02", "validation"}};
  s.board = root / "boards/rig_board.json";
  s.rig = root / "calibration/rig/rig.json";
  s.static_cameras = {{"cam00", root / "calibration/static/cam00.yml"}, {"cam01", "calibration/static/cam01.yml"}};
  s.fisheye_cameras = {{"fisheye_left", root / "calibration/fisheye/fisheye_left.txt", std::nullopt}};
  SessionSequence q;
  q.name = "walk";
  q.subject = "s01";
  q.num_frames = 3;
  q.static_views["cam00"].images = root / "sequences/walk/static/cam00/%06d.png";
  q.static_views["cam01"].video = root / "sequences/walk/static/cam01.mp4";
  q.fisheye_views["fisheye_left"].images = "sequences/walk/fisheye/fisheye_left/%06d.png";
  q.fisheye_views["fisheye_left"].first_index = 1;
  q.mocap = SessionMocap{root / "sequences/walk/mocap.bvh", "bvh"};
  s.sequences.push_back(q);
  return s;
}

void make_files(const fs::path& root) {
  touch(root / "boards/rig_board.json");
  touch(root / "calibration/rig/rig.json");
  touch(root / "calibration/static/cam00.yml");
  touch(root / "calibration/static/cam01.yml");
  touch(root / "calibration/fisheye/fisheye_left.txt");
  touch(root / "sequences/walk/static/cam01.mp4");
  touch(root / "sequences/walk/mocap.bvh");
}

}  // namespace

TEST(Session, WriteReadRoundTrip) {
  const fs::path root = tmp_dir("session_rt");
  make_files(root);
  const fs::path file = write_session(example_session(root), root);
  python_validate(file, "session-manifest");
  const json j = read_json_file(file);
  EXPECT_EQ(j["board"], "boards/rig_board.json");  // written relative
  EXPECT_EQ(j["sequences"][0]["static_views"]["cam00"]["images"], "sequences/walk/static/cam00/%06d.png");
  const Session s = read_session(root);
  EXPECT_TRUE(s.board.is_absolute());
  EXPECT_EQ(s.board, (fs::absolute(root) / "boards/rig_board.json").lexically_normal());
  ASSERT_EQ(s.sequences.size(), 1u);
  const auto& q = s.sequences[0];
  EXPECT_EQ(q.static_views.at("cam00").frame_path(7).filename(), "000007.png");
  EXPECT_EQ(q.fisheye_views.at("fisheye_left").frame_path(0).filename(), "000001.png");
  EXPECT_TRUE(q.static_views.at("cam01").video);
  EXPECT_DOUBLE_EQ(q.frame_time_s(3), 0.1);
  EXPECT_EQ(s.subjects[1].split, "validation");
}

TEST(Session, BadManifestsNameTheField) {
  const fs::path root = tmp_dir("session_bad");
  make_files(root);
  write_session(example_session(root), root);
  const json good = read_json_file(root / "session.json");
  const auto msg = [&](const std::function<void(json&)>& edit) {
    json j = good;
    edit(j);
    write_json_file(root / "session.json", j);
    return input_error_message([&] { read_session(root); });
  };
  EXPECT_NE(msg([](json& j) { j.erase("board"); }).find("board"), std::string::npos);
  EXPECT_NE(msg([](json& j) { j["sequences"][0]["kind"] = "dance"; }).find("/sequences/0/kind"), std::string::npos);
  EXPECT_NE(msg([](json& j) { j["static_cameras"][0]["calibration"] = "nope.yml"; })
                .find("field /static_cameras/0/calibration: file"),
            std::string::npos);
  EXPECT_NE(msg([](json& j) { j["sequences"][0]["static_views"]["cam09"] = {{"images", "a/%d.png"}}; })
                .find("cam09"),
            std::string::npos);
  EXPECT_NE(msg([](json& j) { j["sequences"][0]["subject"] = "s77"; }).find("/sequences/0/subject"),
            std::string::npos);
  EXPECT_NE(msg([](json& j) { j["sequences"][0]["static_views"]["cam00"]["images"] = "a/%s.png"; })
                .find("/static_views/cam00/images"),
            std::string::npos);
  EXPECT_NE(msg([](json& j) { j["sequences"][0]["kind"] = "hand_eye"; }).find("calibration_board"),
            std::string::npos);
  EXPECT_NE(input_error_message([&] { read_session(root / "missing"); }).find("no session manifest"),
            std::string::npos);
  EXPECT_NE(msg([](json& j) { j["fisheye_cameras"][0]["field_of_view_deg"] = -190; })
                .find("/fisheye_cameras/0/field_of_view_deg"),
            std::string::npos);
}

TEST(Session, FisheyeFieldOfViewRoundTrips) {
  // A lens file states no field of view; the manifest may (issue 15, item 11).
  const fs::path root = tmp_dir("session_fov");
  make_files(root);
  Session s = example_session(root);
  s.fisheye_cameras[0].field_of_view_deg = 190.0;
  python_validate(write_session(s, root), "session-manifest");
  const Session back = read_session(root);
  ASSERT_TRUE(back.fisheye_cameras[0].field_of_view_deg);
  EXPECT_EQ(*back.fisheye_cameras[0].field_of_view_deg, 190.0);
}

TEST(Rig, RoundTrip) {
  const fs::path d = tmp_dir("rig_rt");
  RigDefinition rig;
  rig.rig_from_board = Rigid3::from_rotation_vector(Vec3(0.1, 0.2, 0.3), Vec3(0, 0.1, 0.2));
  rig.rig_from_camera["fisheye_left"] = Rigid3::from_rotation_vector(Vec3(0, 0.3, 0), Vec3(-0.15, 0, 0));
  save_rig(rig, d / "rig.json");
  python_validate(d / "rig.json", "rig");
  const RigDefinition r = load_rig(d / "rig.json");
  EXPECT_LT(rotation_distance_rad(r.rig_from_board, rig.rig_from_board), 1e-12);
  EXPECT_LT(translation_distance_m(r.rig_from_camera.at("fisheye_left"), rig.rig_from_camera.at("fisheye_left")), 1e-12);
}
