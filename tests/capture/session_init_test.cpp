// A manifest from a folder of recordings (capture/session_init.h): a folder
// made here, as a lab would have it after a day in the studio — videos of
// unequal length, numbered stills with one lost, a take with no board.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <unistd.h>

#include "capture/session.h"
#include "capture/session_init.h"
#include "core/error.h"
#include "core/json_io.h"
#include "tests/test_paths.h"

using namespace egocap;
using namespace egocap::capture;
namespace fs = std::filesystem;

namespace {

// `frames` frames of 64x48 at `fps` (mp4v, as egocap synth --video writes).
void write_video(const fs::path& file, int frames, double fps) {
  fs::create_directories(file.parent_path());
  cv::VideoWriter w(file.string(), cv::VideoWriter::fourcc('m', 'p', '4', 'v'), fps, cv::Size(64, 48));
  ASSERT_TRUE(w.isOpened()) << file;
  for (int i = 0; i < frames; ++i) w.write(cv::Mat(48, 64, CV_8UC3, cv::Scalar(10 * i, 40, 90)));
}

void write_stills(const fs::path& dir, int first, int last, int skip = -1) {
  fs::create_directories(dir);
  for (int i = first; i <= last; ++i)
    if (i != skip) cv::imwrite((dir / fmt::format("{:06d}.png", i)).string(), cv::Mat(48, 64, CV_8UC3, cv::Scalar(i)));
}

void write_text(const fs::path& file, const std::string& text) {
  fs::create_directories(file.parent_path());
  std::ofstream(file) << text;
}

struct StudioFolder {
  fs::path root;
  explicit StudioFolder(const std::string& name)
      : root(fs::path(EGOCAP_TEST_TMP) / fmt::format("session_init_{}_{}", name, ::getpid())) {
    fs::remove_all(root);
    write_text(root / "boards/rig_board.json", "{}\n");  // read_session checks that it exists, not its content
    write_text(root / "boards/studio_board.json", "{}\n");
  }
  ~StudioFolder() { fs::remove_all(root); }
};

bool has_line(const std::vector<std::string>& lines, const std::string& a, const std::string& b = {}) {
  for (const auto& l : lines)
    if (l.find(a) != std::string::npos && l.find(b) != std::string::npos) return true;
  return false;
}

}  // namespace

TEST(SessionInit, VideosAndStillsGiveAManifestAndEveryGapIsNamed) {
  StudioFolder f("videos");
  const fs::path seq = f.root / "sequences";
  write_video(seq / "studio_calibration/static/cam00.mp4", 5, 25);
  write_video(seq / "studio_calibration/static/cam01.mp4", 5, 25);
  write_video(seq / "walk/static/cam00.mp4", 7, 25);
  write_video(seq / "walk/static/cam01.mp4", 6, 25);  // stopped a frame early
  write_stills(seq / "walk/fisheye/head_left", 3, 8, /*skip=*/5);
  write_text(seq / "walk/mocap.bvh", "HIERARCHY\n");
  write_video(seq / "hand_eye/static/cam00.mp4", 4, 25);  // no board for it anywhere
  write_text(seq / "walk/notes.txt", "not a recording\n");

  const SessionInit init = init_session(f.root, {});
  const Session& s = init.session;
  EXPECT_EQ(s.name, f.root.filename().string());
  ASSERT_EQ(s.sequences.size(), 2u);
  const SessionSequence* studio = s.find_sequence("studio_calibration");
  const SessionSequence* walk = s.find_sequence("walk");
  ASSERT_TRUE(studio && walk);
  EXPECT_EQ(studio->kind, storage::SequenceKind::kStudioCalibration);
  EXPECT_EQ(studio->num_frames, 5);
  EXPECT_EQ(studio->calibration_board, f.root / "boards/studio_board.json");
  EXPECT_EQ(walk->kind, storage::SequenceKind::kCapture);
  EXPECT_EQ(walk->num_frames, 6);  // the shortest video
  EXPECT_NEAR(walk->frame_rate_hz, 25.0, 1e-6);
  ASSERT_EQ(walk->static_views.size(), 2u);
  EXPECT_EQ(walk->static_views.at("cam01").video, seq / "walk/static/cam01.mp4");
  ASSERT_EQ(walk->fisheye_views.count("head_left"), 1u);
  EXPECT_EQ(walk->fisheye_views.at("head_left").images, seq / "walk/fisheye/head_left/%06d.png");
  EXPECT_EQ(walk->fisheye_views.at("head_left").first_index, 3);
  ASSERT_TRUE(walk->mocap);
  EXPECT_EQ(walk->mocap->format, "bvh");
  ASSERT_EQ(s.static_cameras.size(), 2u);
  EXPECT_FALSE(s.static_cameras[0].calibration);
  ASSERT_EQ(s.fisheye_cameras.size(), 1u);
  EXPECT_FALSE(s.rig);

  const auto& m = init.missing;
  EXPECT_TRUE(has_line(m, "take 'walk': its videos have 6 to 7 frames")) << fmt::format("{}", fmt::join(m, "\n"));
  EXPECT_TRUE(has_line(m, "camera 'head_left' lacks 1 of its 6 stills"));
  EXPECT_TRUE(has_line(m, "take 'hand_eye' (hand_eye): no board file", "left out"));
  EXPECT_TRUE(has_line(m, "static cameras cam00, cam01 not calibrated", "egocap calibrate studio"));
  EXPECT_TRUE(has_line(m, "fisheye camera 'head_left' not calibrated, and no fisheye_calibration take"));
  EXPECT_TRUE(has_line(m, "the rig (board -> fisheye cameras) is not calibrated, and no hand_eye take"));
  EXPECT_EQ(m.size(), 6u) << fmt::format("{}", fmt::join(m, "\n"));

  // Written, it reads back as a manifest; ingest's check names the cameras to calibrate.
  write_session(s, f.root);
  const Session back = read_session(f.root);
  EXPECT_EQ(back.sequences.size(), 2u);
  try {
    require_calibrated(back, "ingest");
    ADD_FAILURE() << "an uncalibrated session passed";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("static cameras cam00, cam01: `egocap calibrate studio"), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("fisheye camera head_left: `egocap calibrate fisheye"), std::string::npos)
        << e.what();
  }

  // Calibrations in their places are found by a second init.
  write_text(f.root / "calibration/static/cam00.yml", "%YAML:1.0\n");
  write_text(f.root / "calibration/static/cam01.yml", "%YAML:1.0\n");
  write_text(f.root / "calibration/fisheye/head_left.txt", "lens\n");
  write_text(f.root / "calibration/rig/rig.json", "{}\n");
  const SessionInit again = init_session(f.root, {});
  EXPECT_EQ(again.session.static_cameras[1].calibration, f.root / "calibration/static/cam01.yml");
  EXPECT_EQ(again.session.fisheye_cameras[0].calibration, f.root / "calibration/fisheye/head_left.txt");
  EXPECT_EQ(again.session.rig, f.root / "calibration/rig/rig.json");
  EXPECT_FALSE(has_line(again.missing, "not calibrated"));
  EXPECT_NO_THROW(require_calibrated(again.session, "ingest"));
}

TEST(SessionInit, WhatMakesAManifestImpossibleIsNamed) {
  const auto message = [](const fs::path& dir, const SessionInitOptions& o = {}) {
    try {
      init_session(dir, o);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  {
    StudioFolder f("no_board");
    fs::remove(f.root / "boards/rig_board.json");
    write_video(f.root / "sequences/walk/static/cam00.mp4", 3, 30);
    EXPECT_NE(message(f.root).find("boards/rig_board.json: no rig board"), std::string::npos) << message(f.root);
  }
  {
    StudioFolder f("stills_rate");
    write_stills(f.root / "sequences/walk/static/cam00", 0, 2);
    EXPECT_NE(message(f.root).find("take 'walk' is recorded as stills"), std::string::npos) << message(f.root);
    SessionInitOptions o;
    o.frame_rate_hz = 50;
    const SessionInit init = init_session(f.root, o);
    EXPECT_EQ(init.session.sequences.at(0).num_frames, 3);
    EXPECT_NEAR(init.session.sequences.at(0).frame_rate_hz, 50.0, 0);
  }
  {
    StudioFolder f("two_rates");
    write_video(f.root / "sequences/walk/static/cam00.mp4", 3, 30);
    write_video(f.root / "sequences/walk/static/cam01.mp4", 3, 25);
    EXPECT_NE(message(f.root).find("every camera of a take must run at one rate"), std::string::npos)
        << message(f.root);
  }
  {
    StudioFolder f("bad_video");
    write_text(f.root / "sequences/walk/static/cam00.mp4", "not a video");
    EXPECT_NE(message(f.root).find("cam00.mp4: does not open as a video"), std::string::npos) << message(f.root);
  }
  {
    StudioFolder f("no_takes");
    EXPECT_NE(message(f.root).find("no takes"), std::string::npos) << message(f.root);
    fs::create_directories(f.root / "sequences/walk/static");
    EXPECT_NE(message(f.root).find("no take with recordings"), std::string::npos) << message(f.root);
  }
  {
    StudioFolder f("bad_option");
    SessionInitOptions o;
    o.split = "test";
    EXPECT_NE(message(f.root, o).find("--split: expected train or validation"), std::string::npos);
  }
}
