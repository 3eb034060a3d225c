// The named-fault checks (validate/fault_checks.h) on sequences built here:
// a smooth head path with a rig worn on it and a body hanging from the head,
// so every statistic's truth is known. The store-driven chain is
// tests/e2e/validate_faults_test.cpp. Fault injection (validate/fault_injection.h)
// and the ROC (validate/roc.h) are checked here on the same sequences.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <set>
#include <tuple>

#include "core/error.h"
#include "core/random.h"
#include "tracker/transmittance.h"
#include "validate/fault_checks.h"
#include "validate/fault_injection.h"
#include "validate/roc.h"

namespace egocap::validate {
namespace {

constexpr double kRate = 30.0;
const Vec3 kHeadInRig(0.0, 0.15, -0.2);

/// The rig's pose at time t: a walk-like path (forward, a 2 Hz bob, a slow yaw).
Rigid3 rig_at(double t) {
  const Vec3 p(1.2 * t, 0.03 * std::sin(2 * kPi * 1.0 * t), 1.6 + 0.02 * std::sin(2 * kPi * 2.0 * t));
  const Eigen::Quaterniond q(Eigen::AngleAxisd(0.3 * std::sin(t), Vec3::UnitZ()) *
                             Eigen::AngleAxisd(0.05 * std::sin(2 * kPi * 2.0 * t), Vec3::UnitY()));
  return Rigid3(q, p);
}

/// The 18 labels at time t: rigid with the head (x forward, y left), the hands swinging.
std::array<Vec3, kNumLabels> labels_at(double t) {
  const Rigid3 rig = rig_at(t);
  const Vec3 head = rig * kHeadInRig;
  const Eigen::Quaterniond q = rig.rotation;
  std::array<Vec3, kNumLabels> out;
  const auto at = [&](double x, double y, double z) -> Vec3 { return head + q * Vec3(x, y, z); };
  const double swing = 0.15 * std::sin(2 * kPi * 1.0 * t);
  using L = Label;
  out[static_cast<int>(L::kHead)] = head;
  out[static_cast<int>(L::kNeck)] = at(0, 0, -0.2);
  for (const double side : {-1.0, 1.0}) {  // -1: right (−y), +1: left
    const bool left = side > 0;
    out[static_cast<int>(left ? L::kLeftShoulder : L::kRightShoulder)] = at(0, 0.18 * side, -0.25);
    out[static_cast<int>(left ? L::kLeftElbow : L::kRightElbow)] = at(side * swing * 0.5, 0.22 * side, -0.5);
    out[static_cast<int>(left ? L::kLeftWrist : L::kRightWrist)] = at(side * swing, 0.24 * side, -0.75);
    out[static_cast<int>(left ? L::kLeftHand : L::kRightHand)] = at(side * swing * 1.2, 0.25 * side, -0.83);
    out[static_cast<int>(left ? L::kLeftHip : L::kRightHip)] = at(0, 0.1 * side, -0.8);
    out[static_cast<int>(left ? L::kLeftKnee : L::kRightKnee)] = at(-side * swing, 0.1 * side, -1.2);
    out[static_cast<int>(left ? L::kLeftAnkle : L::kRightAnkle)] = at(-side * swing * 1.3, 0.1 * side, -1.6);
    out[static_cast<int>(left ? L::kLeftFoot : L::kRightFoot)] = at(-side * swing * 1.3 + 0.1, 0.1 * side, -1.65);
  }
  return out;
}

/// `frames` frames; the labels `lag_s` late (labels at frame t show time t − lag).
SequenceEvidence walk(int frames, double lag_s = 0.0) {
  SequenceEvidence s;
  s.name = "test/walk";
  s.frame_rate_hz = kRate;
  s.left_camera_in_rig = Vec3(0.05, 0.06, 0);
  s.right_camera_in_rig = Vec3(0.05, -0.06, 0);
  for (int i = 0; i < frames; ++i) {
    FrameEvidence f;
    f.index = i;
    f.t_s = i / kRate;
    f.world_from_rig = rig_at(f.t_s);
    f.labels_in_world = labels_at(f.t_s - lag_s);
    s.frames.push_back(f);
  }
  return s;
}

std::set<int64_t> flagged(const FaultReport& r, const std::string& check) {
  std::set<int64_t> out;
  for (const auto& v : r.verdicts)
    if (v.flagged && v.check == check) out.insert(v.index);
  return out;
}

TEST(FaultChecks, ACleanSequencePassesAndItsClockIsExact) {
  const FaultReport r = check_faults(walk(90));
  EXPECT_EQ(r.frames_flagged, 0) << r.brief();
  EXPECT_EQ(r.frames_scored, 90);
  ASSERT_TRUE(r.offset.estimated) << r.offset.reason;
  EXPECT_LT(std::abs(r.offset.offset_s), 2e-4);  // the cubic's interpolation error, a fifth of a ms
  EXPECT_LT((r.offset.head_in_rig_m - kHeadInRig).norm(), 1e-3);
  EXPECT_NE(r.brief().find("0 of 90 frames flagged"), std::string::npos) << r.brief();
}

TEST(FaultChecks, ALateMocapIsMeasuredAndNamedWithItsFix) {
  for (const double lag_frames : {2.0, -1.5, 0.3}) {
    const FaultReport r = check_faults(walk(60, lag_frames / kRate));
    ASSERT_TRUE(r.offset.estimated);
    // Labels at t show the body of t − lag: h(t + δ) meets the rig at δ = lag.
    EXPECT_NEAR(r.offset.offset_s, lag_frames / kRate, 5e-4) << lag_frames;
    EXPECT_EQ(r.offset.flagged, std::abs(lag_frames) >= 0.5) << lag_frames << ": " << r.offset.reason;
    if (r.offset.flagged) {
      EXPECT_EQ(static_cast<int>(flagged(r, "mocap_offset").size()), r.frames_scored);
      EXPECT_NE(r.offset.reason.find("annotate with the mocap offset"), std::string::npos);
    }
  }
}

TEST(FaultChecks, ARigGlitchIsFlaggedAloneNotItsNeighbours) {
  SequenceEvidence s = walk(60);
  s.frames[20].world_from_rig->translation += Vec3(0.004, 0.003, 0);                     // 5 mm
  s.frames[21].world_from_rig->rotation *= Eigen::Quaterniond(Eigen::AngleAxisd(deg_to_rad(1.0), Vec3::UnitX()));
  s.frames[40].world_from_rig->translation += Vec3(0, 0, 0.010);  // 10 mm
  const FaultReport r = check_faults(s);
  EXPECT_EQ(flagged(r, "rig_glitch"), (std::set<int64_t>{20, 21, 40})) << r.brief();
  EXPECT_EQ(r.frames_flagged, 3);
}

TEST(FaultChecks, LeftAndRightExchangedAreASwap) {
  SequenceEvidence s = walk(30);
  for (int i = 10; i < 30; ++i) {
    auto& p = *s.frames[i].labels_in_world;
    const auto copy = p;
    for (int l = 0; l < kNumLabels; ++l) p[l] = copy[kLabelFlip[l]];
  }
  const FaultReport r = check_faults(s);
  std::set<int64_t> expected;
  for (int i = 10; i < 30; ++i) expected.insert(i);
  EXPECT_EQ(flagged(r, "left_right_swap"), expected);
  // The cameras exchanged instead (the rig's left is the labels' right): every frame.
  SequenceEvidence cams = walk(30);
  std::swap(cams.left_camera_in_rig, cams.right_camera_in_rig);
  EXPECT_EQ(static_cast<int>(flagged(check_faults(cams), "left_right_swap").size()), 30);
}

TEST(FaultChecks, ZeroedFrozenAndSpikingJointsAreNamed) {
  SequenceEvidence s = walk(60);
  const int wrist = static_cast<int>(Label::kLeftWrist), knee = static_cast<int>(Label::kRightKnee),
            hand = static_cast<int>(Label::kRightHand);
  (*s.frames[10].labels_in_world)[wrist] = Vec3::Zero();  // a dropout written as the origin
  for (int i = 30; i < 34; ++i) (*s.frames[i].labels_in_world)[knee] = (*s.frames[29].labels_in_world)[knee];  // frozen
  (*s.frames[45].labels_in_world)[hand] += Vec3(0.08, 0.0, 0.05);  // a 9.4 cm spike
  const FaultReport r = check_faults(s);
  EXPECT_EQ(flagged(r, "mocap_joint"), (std::set<int64_t>{10, 30, 31, 32, 33, 45})) << r.brief();
  for (const auto& v : r.verdicts) {
    if (!v.flagged) continue;
    if (v.index == 10) {
      EXPECT_NE(v.message.find("left_wrist"), std::string::npos) << v.message;
    }
    if (v.index == 31) {
      EXPECT_NE(v.message.find("right_knee frozen"), std::string::npos) << v.message;
    }
    if (v.index == 45) {
      EXPECT_NE(v.message.find("right_hand spikes"), std::string::npos) << v.message;
    }
  }
}

TEST(FaultChecks, TooLittleEvidenceIsSaidNotGuessed) {
  SequenceEvidence s = walk(12);
  const FaultReport r = check_faults(s);
  EXPECT_FALSE(r.offset.estimated);
  EXPECT_NE(r.offset.reason.find("frames with mocap labels and ok rig poses"), std::string::npos) << r.offset.reason;
  // Without mocap labels only the rig is checked (frames 1-10: 0 and 11 lack a neighbour on one side).
  for (auto& f : s.frames) f.labels_in_world.reset();
  const FaultReport rig_only = check_faults(s);
  EXPECT_EQ(rig_only.frames_scored, 10);
  for (const auto& v : rig_only.verdicts) EXPECT_EQ(v.check, "rig_glitch");
}

TEST(FaultChecks, OptionsOutOfRangeNameTheField) {
  FaultCheckOptions o;
  o.glitch_half_window = 1;
  try {
    check_faults(walk(20), o);
    ADD_FAILURE() << "accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("glitch_half_window must be in 2..10, got 1"), std::string::npos) << e.what();
  }
  o = FaultCheckOptions();
  o.spike_min_m = -1;
  EXPECT_THROW(check_faults(walk(20), o), InputError);
}

TEST(FaultChecks, ARigPoseOffItsStaticImagesIsAGlitch) {
  // Three static cameras 3 m from the path, looking at the rig; the board's
  // corners (a 5 x 4 grid on the rig) as they see them at the true pose.
  SequenceEvidence s = walk(60);
  for (auto& f : s.frames) f.labels_in_world.reset();  // no mocap: the images alone (and the motion)
  PinholeCamera cam;
  cam.width = 1280, cam.height = 1024, cam.fx = cam.fy = 1000, cam.cx = 640, cam.cy = 512;
  std::vector<Vec3> board;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 5; ++c) board.emplace_back(0.04 * c - 0.08, 0.04 * r - 0.06, 0.1);
  std::vector<Rigid3> cams;
  for (const double a : {0.0, 2.1, 4.2})
    cams.push_back(look_at(Vec3(1.0 + 3 * std::cos(a), 3 * std::sin(a), 2.5), Vec3(1.0, 0, 1.6), Vec3::UnitZ()));
  for (auto& f : s.frames) {
    f.static_views_read = true;
    for (size_t k = 0; k < cams.size(); ++k) {
      StaticBoardView v{"cam" + std::to_string(k), cam, cams[k], board, {}};
      for (const auto& p : board) v.uv_px.push_back(*project(v.model, cams[k] * (*f.world_from_rig * p)));
      f.static_views.push_back(v);
    }
  }
  s.frames[20].world_from_rig->translation += Vec3(0.005, 0, 0);  // 5 mm: below the motion test's 6 mm
  for (auto& uv : s.frames[40].static_views[1].uv_px) uv += Vec2(30, 0);  // one view's corners misdetected
  const FaultReport r = check_faults(s);
  EXPECT_EQ(flagged(r, "rig_glitch"), (std::set<int64_t>{20})) << r.brief();
  for (const auto& v : r.verdicts)
    if (v.flagged) {
      EXPECT_NE(v.message.find("px RMS off the corners of its static views"), std::string::npos) << v.message;
    }
  // Without the images the 5 mm glitch is not seen.
  for (auto& f : s.frames) f.static_views_read = false;
  EXPECT_TRUE(flagged(check_faults(s), "rig_glitch").empty());
}

TEST(FaultChecks, LensFilesAgainstTheImageCircles) {
  OCamCamera a;
  a.width = 640, a.height = 512;
  a.pol = {-165, 0, 0.0023};
  a.invpol = {251, 152, 4};
  a.xc = 258.0, a.yc = 319.2;  // row, column
  OCamCamera b = a;
  b.pol[0] = -163;
  b.xc = 253.6, b.yc = 319.8;
  const Vec2 ca(319.2, 258.0), cb(319.8, 253.6);  // the lenses' circles' centres (u, v)
  const auto run = [](const OCamCamera& l, const OCamCamera& r, std::optional<Vec2> cl, std::optional<Vec2> cr) {
    return check_lens_files({"fisheye_left", l, cl}, {"fisheye_right", r, cr});
  };
  auto v = run(a, b, ca + Vec2(0.3, -0.2), cb);  // as it should be
  EXPECT_FALSE(v[0].flagged || v[1].flagged) << v[0].message;
  EXPECT_NEAR(v[0].own_px, 0.36, 0.01);
  EXPECT_NEAR(v[1].crossed_px, (cb - ca).norm(), 1e-9);
  v = run(b, a, ca, cb);  // the files exchanged
  EXPECT_TRUE(v[0].flagged && v[1].flagged);
  EXPECT_NE(v[1].message.find("lens files (or their image folders) are exchanged"), std::string::npos) << v[1].message;
  v = run(a, a, ca, cb);  // one camera's file on both
  EXPECT_TRUE(v[0].flagged && v[1].flagged);
  EXPECT_NE(v[0].message.find("have the same lens file"), std::string::npos) << v[0].message;
  v = run(a, b, ca, cb + Vec2(9, 0));  // the right one's file is another lens's
  EXPECT_FALSE(v[0].flagged);
  EXPECT_TRUE(v[1].flagged);
  EXPECT_NE(v[1].message.find("its lens file is not this lens's"), std::string::npos) << v[1].message;
  v = run(b, a, std::nullopt, cb);  // no circle in the left frames: nothing to say there, nor of an exchange
  EXPECT_TRUE(std::isnan(v[0].own_px));
  EXPECT_FALSE(v[0].flagged || v[1].flagged) << v[1].message;
}

/// A walk whose labels are the tracker's body at a moving pose, seen by two
/// cameras on the rig, every label's stored visibility the body's own (its two
/// segments left out, T < 0.5 occluded): the tracker's pose is the truth, so
/// label_visibility has nothing to contradict until a fault is put in.
/// `transmittance`: each (frame, view, label)'s T, when given.
SequenceEvidence tracked_walk(int frames, std::map<std::tuple<int64_t, size_t, int>, double>* transmittance = nullptr) {
  SequenceEvidence s = walk(frames);
  const Rigid3 rig_from_head = Rigid3::identity();
  s.fisheyes = {{"fisheye_left", CameraModel{}, Rigid3(Eigen::Quaterniond::Identity(), Vec3(0.2, 0.12, 0.0))},
                {"fisheye_right", CameraModel{}, Rigid3(Eigen::Quaterniond::Identity(), Vec3(0.2, -0.12, 0.0))}};
  s.left_camera_in_rig = s.fisheyes[0].rig_from_camera.translation;
  s.right_camera_in_rig = s.fisheyes[1].rig_from_camera.translation;
  const tracker::BodyModel body;
  Random rng = stream(11, "tracked_walk", 0);
  std::array<double, tracker::kNumPoseParams> amplitude{}, phase{};
  for (int k = 0; k < tracker::kNumPoseParams; ++k) {
    amplitude[k] = rng.uniform(0.0, 0.3);
    phase[k] = rng.uniform(0.0, 2 * kPi);
  }
  for (auto& f : s.frames) {
    tracker::Pose pose;
    for (int k = 0; k < tracker::kNumPoseParams; ++k) pose[k] = amplitude[k] * std::sin(2 * kPi * f.t_s + phase[k]);
    pose = tracker::clamp_to_limits(pose);
    const tracker::PosedBody posed = body.forward(Rigid3::identity(), pose);  // head frame
    const Rigid3 world_from_head = *f.world_from_rig * rig_from_head;
    std::array<Vec3, kNumLabels> labels;
    for (int l = 0; l < kNumLabels; ++l) labels[l] = world_from_head * posed.labels_in_world[l];
    f.labels_in_world = labels;
    f.tracker_in_world = labels;
    f.tracker_pose = pose;
    f.annotation_pose = pose;
    f.rig_from_head = rig_from_head;
    f.label_visibility.assign(2, {});
    for (size_t c = 0; c < 2; ++c)
      for (int l = 0; l < kNumLabels; ++l) {
        const Vec3 camera = s.fisheyes[c].rig_from_camera.translation;
        const int joint = kLabelJoint[l], parent = kJointParent[joint];
        const Vec3 d = posed.labels_in_world[l] - camera;
        const double depth = tracker::segment_optical_depth(
            posed.gaussians, camera, d.normalized(), d.norm(), 4.0,
            [&](const tracker::PosedGaussian& g) { return g.joint == joint || g.joint == parent; });
        f.label_visibility[c][l] = std::exp(-depth) < 0.5 ? Visibility::kOccluded : Visibility::kVisible;
        if (transmittance) (*transmittance)[{f.index, c, l}] = std::exp(-depth);
      }
  }
  return s;
}

/// label_visibility's verdicts alone (check_faults runs it with the others:
/// the first call below; the rest need only this check, a few seconds less under ASan).
FaultReport visibility_report(const SequenceEvidence& s) {
  FaultReport r;
  check_label_visibility(s, FaultCheckOptions{}, r.verdicts);
  r.tally();
  return r;
}

TEST(FaultChecks, AVisibilityTheTrackersBodyContradictsIsNamed) {
  std::map<std::tuple<int64_t, size_t, int>, double> transmittance;
  const SequenceEvidence clean = tracked_walk(160, &transmittance);
  const FaultCheckOptions o;
  const double t_clear = std::exp(-o.visibility_clear_depth), t_hidden = std::exp(-o.visibility_hidden_depth);
  int clear = 0, hidden = 0, between = 0;  // beyond either band, or in the margin
  for (const auto& [key, t] : transmittance) (t > t_clear ? clear : t < t_hidden ? hidden : between) += 1;
  EXPECT_GT(clear, 500);
  EXPECT_GT(hidden, 500);
  EXPECT_GT(between, 500);
  const FaultReport r0 = check_faults(clean);
  EXPECT_TRUE(flagged(r0, "label_visibility").empty()) << r0.brief();
  int views = 0;
  for (const auto& v : r0.verdicts) views += v.check == "label_visibility" ? 1 : 0;
  EXPECT_EQ(views, 320);
  // A visible label marked occluded, an occluded one marked visible: found
  // exactly where the body leaves no doubt (T beyond the margins), and only there.
  for (const FaultKind kind : {FaultKind::kLabelHidden, FaultKind::kLabelShown}) {
    SequenceEvidence s = clean;
    const auto faults = inject_faults(s, {kind, 0, 12}, 5);
    ASSERT_EQ(faults.size(), 12u);
    const FaultReport r = visibility_report(s);
    const auto hit = flagged(r, "label_visibility");
    std::set<int64_t> expected;
    for (const auto& f : faults) {
      ASSERT_TRUE(f.label.has_value());
      const size_t view = f.camera == "fisheye_left" ? 0 : 1;
      ASSERT_TRUE(f.camera == "fisheye_left" || f.camera == "fisheye_right") << f.description;
      const double t = transmittance.at({f.frames.front(), view, static_cast<int>(*f.label)});
      if (kind == FaultKind::kLabelHidden ? t > t_clear : t < t_hidden) expected.insert(f.frames.front());
    }
    EXPECT_EQ(hit, expected) << fault_kind_name(kind) << ": " << r.brief();
    EXPECT_GE(expected.size(), 3u) << fault_kind_name(kind);  // seed 5 draws labels beyond the margin
    for (const auto& v : r.verdicts)
      if (v.flagged && v.check == "label_visibility") {
        EXPECT_NE(v.message.find(kind == FaultKind::kLabelHidden ? "marked occluded" : "marked visible"), std::string::npos)
            << v.message;
      }
  }
  // A tracker that lost the pose (here: the pose of half a second later) is
  // no evidence on its own: the labels' own pose must agree. Without the
  // annotation's pose the tracker's alone decides, and flags.
  SequenceEvidence lost = clean;
  for (size_t i = 0; i + 15 < lost.frames.size(); ++i) lost.frames[i].tracker_pose = clean.frames[i + 15].tracker_pose;
  EXPECT_TRUE(flagged(visibility_report(lost), "label_visibility").empty());
  for (auto& f : lost.frames) f.annotation_pose.reset();
  EXPECT_GT(flagged(visibility_report(lost), "label_visibility").size(), 100u);  // measured 145 of 160 frames
  // Without stored visibilities there is nothing to turn.
  SequenceEvidence bare = walk(60);
  EXPECT_THROW(inject_faults(bare, {FaultKind::kLabelHidden, 0, 2}, 1), InputError);
  // Options: the two depths in order.
  FaultCheckOptions crossed;
  crossed.visibility_clear_depth = 3;
  EXPECT_THROW(crossed.validate(), InputError);
}

TEST(FaultInjection, EachKindChangesOnlyItsFramesAndItsCheckNamesThem) {
  const SequenceEvidence clean = walk(160);
  const std::vector<FaultSpec> specs = {{FaultKind::kRigTranslation, 8, 12}, {FaultKind::kRigRotation, 1, 12},
                                        {FaultKind::kLabelMoved, 20, 12},    {FaultKind::kLabelZeroed, 0, 12},
                                        {FaultKind::kLabelFrozen, 0, 12},    {FaultKind::kLeftRightSwap, 0, 12}};
  for (const auto& spec : specs) {
    SequenceEvidence s = clean;
    const auto faults = inject_faults(s, spec, 7);
    ASSERT_EQ(faults.size(), 12u) << spec.to_string();
    std::set<int64_t> frames, near;
    int64_t previous = -100;
    for (const auto& f : faults) {
      EXPECT_GE(f.frames.front(), 12) << f.description;
      EXPECT_LE(f.frames.back(), 147) << f.description;
      EXPECT_GE(f.frames.front() - previous, 9) << f.description;  // apart: the checks' neighbourhoods do not overlap
      previous = f.frames.back();
      EXPECT_EQ(f.frames.size(), spec.kind == FaultKind::kLabelFrozen ? 2u : 1u) << f.description;
      for (const int64_t i : f.frames) {
        frames.insert(i);
        for (int d = -3; d <= 3; ++d) near.insert(i + d);
      }
    }
    // Nothing else changed.
    for (size_t i = 0; i < s.frames.size(); ++i) {
      const bool changed = s.frames[i].world_from_rig->translation != clean.frames[i].world_from_rig->translation ||
                           s.frames[i].world_from_rig->rotation.coeffs() != clean.frames[i].world_from_rig->rotation.coeffs() ||
                           *s.frames[i].labels_in_world != *clean.frames[i].labels_in_world;
      EXPECT_EQ(changed, frames.count(static_cast<int64_t>(i)) > 0) << spec.to_string() << " frame " << i;
    }
    // The expected check flags every fault frame, and nothing flags a frame far from one.
    const FaultReport r = check_faults(s);
    EXPECT_EQ(flagged(r, std::string(expected_check(spec.kind))), frames) << spec.to_string() << ": " << r.brief();
    for (const auto& v : r.verdicts)
      if (v.flagged) {
        EXPECT_TRUE(near.count(v.index)) << spec.to_string() << ": frame " << v.index << " " << v.message;
      }
  }
  // The clock: the labels 2 frames late, every frame; validate's estimate is the injected lag.
  SequenceEvidence late = clean;
  const auto offset = inject_faults(late, {FaultKind::kClockOffset, 2, 1}, 7);
  ASSERT_EQ(offset.size(), 1u);
  EXPECT_EQ(offset[0].frames.size(), 160u);
  const FaultReport r = check_faults(late);
  EXPECT_NEAR(r.offset.offset_s, 2 / kRate, 3e-4);
  EXPECT_EQ(static_cast<int>(flagged(r, "mocap_offset").size()), 160);
  // The same seed, the same faults; another seed, others.
  SequenceEvidence a = clean, b = clean, c = clean;
  const auto fa = inject_faults(a, {FaultKind::kLabelMoved, 10, 5}, 3), fb = inject_faults(b, {FaultKind::kLabelMoved, 10, 5}, 3),
             fc = inject_faults(c, {FaultKind::kLabelMoved, 10, 5}, 4);
  for (size_t k = 0; k < fa.size(); ++k) EXPECT_EQ(fa[k].description, fb[k].description);
  EXPECT_NE(fa[0].description + fa[1].description, fc[0].description + fc[1].description);
}

TEST(FaultInjection, SpecsParseAndBadOnesAreNamed) {
  const FaultSpec a = FaultSpec::parse("rig_translation=8x20", "--fault");
  EXPECT_EQ(a.kind, FaultKind::kRigTranslation);
  EXPECT_EQ(a.size, 8);
  EXPECT_EQ(a.count, 20);
  EXPECT_EQ(a.to_string(), "rig_translation=8x20");
  const FaultSpec b = FaultSpec::parse("label_zeroed x5", "--fault");
  EXPECT_EQ(b.kind, FaultKind::kLabelZeroed);
  EXPECT_EQ(b.count, 5);
  EXPECT_EQ(FaultSpec::parse("clock_offset=-1.5", "--fault").size, -1.5);
  const auto message = [](const std::string& text) {
    try {
      FaultSpec::parse(text, "--fault");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(message("bogus=3").find("unknown fault kind 'bogus' (one of clock_offset, rig_translation"), std::string::npos);
  EXPECT_NE(message("label_moved").find("label_moved needs a size in cm"), std::string::npos);
  EXPECT_NE(message("left_right_swap=3").find("left_right_swap takes no size"), std::string::npos);
  EXPECT_NE(message("rig_translation=8x0").find("the count after 'x' must be a whole number >= 1, got '0'"),
            std::string::npos);
  EXPECT_NE(message("rig_rotation=one").find("the size must be a number of deg, got 'one'"), std::string::npos);
  SequenceEvidence s = walk(40);
  try {
    inject_faults(s, {FaultKind::kRigTranslation, 5, 3}, 1);
    ADD_FAILURE() << "accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("3 faults need 51 frames with an ok rig pose and labels"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(inject_faults(s, {FaultKind::kRigTranslation, -5, 1}, 1), InputError);
  EXPECT_THROW(inject_faults(s, {FaultKind::kClockOffset, 30, 1}, 1), InputError);
}

TEST(Roc, DetectionAndFalseAlarmsOverTheThresholdScales) {
  RocOptions o;
  o.cases = {{FaultKind::kRigTranslation, 8, 9}, {FaultKind::kLabelMoved, 10, 9}, {FaultKind::kClockOffset, 1, 1}};
  o.scales = {0.5, 1.0, 4.0};
  o.quiet = true;
  const RocResult r = measure_roc({walk(110)}, o);
  ASSERT_EQ(r.sequences.size(), 1u);
  EXPECT_EQ(r.sequences[0].clean_flagged, 0);
  EXPECT_NEAR(r.sequences[0].clock.offset_s, 0, 2e-4);
  ASSERT_EQ(r.cases.size(), 3u);
  for (const auto& c : r.cases) {
    ASSERT_EQ(c.points.size(), 3u);
    const RocPoint& one = c.points[1];
    EXPECT_EQ(one.scale, 1.0);
    EXPECT_EQ(one.detected, one.fault_frames) << c.spec.to_string();  // each found at the default thresholds
    EXPECT_EQ(one.false_alarms, 0) << c.spec.to_string();
    EXPECT_EQ(one.clean_frames, 110) << c.spec.to_string();
    for (size_t k = 1; k < c.points.size(); ++k) {  // stricter thresholds find no more
      EXPECT_LE(c.points[k].detected, c.points[k - 1].detected) << c.spec.to_string();
      EXPECT_LE(c.points[k].false_alarms, c.points[k - 1].false_alarms) << c.spec.to_string();
    }
    EXPECT_EQ(c.other_flags, 0) << c.spec.to_string();
  }
  EXPECT_EQ(r.cases[0].points[1].fault_frames, 9);
  EXPECT_EQ(r.cases[2].points[1].fault_frames, 110);  // a clock offset: every frame
  EXPECT_LT(r.cases[1].points[2].detected, 9);        // 4x the spike thresholds miss 10 cm spikes
  const auto j = r.to_json();
  EXPECT_EQ(j["cases"][0]["points"][1]["detection_percent"], 100.0);
  EXPECT_NE(r.table().find("rig_translation 8 mm"), std::string::npos) << r.table();
  EXPECT_THROW(scaled_thresholds(o.checks, "label_on_body", 2), InputError);
}

}  // namespace
}  // namespace egocap::validate
