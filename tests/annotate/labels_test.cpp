// Projection, visibility, occlusion, mirroring and time sync, on a hand-made
// rig/camera/skeleton (an equidistant OCam lens whose pixels have a closed form)
// and on the tracker's body model.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <random>
#include <regex>
#include <utility>

#include <fmt/format.h>

#include "annotate/bvh.h"
#include "annotate/labels.h"
#include "annotate/mapping.h"
#include "annotate/occlusion.h"
#include "core/error.h"
#include "tests/test_paths.h"
#include "tracker/body_model.h"
#include "test_lens.h"

using namespace egocap;
using namespace egocap::annotate;

namespace {

// Equidistant fisheye rho = f * alpha, centred, identity affine.
OCamCamera equidistant_lens(double f = 320) { return test::equidistant_ocam_lens(f, 511.5, 639.5, 2.5); }

// The same projection written out independently (OCamCalib's world2cam with its axes mapped to OpenCV's frame).
Vec2 equidistant_pixel(const Vec3& p, double f = 320) {
  const double n = std::hypot(p.x(), p.y());
  const double alpha = std::atan2(n, p.z());
  return {639.5 + f * alpha * p.x() / n, 511.5 + f * alpha * p.y() / n};
}

std::array<Vec3, kNumLabels> rest_labels(const tracker::BodyModel& m, const Rigid3& world_from_head) {
  return m.forward(world_from_head, tracker::Pose{}).labels_in_world;
}

}  // namespace

TEST(Labels, ProjectionMatchesClosedFormAndMarksOutsideAsZero) {
  RigCamera cam{"fisheye_left", equidistant_lens(),
                Rigid3(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Vec3(1, 2, 0.5).normalized())), Vec3(0.02, 0.17, -0.01))};
  const Rigid3 world_from_rig(Eigen::Quaterniond(Eigen::AngleAxisd(-1.1, Vec3(0.2, -0.4, 1).normalized())),
                              Vec3(0.4, -0.3, 1.6));
  const Rigid3 cam_from_world = (world_from_rig * cam.rig_from_camera).inverse();
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  int checked = 0, outside = 0;
  for (int trial = 0; trial < 200; ++trial) {
    Labels3d pts;
    for (auto& p : pts) p = cam_from_world.inverse() * Vec3(u(rng), u(rng), u(rng) + 0.2);
    const Labels2d out = project_labels(pts, world_from_rig, cam, nullptr);
    for (int l = 0; l < kNumLabels; ++l) {
      const Vec3 pc = cam_from_world * pts[l];
      const double alpha = std::atan2(std::hypot(pc.x(), pc.y()), pc.z());
      const Vec2 expect = equidistant_pixel(pc);
      const bool in_fov = alpha <= deg_to_rad(95);
      const bool in_img = expect.x() >= -0.5 && expect.x() < 1279.5 && expect.y() >= -0.5 && expect.y() < 1023.5;
      if (in_fov && in_img) {
        ASSERT_EQ(out[l].visibility, Visibility::kVisible);
        // The two computations differ only by rounding: 1e-9 px.
        EXPECT_NEAR((out[l].uv_px - expect).norm(), 0, 1e-9);
        ++checked;
      } else {
        EXPECT_EQ(out[l].visibility, Visibility::kNotLabelled);
        EXPECT_TRUE(std::isnan(out[l].uv_px.x()));
        ++outside;
      }
    }
  }
  EXPECT_GT(checked, 1000);
  EXPECT_GT(outside, 100);
}

TEST(Labels, OutsideTheLensImageCircleIsNotLabelled) {
  // A lens file whose polynomials are valid to 95° but whose lens lights only a
  // 440 px circle (the ray at 78.8° with f = 320 px/rad, off the distortion
  // centre by (4, -3) px, as a real lens's barrel is): labels between the circle
  // and the valid field of view fall on the black border — visibility 0 there
  // (issue 15, item 11), unchanged inside.
  RigCamera cam{"fisheye_left", equidistant_lens(), Rigid3::identity()};
  RigCamera with_circle = cam;
  const ImageCircle circle{Vec2(639.5 + 4, 511.5 - 3), 440.0};
  std::get<OCamCamera>(with_circle.model).image_circle = circle;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  int visible_before = 0, changed = 0, kept = 0;
  for (int trial = 0; trial < 300; ++trial) {
    Labels3d pts;
    for (auto& p : pts) p = Vec3(u(rng), u(rng), u(rng) + 0.2);
    const Labels2d before = project_labels(pts, Rigid3::identity(), cam, nullptr);
    const Labels2d after = project_labels(pts, Rigid3::identity(), with_circle, nullptr);
    for (int l = 0; l < kNumLabels; ++l) {
      if (before[l].visibility == Visibility::kNotLabelled) {
        EXPECT_EQ(after[l].visibility, Visibility::kNotLabelled);
        continue;
      }
      ++visible_before;
      // The pixel written out independently of the model (equidistant lens).
      const Vec2 px = equidistant_pixel(pts[l]);
      if ((px - circle.centre_px).norm() > circle.radius_px) {
        EXPECT_EQ(after[l].visibility, Visibility::kNotLabelled) << px.transpose();
        EXPECT_TRUE(std::isnan(after[l].uv_px.x()));
        ++changed;
      } else {
        EXPECT_EQ(after[l].visibility, before[l].visibility);
        EXPECT_EQ(after[l].uv_px, before[l].uv_px);
        ++kept;
      }
    }
  }
  EXPECT_GT(changed, 200);  // ~10 % of these labels lie between the circle and 95°
  EXPECT_GT(kept, 1000);
  EXPECT_EQ(changed + kept, visible_before);
}

TEST(Labels, MirrorTwiceIsIdentityAndSwapsSides) {
  for (int l = 0; l < kNumLabels; ++l) EXPECT_EQ(kLabelFlip[kLabelFlip[l]], l);
  Labels2d a;
  for (int l = 0; l < kNumLabels; ++l) {
    a[l].uv_px = Vec2(10.0 * l + 0.25, 3.0 * l);
    a[l].visibility = static_cast<Visibility>(l % 3);
  }
  const Labels2d m = mirror_labels(a, 1280);
  // Right wrist (4) becomes left wrist (8), at u' = 1279 - u.
  EXPECT_DOUBLE_EQ(m[8].uv_px.x(), 1279 - a[4].uv_px.x());
  EXPECT_DOUBLE_EQ(m[8].uv_px.y(), a[4].uv_px.y());
  EXPECT_EQ(m[8].visibility, a[4].visibility);
  EXPECT_DOUBLE_EQ(m[0].uv_px.x(), 1279 - a[0].uv_px.x());  // head stays head
  const Labels2d mm = mirror_labels(m, 1280);
  for (int l = 0; l < kNumLabels; ++l) {
    EXPECT_EQ(mm[l].uv_px, a[l].uv_px);
    EXPECT_EQ(mm[l].visibility, a[l].visibility);
  }
  // The pixel centre convention: the first column maps onto the last.
  Labels2d edge;
  edge[0].uv_px = Vec2(0, 5);
  EXPECT_DOUBLE_EQ(mirror_labels(edge, 1280)[0].uv_px.x(), 1279);
}

TEST(Occlusion, SideViewHidesTheFarSide) {
  tracker::BodyModel model;
  // Upright, facing +x, head centre at 1.65 m.
  const Rigid3 world_from_head(Eigen::Quaterniond::Identity(), Vec3(0, 0, 1.65));
  const auto labels = rest_labels(model, world_from_head);
  const OcclusionBody body(model, labels);
  ASSERT_EQ(body.gaussians().size(), static_cast<size_t>(tracker::kNumGaussians));
  // A camera 2 m to the subject's right (−y) at knee height sees the right knee; the left
  // knee is behind the right leg. (At hip height the hanging right hand hides the hip.)
  const int rk = static_cast<int>(Label::kRightKnee), lk = static_cast<int>(Label::kLeftKnee);
  const Vec3 cam_r(0, -2, labels[rk].z());
  EXPECT_FALSE(body.occluded(cam_r, rk));
  EXPECT_TRUE(body.occluded(cam_r, lk));
  EXPECT_LT(body.label_transmittance(cam_r, lk), 0.05);
  // Elbows at elbow height: the far elbow is behind the torso.
  const int re = static_cast<int>(Label::kRightElbow), le = static_cast<int>(Label::kLeftElbow);
  EXPECT_FALSE(body.occluded(Vec3(0, -2, labels[re].z()), re));
  EXPECT_TRUE(body.occluded(Vec3(0, -2, labels[le].z()), le));
  // From the front, level with each label, nothing of another segment is in front of it
  // (arms hang beside the body, legs apart).
  for (int l = 0; l < kNumLabels; ++l)
    EXPECT_FALSE(body.occluded(Vec3(3, 0, labels[l].z()), l)) << kLabelNames[l];
  // From straight above, the shoulders are hidden by nothing but the hips lie under the torso.
  EXPECT_TRUE(body.occluded(Vec3(0, 0, 3.5), static_cast<int>(Label::kRightHip)) ||
              body.occluded(Vec3(0, 0, 3.5), static_cast<int>(Label::kLeftHip)));
}

TEST(Occlusion, FittedBodyFollowsThePosedModel) {
  tracker::BodyModel model;
  std::mt19937 rng(11);
  double sum = 0;
  int n = 0;
  for (int trial = 0; trial < 20; ++trial) {
    tracker::Pose pose;
    std::uniform_real_distribution<double> u(0, 1);
    for (int k = 0; k < tracker::kNumPoseParams; ++k) {
      const auto& d = tracker::pose_dofs()[k];
      pose[k] = d.min_rad + (d.max_rad - d.min_rad) * (0.3 + 0.4 * u(rng));
    }
    const Rigid3 world_from_head(Eigen::Quaterniond(Eigen::AngleAxisd(6 * u(rng), Vec3::UnitZ())), Vec3(0, 0, 1.6));
    const auto posed = model.forward(world_from_head, pose);
    const OcclusionBody body(model, posed.labels_in_world);
    for (size_t i = 0; i < posed.gaussians.size(); ++i) {
      sum += (posed.gaussians[i].centre_in_world - body.gaussians()[i].centre_in_world).norm();
      ++n;
    }
  }
  const double mean = sum / n;
  RecordProperty("mean_centre_error_m", std::to_string(mean));
  EXPECT_LT(mean, 0.02);
}

TEST(Sync, InterpolatesBvhAtVideoTimesAndRejectsShortMocap) {
  // A 50 Hz BVH whose root moves linearly 1 m/s along x and whose arm turns at 90 deg/s.
  std::string text =
      "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
      " JOINT LeftArm\n {\n  OFFSET 0 0.5 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n  End Site\n  {\n   OFFSET 0.5 0 0\n  }\n }\n}\n"
      "MOTION\nFrames: 101\nFrame Time: 0.02\n";
  for (int k = 0; k <= 100; ++k) text += fmt::format("{} 1 0 0 0 0 {} 0 0\n", 0.02 * k, 1.8 * k);
  MocapClip clip(parse_bvh(text, "sync.bvh", {.units = "m"}));
  // A mapping that puts every label on the arm's End Site, except head on the root.
  MocapMapping m;
  m.source = "test-mapping";
  for (auto& s : m.labels) s.a = "LeftArm.end";
  m.labels[0].a = "Hips";
  const ResolvedMapping r = resolve_mapping(m, clip);
  // Video at 30 Hz, mocap clock reads 0.1 s at the first video frame.
  std::vector<double> t;
  for (int i = 0; i < 45; ++i) t.push_back(i / 30.0);
  SyncOptions o;
  o.mocap_offset_s = 0.1;
  auto out = sync_labels(clip, r, t, o, "seq");
  for (size_t i = 0; i < t.size(); ++i) {
    ASSERT_TRUE(out[i]);
    const double tm = t[i] + 0.1;
    EXPECT_NEAR(((*out[i])[0] - Vec3(tm, 1, 0)).norm(), 0, 1e-9);
    // Rotations interpolated (slerp) then FK: the hand sits exactly on its circle at angle 90°/s · t.
    const double a = deg_to_rad(90 * tm);
    EXPECT_NEAR(((*out[i])[5] - Vec3(tm + 0.5 * std::cos(a), 1.5 + 0.5 * std::sin(a), 0)).norm(), 0, 1e-9);
  }
  // 61 video frames need mocap up to 2.1 s; the clip ends at 2.0 s. The clip
  // is as long as the video (2 s), so it is the offset that is wrong: only 0 fits.
  t.clear();
  for (int i = 0; i < 61; ++i) t.push_back(i / 30.0);
  const auto offset_range = [](const std::string& message) -> std::pair<double, double> {
    std::smatch m;
    const std::regex range(R"(for offsets from (-?[0-9.]+) to (-?[0-9.]+) s)");
    if (!std::regex_search(message, m, range)) return {NAN, NAN};
    return {std::stod(m[1]), std::stod(m[2])};
  };
  try {
    sync_labels(clip, r, t, o, "seq walk");
    FAIL() << "expected an InputError";
  } catch (const InputError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("the offset is out of range"), std::string::npos) << what;
    EXPECT_EQ(what.find("shorter"), std::string::npos) << what;
    EXPECT_NE(what.find("frames 58..60"), std::string::npos) << what;
    EXPECT_NEAR(offset_range(what).first, 0.0, 1e-4) << what;  // the message prints 4 decimals
    EXPECT_NEAR(offset_range(what).second, 0.0, 1e-4) << what;
  }
  // 31 frames (1 s) before the mocap starts: offsets from 0 to 1 s would fit.
  {
    std::vector<double> second(t.begin(), t.begin() + 31);
    SyncOptions early = o;
    early.mocap_offset_s = -100;
    try {
      sync_labels(clip, r, second, early, "seq walk");
      FAIL() << "expected an InputError";
    } catch (const InputError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("the offset is out of range"), std::string::npos) << what;
      EXPECT_NEAR(offset_range(what).first, 0.0, 1e-4) << what;
      EXPECT_NEAR(offset_range(what).second, 1.0, 1e-4) << what;
    }
  }
  // 91 frames (3 s) against 2 s of mocap: no offset fits.
  {
    std::vector<double> longer;
    for (int i = 0; i < 91; ++i) longer.push_back(i / 30.0);
    try {
      sync_labels(clip, r, longer, SyncOptions{}, "seq walk");
      FAIL() << "expected an InputError";
    } catch (const InputError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("is shorter than the video"), std::string::npos) << what;
      EXPECT_EQ(what.find("offset is out of range"), std::string::npos) << what;
    }
  }
  o.allow_partial = true;
  out = sync_labels(clip, r, t, o, "seq");
  EXPECT_TRUE(out[57]);
  EXPECT_FALSE(out[58]);
  EXPECT_FALSE(out[60]);
}

TEST(Mapping, BuiltinsLoadAndMissingJointIsAClearError) {
  for (const std::string name : {"captury", "cmu", "vicon", "egocap"}) {
    const MocapMapping m = load_mapping(name);
    EXPECT_EQ(m.name, name);
  }
  const std::string text =
      "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
      " End Site\n {\n  OFFSET 0 0.5 0\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.02\n0 1 0 0 0 0\n";
  MocapClip clip(parse_bvh(text, "tiny.bvh", {.units = "m"}));
  try {
    resolve_mapping(load_mapping("captury"), clip);
    FAIL();
  } catch (const InputError& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("captury.json: label 'head' uses 'Head', which tiny.bvh does not have"), std::string::npos) << w;
  }
  EXPECT_THROW(load_mapping("no-such-mapping"), InputError);
  // A mapping missing a label fails schema validation with the field named.
  nlohmann::json j = mapping_to_json(load_mapping("cmu"));
  j["labels"].erase("left_foot");
  EXPECT_THROW(mapping_from_json(j, "bad.json"), InputError);
  // Offsets need joint frames: a CSV of positions cannot serve them.
  MocapMapping off = load_mapping("egocap");
  off.labels[0].kind = LabelSource::Kind::kOffset;
  MocapClip csv(parse_position_csv("time,head_x,head_y,head_z\n0,0,0,0\n", "p.csv"));
  EXPECT_THROW(resolve_mapping(off, csv), InputError);
}

TEST(Labels, MocapAxes) {
  const Rigid3 r = world_from_mocap_axes("zxy", "t");
  // Studio x = mocap z, y = mocap x, z = mocap y.
  EXPECT_NEAR((r * Vec3(1, 2, 3) - Vec3(3, 1, 2)).norm(), 0, 1e-12);
  EXPECT_NEAR((world_from_mocap_axes("y_up", "t") * Vec3(0, 1, 0) - Vec3(0, 0, 1)).norm(), 0, 1e-12);
  EXPECT_THROW(world_from_mocap_axes("xxy", "t"), InputError);
  EXPECT_THROW(world_from_mocap_axes("yxz", "t"), InputError);  // a reflection
}

// Issue 15 item 9: a BVH exactly as long as the video. 16 samples written with
// Frame Time 0.03333333 end at 15 x 0.03333333 = 0.49999995 s; the 16th frame
// of a 30 Hz video is at 0.5 s, 5e-8 s (1.5e-6 frames) later. It used to be
// refused (tolerance 1e-9 s) with "[0.0000, 0.5000] s ... 0.5000..0.5000 s".
TEST(Sync, ClipExactlyAsLongAsTheVideoIsAccepted) {
  std::string text =
      "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
      " End Site\n {\n  OFFSET 0 0.5 0\n }\n}\nMOTION\nFrames: 16\nFrame Time: 0.03333333\n";
  for (int k = 0; k < 16; ++k) text += fmt::format("{} 1 0 0 0 0\n", 0.1 * k);
  MocapClip clip(parse_bvh(text, "exact.bvh", {.units = "m"}));
  MocapMapping m;
  m.source = "test-mapping";
  for (auto& s : m.labels) s.a = "Hips";
  const ResolvedMapping r = resolve_mapping(m, clip);
  std::vector<double> t;
  for (int i = 0; i < 16; ++i) t.push_back(i / 30.0);
  const auto out = sync_labels(clip, r, t, SyncOptions{}, "seq");
  for (int i = 0; i < 16; ++i) {
    ASSERT_TRUE(out[i]) << "frame " << i;
    // The root moves 0.1 m per sample: frame i is at sample i (to 3e-6 m: the
    // 1.5e-6-frame gap between 30 Hz and 1/0.03333333 Hz over 15 frames).
    EXPECT_NEAR((*out[i])[0].x(), 0.1 * i, 1e-5) << "frame " << i;
  }
  // One video frame more is a tenth of a second past the end: still refused, and
  // the message tells the times apart and says by how much.
  t.push_back(16 / 30.0);
  try {
    sync_labels(clip, r, t, SyncOptions{}, "seq");
    FAIL() << "expected an InputError";
  } catch (const InputError& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("[0.000000000, 0.499999950] s"), std::string::npos) << w;
    EXPECT_NE(w.find("frames 16..16, at mocap time 0.533333333..0.533333333 s"), std::string::npos) << w;
    EXPECT_NE(w.find("= 1 mocap frames outside"), std::string::npos) << w;
  }
}

// Issue 15 item 4, on a real CMU cgspeed file (tests/annotate/data/README.md):
// there LeftFingerBase / RightFingerBase have OFFSET 0 0 0 and sat on the
// wrists, so the `cmu` mapping's hand labels were the wrist labels in every
// frame (0 m apart). The hands are now LeftHandIndex1 / RightHandIndex1, the end
// of CMU's hand bone: as far from the wrist as that bone's OFFSET, in every
// frame (FK is rigid).
TEST(Mapping, CmuHandsAreNotTheWrists) {
  const std::filesystem::path file =
      std::filesystem::path(EGOCAP_SOURCE_DIR) / "tests/annotate/data/cmu_01_01_first4.bvh";
  const MocapClip clip(read_bvh(file, {.units = "cmu"}));
  ASSERT_EQ(clip.num_samples(), 4);
  const MocapMapping cmu = load_mapping("cmu");
  const ResolvedMapping r = resolve_mapping(cmu, clip);
  for (int f = 0; f < clip.num_samples(); ++f) {
    const auto p = label_points(r, clip.sample_index(f));
    const auto dist = [&](Label a, Label b) { return (p[static_cast<int>(a)] - p[static_cast<int>(b)]).norm(); };
    // OFFSETs of RightHandIndex1 (-0.62253 0 0) and LeftHandIndex1 (0.71526 0 0), CMU units.
    EXPECT_NEAR(dist(Label::kRightHand, Label::kRightWrist), 0.62253 * 0.056444, 1e-9) << "frame " << f;
    EXPECT_NEAR(dist(Label::kLeftHand, Label::kLeftWrist), 0.71526 * 0.056444, 1e-9) << "frame " << f;
  }
  // The check that warns about such a mapping: nothing in the built-in one, and
  // exactly the two hand/wrist pairs in the old one (FingerBase for the hands).
  EXPECT_TRUE(coincident_labels(r, clip).empty());
  MocapMapping old = cmu;
  old.labels[static_cast<int>(Label::kRightHand)].a = "RightFingerBase";
  old.labels[static_cast<int>(Label::kLeftHand)].a = "LeftFingerBase";
  const auto pairs = coincident_labels(resolve_mapping(old, clip), clip);
  ASSERT_EQ(pairs.size(), 2u);
  EXPECT_EQ(pairs[0].a, Label::kRightWrist);
  EXPECT_EQ(pairs[0].b, Label::kRightHand);
  EXPECT_EQ(pairs[1].a, Label::kLeftWrist);
  EXPECT_EQ(pairs[1].b, Label::kLeftHand);
  EXPECT_LT(pairs[0].max_distance_m, 1e-9);
  EXPECT_EQ(pairs[0].frames, 4);
}
