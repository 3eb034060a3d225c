// End to end: `egocap synth` writes a session whose truth agrees with its images.
#include <sys/wait.h>

#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "core/random.h"
#include "capture/session.h"
#include "core/camera_io.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/json_io.h"
#include "synth/session_synth.h"
#include "synth/studio.h"
#include "synth/views.h"
#include "tests/test_paths.h"

namespace egocap::synth {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

fs::path tmp_dir(const std::string& name) {
  // Per process: ctest runs each test in its own process, in parallel.
  const fs::path d = fs::path(EGOCAP_TEST_TMP) / ("synth_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  return d;
}

int run_cli(const std::string& args) {
  const std::string cmd = std::string(EGOCAP_CLI) + " --quiet " + args + " > /dev/null 2>&1";
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

/// One small session shared by the tests below (gesture: the right hand
/// passes over the head, so some labels and board corners are hidden).
class SynthSession : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(tmp_dir("session"));
    SynthOptions o;
    o.out_dir = *dir_;
    o.frames = 6;
    o.calibration_frames = 2;
    o.cameras = 4;
    o.width = 320;
    o.height = 256;
    o.motion = "gesture";
    o.quiet = true;
    o.seed = 3;
    synthesize_session(o);
  }
  static void TearDownTestSuite() { delete dir_; }
  static fs::path* dir_;
};
fs::path* SynthSession::dir_ = nullptr;

TEST_F(SynthSession, ManifestAndTruthValidate) {
  const capture::Session s = capture::read_session(*dir_);  // schema + cross-references + files exist
  ASSERT_EQ(s.sequences.size(), 3u);
  EXPECT_EQ(s.sequences[0].kind, storage::SequenceKind::kCapture);
  EXPECT_EQ(s.sequences[1].kind, storage::SequenceKind::kFisheyeCalibration);
  EXPECT_EQ(s.sequences[2].kind, storage::SequenceKind::kHandEye);
  EXPECT_EQ(s.static_cameras.size(), 4u);
  EXPECT_TRUE(fs::exists(s.sequences[0].static_views.at("cam00").frame_path(5)));
  EXPECT_TRUE(fs::exists(s.sequences[0].fisheye_views.at("fisheye_right").frame_path(5)));
  // Calibrations load with the core readers.
  const CameraCalibration cam = load_camera_file(s.static_cameras[0].calibration.value());
  EXPECT_TRUE(cam.cam_from_world.has_value());
  const CameraCalibration fish = load_camera_file(s.fisheye_cameras[0].calibration.value());
  EXPECT_EQ(image_width(fish.model), 320);
  // Truth files against their schemas (valijson through core).
  const fs::path t = *dir_ / "truth";
  validate_json(read_json_file(t / "studio.json"), "truth-studio", "studio.json");
  validate_json(read_json_file(t / "mocap.json"), "truth-mocap", "mocap.json");
  validate_json(read_json_file(t / "rig.json"), "rig", "rig.json");
  validate_json(read_json_file(t / "gesture/rig_poses.json"), "truth-rig-poses", "rig_poses.json");
  validate_json(read_json_file(t / "gesture/body_poses.json"), "truth-body-poses", "body_poses.json");
  validate_json(read_json_file(t / "gesture/labels3d.json"), "truth-labels3d", "labels3d.json");
  validate_json(read_json_file(t / "gesture/labels2d_fisheye_left.json"), "truth-labels2d", "labels2d");
  validate_json(read_json_file(t / "gesture/board_corners.json"), "truth-board-corners", "board_corners");
  validate_json(read_json_file(t / "hand_eye/board_corners.json"), "truth-board-corners", "board_corners");
  validate_json(read_json_file(t / "fisheye_calibration/rig_poses.json"), "truth-rig-poses", "rig_poses");
  // And once more with Debian's python3-jsonschema (an independent validator).
  const std::string py = "/usr/bin/python3 -c \"import json,jsonschema,sys; "
                         "jsonschema.validate(json.load(open(sys.argv[1])), json.load(open(sys.argv[2])))\" ";
  for (const auto& [file, schema] : std::map<std::string, std::string>{
           {"session.json", "session-manifest"},
           {"truth/gesture/labels2d_fisheye_right.json", "truth-labels2d"},
           {"truth/mocap.json", "truth-mocap"},
           {"truth/studio.json", "truth-studio"}}) {
    const std::string cmd = py + (*dir_ / file).string() + " " +
                            (fs::path(EGOCAP_SCHEMA_DIR) / (schema + ".schema.json")).string();
    EXPECT_EQ(std::system(cmd.c_str()), 0) << file;
  }
}

TEST_F(SynthSession, RigPoseFollowsTheHeadJoint) {
  const json studio = read_json_file(*dir_ / "truth/studio.json");
  const Rigid3 head_from_rig = rigid_from_json(studio["head_from_rig"], "head_from_rig");
  const json rig = read_json_file(*dir_ / "truth/gesture/rig_poses.json");
  const json l3 = read_json_file(*dir_ / "truth/gesture/labels3d.json");
  ASSERT_EQ(rig["frames"].size(), 6u);
  for (int i = 0; i < 6; ++i) {
    const Rigid3 world_from_rig = rigid_from_json(rig["frames"][i]["world_from_rig"], "rig");
    const auto& h = l3["frames"][i]["points_m"][0];
    const Vec3 head(h[0].get<double>(), h[1].get<double>(), h[2].get<double>());
    // The head label is the head joint, the body's root: rig = head · head_from_rig.
    const Vec3 head_in_rig = world_from_rig.inverse() * head;
    EXPECT_LT((head_in_rig - head_from_rig.inverse().translation).norm(), 1e-9);
    const Rigid3 world_from_head = rigid_from_json(rig["frames"][i]["world_from_head"], "head");
    EXPECT_LT(translation_distance_m(world_from_head * head_from_rig, world_from_rig), 1e-9);
    EXPECT_LT(rotation_distance_rad(world_from_head * head_from_rig, world_from_rig), 1e-9);
  }
}

TEST_F(SynthSession, LabelVisibilityAgreesWithTheAlphaMasks) {
  const json studio = read_json_file(*dir_ / "truth/studio.json");
  int visible = 0, occluded = 0, outside = 0;
  for (const std::string cam : {"fisheye_left", "fisheye_right"}) {
    const json l2 = read_json_file(*dir_ / ("truth/gesture/labels2d_" + cam + ".json"));
    for (int i = 0; i < 6; ++i) {
      const cv::Mat alpha = read_image(*dir_ / "truth/gesture" / ("alpha_" + cam) / cv::format("%06d.png", i));
      ASSERT_EQ(alpha.type(), CV_8U);
      const cv::Mat garment = read_image(*dir_ / "truth/gesture" / ("garment_" + cam) / cv::format("%06d.png", i));
      const json& kps = l2["frames"][i]["keypoints"];
      for (int l = 0; l < static_cast<int>(kps.size()); ++l) {
        const json& kp = kps[l];
        const int vis = kp[2].get<int>();
        if (vis == 0) {
          ++outside;
          continue;
        }
        const int u = static_cast<int>(std::lround(kp[0].get<double>()));
        const int v = static_cast<int>(std::lround(kp[1].get<double>()));
        ASSERT_TRUE(u >= 0 && v >= 0 && u < 320 && v < 256);
        // Visible: the label lies on the body (alpha > 0.5); occluded: a closer body
        // part covers the pixel, so alpha is high there too. Hands and feet are end
        // points at the tip of their segment (the body model puts the toe point at
        // the front end of the foot Gaussians, where coverage falls to ~0.3 at this
        // resolution): for them the body must cover a pixel within 2 px.
        const bool end_point = l == 5 || l == 9 || l == 13 || l == 17;
        const int r = end_point ? 2 : 0;
        const cv::Rect win = cv::Rect(u - r, v - r, 2 * r + 1, 2 * r + 1) & cv::Rect(0, 0, 320, 256);
        double a_max = 0;
        cv::minMaxLoc(alpha(win), nullptr, &a_max);
        EXPECT_GT(a_max, 127) << cam << " frame " << i << " label " << l << " vis " << vis;
        cv::minMaxLoc(garment(win), nullptr, &a_max);
        EXPECT_GT(a_max, 0) << cam << " frame " << i << " label " << l;
        (vis == 2 ? visible : occluded)++;
      }
    }
  }
  EXPECT_GT(visible, 20);
  EXPECT_GT(occluded + outside, 0);
}

TEST_F(SynthSession, FisheyeImagesAreBlackOutsideTheImageCircle) {
  const capture::Session s = capture::read_session(*dir_);
  const OCamCamera cam = load_ocam_txt(s.fisheye_cameras[0].calibration.value());
  const cv::Mat img = read_image(s.sequences[0].fisheye_views.at("fisheye_left").frame_path(0));
  int checked = 0;
  for (int v = 0; v < img.rows; v += 3)
    for (int u = 0; u < img.cols; u += 3) {
      const auto ray = cam.unproject(Vec2(u, v));
      const bool inside = ray && std::acos(std::clamp(ray->z() / ray->norm(), -1.0, 1.0)) < cam.max_angle_rad - 0.02;
      const bool outside = !ray || std::acos(std::clamp(ray->z() / ray->norm(), -1.0, 1.0)) > cam.max_angle_rad + 0.02;
      const cv::Vec3b p = img.at<cv::Vec3b>(v, u);
      if (outside) {
        EXPECT_EQ(p, cv::Vec3b(0, 0, 0));
        ++checked;
      } else if (inside) {
        EXPECT_GT(p[0] + p[1] + p[2], 30);  // green studio or body, never black
      }
    }
  EXPECT_GT(checked, 100);  // the 320×256 image has corners outside the circle
}

TEST_F(SynthSession, RefusesToOverwriteWithoutForce) {
  EXPECT_EQ(run_cli("synth --out " + dir_->string() + " --frames 1 --calib-frames 0"), 2);
  EXPECT_TRUE(fs::exists(*dir_ / "session.json"));
}

// --video: every camera view of every sequence is one mp4 (OpenCV's
// VideoWriter, FFmpeg's MPEG-4 Part 2 'mp4v' in Debian's build) that
// cv::VideoCapture reads back with the right number and size of frames, and
// each decoded frame is the PNG the same options write without --video, up to
// the codec's loss: mean |difference| < 6 grey levels (measured ≈ 1–2 on these
// smooth 160×128 views at the writer's default quality; sensor noise σ 2 is
// not kept by the codec, which is what most of the difference is).
TEST(SynthVideo, Mp4ViewsDecodeToThePngFrames) {
  SynthOptions o;
  o.frames = 5;
  o.calibration_frames = 0;
  o.cameras = 2;
  o.width = 160;
  o.height = 128;
  o.motion = "walk";
  o.quiet = true;
  o.seed = 9;
  o.out_dir = tmp_dir("video_png");
  synthesize_session(o);
  const fs::path png_dir = o.out_dir;
  o.video = true;
  o.out_dir = tmp_dir("video_mp4");
  synthesize_session(o);
  const capture::Session png = capture::read_session(png_dir);
  const capture::Session mp4 = capture::read_session(o.out_dir);
  ASSERT_EQ(mp4.sequences.size(), 1u);
  const capture::SessionSequence& seq = mp4.sequences[0];
  int views = 0;
  auto check = [&](const std::string& cam, const capture::ViewSource& view, const capture::ViewSource& png_view) {
    ASSERT_TRUE(view.video.has_value()) << cam;
    EXPECT_EQ(view.video->extension(), ".mp4");
    cv::VideoCapture cap(view.video->string());
    ASSERT_TRUE(cap.isOpened()) << *view.video;
    int n = 0;
    cv::Mat frame;
    while (cap.read(frame)) {
      ASSERT_EQ(frame.cols, 160);
      ASSERT_EQ(frame.rows, 128);
      ASSERT_LT(n, seq.num_frames) << "more frames than written";
      const cv::Mat ref = read_image(png_view.frame_path(n));
      cv::Mat diff;
      cv::absdiff(frame, ref, diff);
      EXPECT_LT(cv::mean(diff)[0], 6.0) << cam << " frame " << n;
      ++n;
    }
    EXPECT_EQ(n, seq.num_frames) << cam;
    ++views;
  };
  for (const auto& [cam, view] : seq.static_views) check(cam, view, png.sequences[0].static_views.at(cam));
  for (const auto& [cam, view] : seq.fisheye_views) check(cam, view, png.sequences[0].fisheye_views.at(cam));
  EXPECT_EQ(views, 4);
}

std::map<std::string, std::string> hash_tree(const fs::path& root) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(root)) {
    if (!e.is_regular_file()) continue;
    std::ifstream f(e.path(), std::ios::binary);
    std::stringstream ss;
    ss << f.rdbuf();
    const std::string data = ss.str();
    // FNV-1a 64 of the bytes plus the size.
    out[fs::relative(e.path(), root).string()] = std::to_string(fnv1a64(data)) + ":" + std::to_string(data.size());
  }
  return out;
}

TEST(SynthCli, SameSeedSameBytesOtherSeedOtherBytes) {
  // Own parent folder: the leftover check below must not see other tests' work in progress.
  const fs::path parent = tmp_dir("det");
  const fs::path a = parent / "a", b = parent / "b", c = parent / "c";
  fs::create_directories(parent);
  const std::string args = " --frames 2 --calib-frames 1 --cameras 2 --resolution 160x128 --board checkerboard";
  ASSERT_EQ(run_cli("synth --out " + a.string() + args + " --seed 9"), 0);
  ASSERT_EQ(run_cli("synth --out " + b.string() + args + " --seed 9"), 0);
  ASSERT_EQ(run_cli("synth --out " + c.string() + args + " --seed 10"), 0);
  const auto ha = hash_tree(a), hb = hash_tree(b), hc = hash_tree(c);
  EXPECT_GT(ha.size(), 20u);
  EXPECT_EQ(ha, hb);
  EXPECT_NE(ha.at("sequences/walk/static/cam00/000000.png"), hc.at("sequences/walk/static/cam00/000000.png"));
  // Nothing half-written is left beside the targets.
  for (const auto& e : fs::directory_iterator(a.parent_path()))
    EXPECT_EQ(e.path().filename().string().find(".synth-tmp"), std::string::npos) << e.path();
}

// --sequences: the kept sequences are byte for byte those of the full session
// (the test fixtures rely on it: a hand_eye-only fixture stands for the
// hand_eye sequence of a full studio session), the others are not written,
// and the manifest reads back with only the kept ones.
TEST(SynthCli, SequencesKeepsOnlyTheNamedKindsWithTheSameBytes) {
  const fs::path parent = tmp_dir("seqs");
  fs::create_directories(parent);
  const fs::path full = parent / "full", he = parent / "he", cap = parent / "cap";
  const std::string args = " --frames 2 --calib-frames 2 --cameras 2 --resolution 160x128 --board aprilgrid --seed 4";
  ASSERT_EQ(run_cli("synth --out " + full.string() + args), 0);
  ASSERT_EQ(run_cli("synth --out " + he.string() + args + " --sequences hand_eye"), 0);
  ASSERT_EQ(run_cli("synth --out " + cap.string() + args + " --sequences capture,fisheye_calibration"), 0);
  const auto hf = hash_tree(full), hh = hash_tree(he), hc = hash_tree(cap);
  int he_files = 0, cap_files = 0;
  for (const auto& [name, hash] : hh) {
    ASSERT_EQ(name.find("sequences/walk"), std::string::npos) << name;
    ASSERT_EQ(name.find("fisheye_calibration"), std::string::npos) << name;
    if (name.rfind("sequences/hand_eye/", 0) == 0 || name.rfind("truth/hand_eye/", 0) == 0) {
      EXPECT_EQ(hash, hf.at(name)) << name;
      ++he_files;
    }
  }
  for (const auto& [name, hash] : hc) {
    ASSERT_EQ(name.find("hand_eye"), std::string::npos) << name;
    if (name.rfind("sequences/", 0) == 0 || name.rfind("truth/walk/", 0) == 0 ||
        name.rfind("truth/fisheye_calibration/", 0) == 0) {
      EXPECT_EQ(hash, hf.at(name)) << name;
      ++cap_files;
    }
  }
  EXPECT_EQ(he_files, 2 * (2 + 2) + 2);  // 2 frames of 2 static + 2 fisheye views; rig poses, corners
  EXPECT_GT(cap_files, 2 * 4 + 2 * 2);
  const capture::Session s = capture::read_session(he);
  ASSERT_EQ(s.sequences.size(), 1u);
  EXPECT_EQ(s.sequences[0].name, "hand_eye");
  // Unknown kinds and calibration kinds without calibration frames are refused.
  EXPECT_EQ(run_cli("synth --out " + (parent / "x").string() + args + " --sequences capture,walking"), 2);
  EXPECT_EQ(run_cli("synth --out " + (parent / "y").string() + " --calib-frames 0 --sequences hand_eye"), 2);
  EXPECT_FALSE(fs::exists(parent / "x"));
  EXPECT_FALSE(fs::exists(parent / "y"));
}

TEST(SynthCli, BadOptionsAreInputErrors) {
  const fs::path d = tmp_dir("bad");
  EXPECT_EQ(run_cli("synth --out " + d.string() + " --resolution 12by5"), 2);
  EXPECT_EQ(run_cli("synth --out " + d.string() + " --motion moonwalk"), 2);
  EXPECT_EQ(run_cli("synth --out " + d.string() + " --motion /nonexistent.bvh"), 2);
  EXPECT_FALSE(fs::exists(d / "session.json"));
  // The library names its fields, not the CLI's flags (the estimator convention).
  synth::SynthOptions o;
  o.out_dir = d;
  o.frames = 0;
  try {
    o.validate();
    ADD_FAILURE() << "frames 0 accepted";
  } catch (const InputError& e) {
    EXPECT_STREQ(e.what(), "synth options: frames: expected 1..100000, got 0");
  }
  o.frames = 3;
  o.cameras = 1;
  EXPECT_THROW(o.validate("here"), InputError);
}

}  // namespace
}  // namespace egocap::synth
