// End to end through the store: a BVH written from the tracker body's own forward
// kinematics (6 channels on every joint, ZXY, millimetres, Y-up axes permuted as
// a mocap system would), a rig trajectory, two fisheye lenses -> run_annotate ->
// labels compared with the truth projection of the body's own label points and
// with the studio's visibility rule (synth/views.h: T < 0.5 along the ray, the
// label's own segments ignored) evaluated on the TRUE posed Gaussians; then
// resume, COCO export and schema validation. (tests/annotate links annotate and
// what it may use — core, storage, tracker — so the studio is rebuilt here from
// the tracker; the full synth session runs in the e2e figures.)
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>

#include <sys/wait.h>

#include <fmt/format.h>
#include <opencv2/core.hpp>

#include "storage/coco_export.h"
#include "annotate/labels.h"
#include "annotate/pipeline.h"
#include "core/camera_io.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/json_io.h"
#include "storage/store.h"
#include "annotate/bvh.h"
#include "tests/test_paths.h"
#include "tracker/body_model.h"
#include "test_lens.h"

using namespace egocap;
using namespace egocap::annotate;
using egocap::storage::CocoExportOptions;
using egocap::storage::CocoImageMode;
using egocap::storage::export_coco;
namespace fs = std::filesystem;

namespace {

using Motion = std::function<std::pair<Rigid3, tracker::Pose>(double)>;

// A smooth made-up motion inside the model's limits: turning, swaying, arms and legs swinging.
Motion make_motion() {
  return [](double t) {
    tracker::Pose p;
    for (int k = 0; k < tracker::kNumPoseParams; ++k) {
      const auto& d = tracker::pose_dofs()[k];
      const double mid = 0.5 * (d.min_rad + d.max_rad), half = 0.5 * (d.max_rad - d.min_rad);
      p[k] = mid + 0.6 * half * std::sin(1.3 * t + 0.7 * k);
    }
    const Rigid3 w(Eigen::Quaterniond(Eigen::AngleAxisd(0.5 * t, Vec3::UnitZ())) *
                       Eigen::Quaterniond(Eigen::AngleAxisd(0.1 * std::sin(t), Vec3::UnitY())),
                   Vec3(0.3 * std::sin(0.4 * t), 0.2 * t, 1.6));
    return std::make_pair(w, p);
  };
}

// Mocap world = studio axes permuted (x_m = y_w, y_m = z_w, z_m = x_w: "zxy"), millimetres.
const Rigid3 kMocapFromWorld = Rigid3(Mat3((Mat3() << 0, 1, 0, 0, 0, 1, 1, 0, 0).finished()), Vec3::Zero());

// A BVH of the body: joints in the tracker's tree with 6 channels each (local pose from FK),
// End Sites at the hand and foot label points, sampled at `rate_hz` from mocap time 0 = video
// time `start_s`, with Gaussian noise `noise_m` on every joint position.
std::string body_bvh(const tracker::BodyModel& body, const Motion& motion, double start_s, double duration_s,
                     double rate_hz, double noise_m, uint32_t seed) {
  Bvh b;
  b.frame_time_s = 1.0 / rate_hz;
  b.num_frames = static_cast<int>(std::ceil(duration_s * rate_hz)) + 1;
  std::vector<int> node_of_joint(kNumJoints);
  for (int j = 0; j < kNumJoints; ++j) {
    BvhJoint bj;
    bj.name = std::string(kJointNames[j]);
    bj.parent = kJointParent[j] < 0 ? -1 : node_of_joint[kJointParent[j]];
    bj.offset_m = j == 0 ? Vec3::Zero() : kMocapFromWorld.rotation * body.rest_offset(static_cast<Joint>(j));
    bj.channels = {BvhChannel::kXpos, BvhChannel::kYpos, BvhChannel::kZpos,
                   BvhChannel::kZrot, BvhChannel::kXrot, BvhChannel::kYrot};
    bj.first_channel = b.num_channels;
    b.num_channels += 6;
    node_of_joint[j] = static_cast<int>(b.joints.size());
    b.joints.push_back(bj);
    if (j == static_cast<int>(Joint::kRightWrist) || j == static_cast<int>(Joint::kLeftWrist) ||
        j == static_cast<int>(Joint::kRightAnkle) || j == static_cast<int>(Joint::kLeftAnkle)) {
      const Label l = j == static_cast<int>(Joint::kRightWrist)  ? Label::kRightHand
                      : j == static_cast<int>(Joint::kLeftWrist) ? Label::kLeftHand
                      : j == static_cast<int>(Joint::kRightAnkle) ? Label::kRightFoot
                                                                  : Label::kLeftFoot;
      BvhJoint site;
      site.name = bj.name + ".end";
      site.parent = node_of_joint[j];
      site.is_end_site = true;
      site.first_channel = b.num_channels;
      // The end site's offset lives in the joint frame of the BVH, which is the mocap-axes
      // version of the tracker's joint frame (see the rotation below).
      site.offset_m = kMocapFromWorld.rotation * body.label_offset(l);
      b.joints.push_back(site);
    }
  }
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0, 1);
  for (int f = 0; f < b.num_frames; ++f) {
    const auto [w, pose] = motion(start_s + f * b.frame_time_s);
    auto jp = body.joint_poses(w, pose);
    // BVH joint frames: mocap_from_joint_bvh = mocap_from_world * world_from_joint * world_from_mocap.
    std::array<Rigid3, kNumJoints> m;
    for (int j = 0; j < kNumJoints; ++j) {
      Rigid3 x = kMocapFromWorld * jp[j] * kMocapFromWorld.inverse();
      x.translation += noise_m * Vec3(n01(rng), n01(rng), n01(rng));
      m[j] = x;
    }
    for (int j = 0; j < kNumJoints; ++j) {
      const Rigid3 local = kJointParent[j] < 0 ? m[j] : m[kJointParent[j]].inverse() * m[j];
      const Vec3 e = local.rotation_matrix().eulerAngles(2, 0, 1);  // R = Rz Rx Ry
      const double row[6] = {local.translation.x(), local.translation.y(), local.translation.z(),
                             rad_to_deg(e[0]), rad_to_deg(e[1]), rad_to_deg(e[2])};
      b.motion.insert(b.motion.end(), row, row + 6);
    }
  }
  return format_bvh(b, {.metres_per_unit = 0.001, .precision = 12});
}

OCamCamera lens(double centre_dx) { return test::annotate_test_lens(centre_dx); }

struct Scene {
  fs::path dir;
  tracker::BodyModel body;
  Motion motion;
  std::vector<OCamCamera> lenses;
  std::vector<Rigid3> rig_from_cam;
  int frames = 12;
  double mocap_start_s = -0.137;  ///< video time of mocap frame 0
  storage::Store store;
};

Rigid3 world_from_rig_at(const Scene& s, double t) { return s.motion(t).first * tracker::default_head_from_rig(); }

// Builds the session folder + store. `noise_m` is the mocap noise. The frames'
// images are small black PNGs, or black at the lenses' size (1280x1024) when
// `full_size_images` (what the girth fit needs: mattes of the camera's size).
Scene make_scene(const std::string& name, double noise_m, int frames = 12, bool full_size_images = false) {
  const fs::path dir = fs::path(EGOCAP_TEST_TMP) / ("annotate_pipeline_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir / "mocap");
  tracker::BodyModel body;
  Motion motion = make_motion();
  // 50 Hz mocap starting 0.137 s before the video and covering it.
  write_text_file_atomic(dir / "mocap/walk.bvh", body_bvh(body, motion, -0.137, frames / 30.0 + 0.2, 50.0, noise_m, 5));
  Scene s{dir, body, motion, {lens(0), lens(-4.1)}, {tracker::default_rig_from_camera(true), tracker::default_rig_from_camera(false)},
          frames, -0.137, storage::Store::open(dir / "labels.db")};
  s.lenses[1].c = 1.0004;
  s.lenses[1].d = 0.0003;

  nlohmann::json manifest = {
      {"format", "egocap-session"},
      {"version", 1},
      {"name", name},
      {"subjects", {{{"id", "s01"}, {"split", "train"}}}},
      {"sequences", {{{"name", "walk"}, {"subject", "s01"}, {"kind", "capture"}, {"num_frames", frames},
                      {"frame_rate_hz", 30.0}, {"mocap", {{"file", "mocap/walk.bvh"}, {"format", "bvh"}}}}}}};
  auto& st = s.store;
  const auto sid = st.upsert_session({name, dir.string(), manifest});
  const auto subj = st.upsert_subject({sid, "s01", storage::Split::kTrain});
  std::vector<storage::CameraId> cams;
  const char* names[2] = {"fisheye_left", "fisheye_right"};
  for (int c = 0; c < 2; ++c)
    cams.push_back(st.upsert_camera({sid, names[c], storage::CameraKind::kFisheye, camera_model_to_json(s.lenses[c]),
                                     std::nullopt, s.rig_from_cam[c]}));
  const auto seq = st.upsert_sequence({sid, subj, "walk", storage::SequenceKind::kCapture, 30.0, frames});
  std::vector<storage::FrameRow> fr;
  for (int i = 0; i < frames; ++i) fr.push_back({seq, i, i / 30.0});
  const auto fids = st.upsert_frames(fr);
  std::vector<storage::RigPoseRow> poses;
  std::vector<storage::FrameImageRow> imgs;
  const cv::Mat black = full_size_images ? cv::Mat(image_height(s.lenses[0]), image_width(s.lenses[0]), CV_8UC3,
                                                   cv::Scalar(0, 0, 0))
                                         : cv::Mat(64, 80, CV_8UC3, cv::Scalar(0, 0, 0));
  for (int i = 0; i < frames; ++i) {
    storage::RigPoseRow p;
    p.frame = fids[i];
    if (i == 3) {
      p.status = storage::RigPoseStatus::kMissing;  // no rig pose: visibility 0
    } else {
      p.world_from_rig = world_from_rig_at(s, i / 30.0);
      p.status = i == 5 ? storage::RigPoseStatus::kSingleView : storage::RigPoseStatus::kOk;
      p.num_views = 3;
    }
    poses.push_back(p);
    for (int c = 0; c < 2; ++c) {
      const std::string rel = fmt::format("img/{}/{:06d}.png", names[c], i);
      fs::create_directories((dir / rel).parent_path());
      write_image(dir / rel, black);
      imgs.push_back({fids[i], cams[c], rel, storage::ImageStatus::kOk});
    }
  }
  st.upsert_rig_poses(poses);
  st.upsert_frame_images(imgs);
  return s;
}

// The studio's visibility rule (synth/views.h) on the true posed Gaussians.
double truth_transmittance(const tracker::PosedBody& posed, const Vec3& o, const Vec3& x, int label) {
  const int j = kLabelJoint[label], p = kJointParent[j];
  const Vec3 n = (x - o).normalized();
  const double len = (x - o).norm();
  double tau = 0;
  for (const auto& g : posed.gaussians) {
    if (g.joint == j || g.joint == p) continue;
    const Vec3 d = g.centre_in_world - o;
    const double mb = d.dot(n), perp2 = d.squaredNorm() - mb * mb;
    if (perp2 > 16 * g.sigma_m * g.sigma_m) continue;
    const double peak = g.density_per_m * std::exp(-perp2 / (2 * g.sigma_m * g.sigma_m));
    tau += peak * g.sigma_m * std::sqrt(kPi / 2) *
           (std::erf((len - mb) / (std::sqrt(2.0) * g.sigma_m)) + std::erf(mb / (std::sqrt(2.0) * g.sigma_m)));
  }
  return std::exp(-tau);
}

AnnotateOptions options_for(const Scene& s) {
  AnnotateOptions o;
  o.mapping = "egocap";
  o.units = "mm";
  o.axes = "zxy";  // x_mocap = y_world, y_mocap = z_world, z_mocap = x_world
  o.mocap_offset_s = -s.mocap_start_s;
  o.quiet = true;
  o.batch_frames = 5;
  return o;
}

struct Compare {
  std::vector<double> err_px;
  int agree = 0, total = 0;
};

// Truth: project the body's own labels; visibility by the studio's rule on the true Gaussians.
Compare compare_with_truth(Scene& s) {
  Compare out;
  const auto seq = *s.store.find_sequence(*s.store.find_session(s.store.sessions()[0].row.name), "walk");
  const auto frames = s.store.frames(seq);
  const auto cams = s.store.cameras(s.store.sessions()[0].id);
  for (const auto& f : frames) {
    const double t = f.row.timestamp_s;
    const auto [w, pose] = s.motion(t);
    const tracker::PosedBody posed = s.body.forward(w, pose);
    for (int c = 0; c < 2; ++c) {
      const auto rows = s.store.labels_2d(f.id, cams[c].id);
      std::vector<storage::Label2dRow> orig;
      for (const auto& r : rows)
        if (!r.mirrored_from) orig.push_back(r);
      EXPECT_EQ(orig.size(), 18u);
      const Rigid3 world_from_cam = world_from_rig_at(s, t) * s.rig_from_cam[c];
      const Rigid3 cam_from_world = world_from_cam.inverse();
      for (const auto& r : orig) {
        const int l = static_cast<int>(r.label);
        if (f.row.index == 3) {
          EXPECT_EQ(r.visibility, Visibility::kNotLabelled) << "frame without rig pose";
          continue;
        }
        if (f.row.index == 5) {
          EXPECT_TRUE(r.flags & storage::label_flags::kWeakRigPose);
        }
        const Vec3 x = posed.labels_in_world[l];
        const auto uv = s.lenses[c].project(cam_from_world * x);
        int v_truth = 0;
        if (uv && in_image(s.lenses[c], *uv)) {
          const double T = truth_transmittance(posed, world_from_cam.translation, x, l);
          v_truth = T < 0.5 ? 1 : 2;
          if (r.visibility != Visibility::kNotLabelled) out.err_px.push_back((r.uv_px - *uv).norm());
        }
        out.agree += static_cast<int>(r.visibility) == v_truth;
        ++out.total;
      }
    }
  }
  return out;
}

double percentile(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1) + 0.5))];
}

}  // namespace

TEST(Pipeline, AnnotatesAgainstTruthResumesAndExportsCoco) {
  Scene s = make_scene("clean", 0.0);
  const AnnotateOptions o = options_for(s);
  const AnnotateSummary sum = run_annotate(s.store, o);
  EXPECT_EQ(sum.sequences, 1);
  EXPECT_EQ(sum.frames, s.frames);
  EXPECT_EQ(sum.frames_without_rig_pose, 1);
  // 12 frames x (2 cameras + 1 mirrored) x 18 labels.
  EXPECT_EQ(sum.labels_written, 12 * 3 * 18);
  const Compare c = compare_with_truth(s);
  double mean = 0;
  for (double e : c.err_px) mean += e / c.err_px.size();
  RecordProperty("mean_px", std::to_string(mean));
  RecordProperty("visibility_agreement", std::to_string(double(c.agree) / c.total));
  ASSERT_GT(c.err_px.size(), 100u);
  // Noise-free mocap and true rig poses: the remaining error is the time interpolation
  // (50 Hz mocap slerped to the 30 Hz frames vs the continuous motion; measured 0.014 px
  // mean, 0.05 px p99), far inside the 0.5 / 1.5 px budget; visibility differs only
  // where the fitted body differs from the true one.
  EXPECT_LT(mean, 0.05);
  EXPECT_LT(percentile(c.err_px, 0.99), 0.2);
  EXPECT_GE(double(c.agree) / c.total, 0.98);

  // Resume: a second run finds the job done and writes nothing.
  const AnnotateSummary again = run_annotate(s.store, o);
  EXPECT_EQ(again.sequences, 0);
  EXPECT_EQ(again.sequences_skipped, 1);

  // Mirrored rows: right labels flipped onto the left camera.
  const auto sess = s.store.sessions()[0].id;
  const auto cams = s.store.cameras(sess);
  const auto frames = s.store.frames(*s.store.find_sequence(sess, "walk"));
  const auto rows = s.store.labels_2d(frames[0].id, cams[0].id);
  int mirrored = 0;
  for (const auto& r : rows)
    if (r.mirrored_from) {
      ++mirrored;
      EXPECT_TRUE(r.flags & storage::label_flags::kMirrored);
      const auto right = s.store.labels_2d(frames[0].id, cams[1].id);
      for (const auto& q : right)
        if (!q.mirrored_from && static_cast<int>(q.label) == kLabelFlip[static_cast<int>(r.label)] &&
            q.visibility != Visibility::kNotLabelled) {
          EXPECT_NEAR(r.uv_px.x(), 1279 - q.uv_px.x(), 1e-9);
          EXPECT_NEAR(r.uv_px.y(), q.uv_px.y(), 1e-9);
        }
    }
  EXPECT_EQ(mirrored, 18);

  // COCO export, validated by python3-jsonschema as a user would.
  const fs::path out = s.dir / "coco";
  CocoExportOptions co;
  co.out_dir = out;
  const auto ex = export_coco(s.store, co);
  EXPECT_EQ(ex.images, 12 * 3);
  EXPECT_EQ(ex.annotations, 12 * 3);
  EXPECT_EQ(ex.images_written, 12);  // the mirrored images (flipped)
  const nlohmann::json train = read_json_file(out / "train.json");
  EXPECT_EQ(train["images"][0]["id"], 1);
  EXPECT_EQ(train["annotations"][0]["id"], 1);
  EXPECT_EQ(train["categories"][0]["keypoints"].size(), 18u);
  EXPECT_EQ(train["categories"][0]["skeleton"][0], nlohmann::json({1, 2}));
  EXPECT_EQ(train["categories"][0]["oks_sigmas"].size(), 18u);
  for (const auto& a : train["annotations"]) {
    int n = 0;
    for (int k = 0; k < 18; ++k) n += a["keypoints"][3 * k + 2].get<int>() > 0;
    EXPECT_EQ(a["num_keypoints"].get<int>(), n);
  }
  // The frame without a rig pose has no labelled keypoints.
  EXPECT_EQ(train["annotations"][3 * 3]["num_keypoints"], 0);
  // Linked images resolve relative to the output folder.
  EXPECT_TRUE(fs::exists(out / train["images"][0]["file_name"].get<std::string>()));
  EXPECT_TRUE(read_json_file(out / "validation.json")["images"].empty());
  const std::string cmd = fmt::format(
      "/usr/bin/python3 -c \"import json,jsonschema,sys; s=json.load(open('{}')); "
      "[jsonschema.validate(json.load(open(f)), s) for f in sys.argv[1:]]\" {} {}",
      (fs::path(EGOCAP_SCHEMA_DIR) / "coco-keypoints.schema.json").string(), (out / "train.json").string(),
      (out / "validation.json").string());
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
}

// Mocap noise: how the label error grows (figures in the test log).
TEST(Pipeline, MocapNoiseGrowsTheError) {
  for (double noise : {0.005, 0.015}) {
    Scene s = make_scene(fmt::format("noise{}", noise), noise, 8);
    run_annotate(s.store, options_for(s));
    const Compare c = compare_with_truth(s);
    double mean = 0;
    for (double e : c.err_px) mean += e / c.err_px.size();
    const double p99 = percentile(c.err_px, 0.99);
    std::printf("mocap noise %.3f m: label error mean %.2f px, p99 %.2f px, visibility agreement %.1f %% (%d labels)\n",
                noise, mean, p99, 100.0 * c.agree / c.total, c.total);
    // A 1-2 cm joint error at 0.3-1.5 m from a ~320 px/rad lens is a few pixels: the
    // error must be clearly non-zero and grow with the noise, but stay bounded.
    EXPECT_GT(mean, 0.1);
    EXPECT_LT(mean, 60 * noise / 0.015);
  }
}

TEST(Pipeline, BadInputs) {
  Scene s = make_scene("bad", 0.0, 6);
  AnnotateOptions o = options_for(s);
  o.mapping = "captury";  // names the file lacks
  try {
    run_annotate(s.store, o);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("which"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("walk.bvh does not have"), std::string::npos) << e.what();
  }
  // An offset that runs past the clip's end (the clip is long enough: the offset is at fault).
  o = options_for(s);
  o.mocap_offset_s += 5.0;
  try {
    run_annotate(s.store, o);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("the offset is out of range"), std::string::npos) << e.what();
  }
  // The failed job is marked failed; a corrected run (same params) succeeds.
  o.allow_partial_mocap = true;
  const auto sum = run_annotate(s.store, o);
  EXPECT_EQ(sum.visible + sum.occluded, 0);
}

// Issue 15 item 12: mocap in the wrong frame. The scene's mocap is Y-up with its
// axes permuted ("zxy"); read as Z-up (z_up) or with its up axis laid flat
// ("yzx") its head lands 2 m from the rig, every label off by hundreds of
// pixels yet "visible". The head must stay near the rig in every frame: refused,
// naming the options and the axes that fit, and nothing written. (The default
// y_up also reads mocap y as up: it only turns this subject, who stays within
// 0.4 m of the studio's origin, about the vertical — the head stays near the
// rig; the silhouettes are what would tell.)
TEST(Pipeline, MocapInTheWrongFrameIsRefused) {
  Scene s = make_scene("axes", 0.0, 6);
  for (const char* axes : {"z_up", "yzx"}) {
    AnnotateOptions o = options_for(s);
    o.axes = axes;
    try {
      run_annotate(s.store, o);
      FAIL() << "--axes " << axes << ": expected an InputError";
    } catch (const InputError& e) {
      const std::string w = e.what();
      EXPECT_NE(w.find("the mocap's head is"), std::string::npos) << w;
      EXPECT_NE(w.find(fmt::format("--axes (now '{}'", axes)), std::string::npos) << w;
      // The scene's own axes keep the head 0.15 m from the cameras' centre (the rig's mount).
      EXPECT_NE(w.find("within the limit in every frame with "), std::string::npos) << w;
      EXPECT_NE(w.find("zxy (median 0.1"), std::string::npos) << w;
      EXPECT_NE(w.find("--units (now 'mm')"), std::string::npos) << w;
      EXPECT_NE(w.find("--mocap-offset"), std::string::npos) << w;
    }
  }
  const auto sess = s.store.sessions()[0].id;
  const auto frames = s.store.frames(*s.store.find_sequence(sess, "walk"));
  for (const auto& c : s.store.cameras(sess)) EXPECT_TRUE(s.store.labels_2d(frames[0].id, c.id).empty());
  // The right axes pass; so does the wrong one with the check off (the old behaviour).
  EXPECT_EQ(run_annotate(s.store, options_for(s)).sequences, 1);
  AnnotateOptions off = options_for(s);
  off.axes = "z_up";
  off.max_head_to_rig_m = 0;
  EXPECT_EQ(run_annotate(s.store, off).sequences, 1);
}

// A rig pose 0.7 m off in one frame of 24 (a single view's wrong planar pose,
// as track-rig once stored): the mocap is placed right everywhere else, so the
// frame is left unlabelled and counted, not the run refused; the other frames'
// labels are those of a clean run. Two glitches in 24 frames (8 %, above the
// 5 % tolerated) refuse the run as a misplaced mocap would.
TEST(Pipeline, ARigPoseGlitchLeavesItsFrameUnlabelled) {
  Scene s = make_scene("glitch", 0.0, 24);
  const auto sess = s.store.sessions()[0].id;
  const auto seq = *s.store.find_sequence(sess, "walk");
  const auto frames = s.store.frames(seq);
  std::vector<storage::RigPoseRow> clean = s.store.rig_poses(seq);
  const auto glitch = [&](std::vector<int> indices) {
    std::vector<storage::RigPoseRow> rows = clean;
    for (auto& r : rows)
      for (const int i : indices)
        if (r.frame == frames[static_cast<size_t>(i)].id && r.world_from_rig)
          r.world_from_rig->translation += Vec3(0.7, 0.0, 0.0);
    s.store.upsert_rig_poses(rows);
  };
  const auto cams = s.store.cameras(sess);
  AnnotateOptions o = options_for(s);
  glitch({10});
  const AnnotateSummary sum = run_annotate(s.store, o);
  EXPECT_EQ(sum.frames_rig_pose_rejected, 1);
  EXPECT_EQ(sum.frames_without_rig_pose, 2);  // the scene's own frame 3 and the glitch
  EXPECT_NE(sum.brief().find("1 of them: the rig pose disagrees with the mocap's head"), std::string::npos) << sum.brief();
  for (const auto& c : cams)
    for (const auto& r : s.store.labels_2d(frames[10].id, c.id)) EXPECT_EQ(r.visibility, Visibility::kNotLabelled);
  std::map<std::pair<int64_t, int>, Vec2> glitched;
  for (const auto& f : frames)
    for (const auto& r : s.store.labels_2d(f.id, cams[0].id))
      if (!r.mirrored_from) glitched[{f.id.value, static_cast<int>(r.label)}] = r.uv_px;
  s.store.upsert_rig_poses(clean);
  o.max_rig_disagreement_fraction = 0.05 + 1e-9;  // another job: the clean run's labels
  run_annotate(s.store, o);
  int compared = 0;
  for (const auto& f : frames) {
    if (f.row.index == 10 || f.row.index == 3) continue;
    for (const auto& r : s.store.labels_2d(f.id, cams[0].id)) {
      if (r.mirrored_from || r.visibility == Visibility::kNotLabelled) continue;
      EXPECT_EQ(r.uv_px, (glitched[{f.id.value, static_cast<int>(r.label)}])) << "frame " << f.row.index;
      ++compared;
    }
  }
  EXPECT_GT(compared, 100);
  glitch({10, 17});
  o.max_rig_disagreement_fraction = 0.04;  // a new job (the first one is done); still one frame tolerated
  try {
    run_annotate(s.store, o);
    FAIL() << "two glitches in 24 frames: expected an InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("2 of 23 frames with a rig pose beyond 0.60 m"), std::string::npos) << e.what();
  }
}

// The same through the command, where the message is what a user reads (exit 2).
TEST(Pipeline, MocapInTheWrongFrameCli) {
  ASSERT_TRUE(fs::exists(EGOCAP_CLI)) << EGOCAP_CLI << ": every test target depends on egocap";
  Scene s = make_scene("axes_cli", 0.0, 4);
  const fs::path log = s.dir / "cli.log";
  const std::string cmd = fmt::format("'{}' annotate --db '{}' --mapping egocap --units mm --axes z_up --mocap-offset {} "
                                      "> '{}' 2>&1",
                                      EGOCAP_CLI, (s.dir / "labels.db").string(), -s.mocap_start_s, log.string());
  const int rc = std::system(cmd.c_str());
  std::ifstream f(log);
  const std::string out((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  EXPECT_TRUE(WIFEXITED(rc) && WEXITSTATUS(rc) == 2) << out;
  EXPECT_NE(out.find("the mocap is not in the studio's frame"), std::string::npos) << out;
  EXPECT_NE(out.find("zxy (median 0.1"), std::string::npos) << out;
}

// Issue 15 items 5 and 15: the girth fit judged. Mattes are stubbed (annotate
// does not key images; the CLI wires augment's keyer): an empty one is what a
// mocap in the wrong place or frames without the subject give — nothing keyed
// where the body is (soft IoU 0) — and is refused; a uniform grey one (frames
// that show no wearer) drove the fit to the top of its range, 1.349 with the
// chest at 1.69, and those girths were used. Now the default girth is used, the
// summary says why and what the fit would have changed.
TEST(Pipeline, GirthFitThatSeesNoBodyIsNotUsed) {
  Scene s = make_scene("girth", 0.0, 6, /*full_size_images=*/true);
  AnnotateOptions o = options_for(s);
  o.girth_fit_frames = 2;
  o.silhouette_alpha = [](const cv::Mat& bgr) { return cv::Mat(bgr.size(), CV_32F, cv::Scalar(0.0f)); };
  try {
    run_annotate(s.store, o);
    FAIL() << "expected an InputError";
  } catch (const InputError& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("soft IoU 0.000"), std::string::npos) << w;
    EXPECT_NE(w.find("the mocap does not match the fisheye images"), std::string::npos) << w;
    for (const char* option : {"--axes (now 'zxy')", "--units (now 'mm')", "--mocap-offset (now 0.137 s)"})
      EXPECT_NE(w.find(option), std::string::npos) << option << " in " << w;
  }
  o.silhouette_alpha = [](const cv::Mat& bgr) { return cv::Mat(bgr.size(), CV_32F, cv::Scalar(0.45f)); };
  const AnnotateSummary grey = run_annotate(s.store, o);
  ASSERT_EQ(grey.girths.size(), 1u);
  const auto& g = grey.girths[0];
  EXPECT_EQ(g.scale, 1.0);
  for (double x : g.joints) EXPECT_EQ(x, 1.0);
  ASSERT_TRUE(g.soft_iou.has_value());
  EXPECT_NE(g.how.find("rejected (girth 1.349 at the top of its range [0.750, 1.350]"), std::string::npos) << g.how;
  EXPECT_NE(g.how.find("it would have changed the visibility of"), std::string::npos) << g.how;
  EXPECT_NE(grey.brief().find(fmt::format("soft IoU {:.3f}", *g.soft_iou)), std::string::npos) << grey.brief();
  // The labels are those of the default girth given outright.
  AnnotateOptions given = options_for(s);
  given.girth_scale = 1.0;
  const AnnotateSummary one = run_annotate(s.store, given);
  EXPECT_EQ(one.visible, grey.visible);
  EXPECT_EQ(one.occluded, grey.occluded);
  EXPECT_EQ(one.not_labelled, grey.not_labelled);
}
