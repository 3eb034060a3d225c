// The named-fault checks (validate/fault_checks.h) on sequences built here:
// a smooth head path with a rig worn on it and a body hanging from the head,
// so every statistic's truth is known. The store-driven chain is
// tests/e2e/validate_faults_test.cpp.
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "core/error.h"
#include "validate/fault_checks.h"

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

}  // namespace
}  // namespace egocap::validate
