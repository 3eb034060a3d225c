// The mocap registration (annotate/mocap_registration.h) on trajectories with
// a known answer: a head that walks, turns and nods, seen by the rig on the
// video clock and by a mocap on its own clock in its own world.

#include "annotate/mocap_registration.h"

#include <cmath>
#include <cstdio>
#include <random>

#include <gtest/gtest.h>

#include "core/error.h"

namespace egocap::annotate {
namespace {

constexpr double kDeg = kPi / 180.0;

/// world_from_rig of a subject walking a curve, turning the head and nodding
/// (t in seconds, any t).
Rigid3 rig_at(double t) {
  const Vec3 p(0.7 * t, 0.6 * std::sin(0.8 * t), 1.62 + 0.03 * std::sin(5.1 * t));
  const double yaw = 0.5 * t + 0.6 * std::sin(0.9 * t), pitch = 0.25 * std::sin(1.7 * t) - 0.3,
               roll = 0.1 * std::sin(2.3 * t);
  const Eigen::Quaterniond q = Eigen::AngleAxisd(yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3::UnitY()) *
                               Eigen::AngleAxisd(roll, Vec3::UnitX());
  return Rigid3(q, p);
}

struct Truth {
  double offset_s = 0.237;
  Rigid3 world_from_mocap;
  double scale = 1.0;
  Vec3 head_in_rig = Vec3(0.04, -0.11, 0.19);
};

Truth default_truth() {
  Truth t;
  // A Y-up mocap (studio x = mocap z, y = mocap x, z = mocap y) turned 35°
  // about the vertical and shifted.
  Mat3 axes;
  axes << 0, 0, 1, 1, 0, 0, 0, 1, 0;
  t.world_from_mocap = Rigid3(Mat3(Eigen::AngleAxisd(35 * kDeg, Vec3::UnitZ()).toRotationMatrix() * axes),
                              Vec3(0.45, -0.3, 0.02));
  return t;
}

/// The head in the mocap's world at mocap time tau: x_mocap = (s R)^-1 (world_from_rig(tau − offset) h − t).
Vec3 mocap_head(const Truth& truth, double tau) {
  const Vec3 world = rig_at(tau - truth.offset_s) * truth.head_in_rig;
  return (1.0 / truth.scale) * (truth.world_from_mocap.inverse() * world);
}

/// Video frames at 30 Hz over [0, duration].
std::vector<RigSample> video(double duration_s, double rate_hz = 30.0) {
  std::vector<RigSample> rig;
  for (int i = 0; i * (1.0 / rate_hz) <= duration_s + 1e-9; ++i) rig.push_back({i / rate_hz, rig_at(i / rate_hz)});
  return rig;
}

/// A mocap track at `rate_hz` over mocap time [start, end]; noise sigma per axis per sample.
MocapHeadTrack track(const Truth& truth, double start_s, double end_s, double rate_hz = 100.0, double noise_m = 0.0,
                     uint32_t seed = 7) {
  MocapHeadTrack h;
  h.source = "test mocap";
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int k = 0; start_s + k / rate_hz <= end_s + 1e-9; ++k) {
    const double tau = start_s + k / rate_hz;
    h.times_s.push_back(tau);
    Vec3 p = mocap_head(truth, tau);
    if (noise_m > 0) p += Vec3(n(rng), n(rng), n(rng)) * noise_m;
    h.positions_m.push_back(p);
  }
  return h;
}

double rotation_error_deg(const Rigid3& a, const Rigid3& b) { return rotation_distance_rad(a, b) / kDeg; }

TEST(MocapRegistration, RecoversOffsetWorldAndHeadPointOfNoiseFreeMocap) {
  // What is left is the rig's interpolation between its 30 Hz frames (for the
  // mocap's 100 Hz samples) and the profile's cubic: measured 2.8 µs, 0.07 mm
  // for the translation and the head point, 0.01 mm RMS; bounds about 3-5
  // times that.
  const Truth truth = default_truth();
  const auto rig = video(6.0);
  const auto head = track(truth, 0.0, 7.0);
  const MocapRegistrationResult r = register_mocap(rig, head, {}, "test");
  SCOPED_TRACE(r.brief());
  EXPECT_NEAR(r.offset_s, truth.offset_s, 1.5e-5);
  EXPECT_LT(rotation_error_deg(r.world_from_mocap, truth.world_from_mocap), 2e-3);
  EXPECT_LT((r.world_from_mocap.translation - truth.world_from_mocap.translation).norm(), 2e-4);
  EXPECT_LT((r.head_in_rig_m - truth.head_in_rig).norm(), 2e-4);
  EXPECT_EQ(r.scale, 1.0);
  EXPECT_LT(r.rms_m, 5e-5);
  EXPECT_EQ(r.frames_with_mocap, static_cast<int>(rig.size()));
  EXPECT_EQ(r.frames_outside_clip, 0);
  EXPECT_GT(r.samples_used, 550);  // 100 Hz over the 6 s of video
  EXPECT_TRUE(r.converged) << r.brief();
  EXPECT_TRUE(r.warnings.empty()) << r.warnings.front();
  // The walk does not repeat: the next-best offset fits far worse.
  EXPECT_GT(r.runner_up_cost_ratio, 10.0);
}

TEST(MocapRegistration, NoisyMocapStaysWithinItsStatedUncertainty) {
  // 15 mm per axis per sample (a marker-less system's joint noise), 100 Hz.
  const Truth truth = default_truth();
  const auto rig = video(8.0);
  for (uint32_t seed : {1u, 2u, 3u}) {
    const auto head = track(truth, 0.0, 9.0, 100.0, 0.015, seed);
    const MocapRegistrationResult r = register_mocap(rig, head, {}, "test");
    SCOPED_TRACE(r.brief());
    std::printf("[ figures  ] seed %u: offset error %+.3f ms (sigma %.3f), rotation %.4f deg (sigma %.4f), head point "
                "%.2f mm (sigma %.2f)\n",
                seed, 1e3 * (r.offset_s - truth.offset_s), 1e3 * r.sigma_offset_s,
                rotation_error_deg(r.world_from_mocap, truth.world_from_mocap), r.sigma_rotation_rad / kDeg,
                1e3 * (r.head_in_rig_m - truth.head_in_rig).norm(), 1e3 * r.sigma_head_in_rig_m);
    // Measured over seeds 1-3: offset errors 0.25-1.4 ms at sigma 1.7 ms,
    // rotation 0.04-0.10° at sigma 0.12°, head point 2.9-3.7 mm at sigma 3.2 mm
    // (largest axis); the bounds are 4 sigma and an absolute 4 ms (an eighth of
    // a frame).
    EXPECT_LT(std::abs(r.offset_s - truth.offset_s), std::max(4.0 * r.sigma_offset_s, 1e-4));
    EXPECT_LT(std::abs(r.offset_s - truth.offset_s), 4e-3);
    EXPECT_LT(rotation_error_deg(r.world_from_mocap, truth.world_from_mocap),
              std::max(4.0 * r.sigma_rotation_rad / kDeg, 1e-3));
    EXPECT_LT((r.head_in_rig_m - truth.head_in_rig).norm(), std::max(4.0 * std::sqrt(3.0) * r.sigma_head_in_rig_m, 1e-4));
    EXPECT_NEAR(r.rms_m, 0.015 * std::sqrt(3.0) * 0.8, 0.008);  // interpolated noise: between 0.71 and 1 sigma
    EXPECT_GT(r.sigma_offset_s, 0);
  }
}

TEST(MocapRegistration, AMotionThatRepeatsTakesTheOffsetThatKeepsEveryFrame) {
  // A subject circling the studio with a period of 2 s, every motion of the
  // head repeating with it, for 20 s; the mocap exactly as long as the video.
  // Offsets a period away fit as well (on fewer frames, the rest outside the
  // clip): within two standard errors of the best residual, the one keeping
  // every frame inside the clip is taken, and the ambiguity is reported.
  constexpr double kPeriod = 2.0, kOffset = 0.237, kDuration = 20.0;
  const auto circling = [](double t) {
    const double a = 2 * kPi * t / kPeriod;
    const Vec3 p(1.2 * std::cos(a), 1.2 * std::sin(a), 1.62 + 0.03 * std::sin(2 * a));
    const Eigen::Quaterniond q = Eigen::AngleAxisd(a + kPi / 2 + 0.3 * std::sin(a), Vec3::UnitZ()) *
                                 Eigen::AngleAxisd(0.25 * std::sin(3 * a) - 0.3, Vec3::UnitY()) *
                                 Eigen::AngleAxisd(0.1 * std::sin(2 * a), Vec3::UnitX());
    return Rigid3(q, p);
  };
  std::vector<RigSample> rig;
  for (int i = 0; i / 30.0 <= kDuration + 1e-9; ++i) rig.push_back({i / 30.0, circling(i / 30.0)});
  const Truth truth = default_truth();
  int ambiguous = 0;
  for (uint32_t seed : {1u, 2u, 3u, 4u, 5u, 6u}) {
    MocapHeadTrack head;
    head.source = "circling mocap";
    std::mt19937 rng(seed);
    std::normal_distribution<double> n(0.0, 1.0);
    for (int k = 0; k / 100.0 <= kDuration + 1e-9; ++k) {
      const double tau = kOffset + k / 100.0;
      const Vec3 world = circling(tau - kOffset) * truth.head_in_rig;
      head.times_s.push_back(tau);
      head.positions_m.push_back(truth.world_from_mocap.inverse() * world + Vec3(n(rng), n(rng), n(rng)) * 0.015);
    }
    const MocapRegistrationResult r = register_mocap(rig, head, {}, "test");
    std::printf("[ figures  ] seed %u: offset %+.4f s (runner-up %+.4f s at %.2fx the residual)\n", seed, r.offset_s,
                r.runner_up_offset_s, r.runner_up_cost_ratio);
    EXPECT_LT(std::abs(r.offset_s - kOffset), 4e-3) << r.brief();
    EXPECT_GE(r.frames_with_mocap, static_cast<int>(rig.size()) - 1) << r.brief();  // (the estimate ± 1 ms)
    ambiguous += r.runner_up_cost_ratio < 1.5;
  }
  EXPECT_EQ(ambiguous, 6);  // every seed: the repeat is real, and said
}

TEST(MocapRegistration, EstimatesTheScaleOfAFileInUnknownUnits) {
  Truth truth = default_truth();
  truth.scale = 0.0254;  // a file in inches read as metres
  const auto rig = video(6.0);
  const auto head = track(truth, 0.0, 7.0);
  MocapRegistrationOptions o;
  o.estimate_scale = true;
  const MocapRegistrationResult r = register_mocap(rig, head, o, "test");
  SCOPED_TRACE(r.brief());
  EXPECT_NEAR(r.scale / truth.scale, 1.0, 2e-5);
  EXPECT_NEAR(r.offset_s, truth.offset_s, 1.5e-5);
  EXPECT_LT((r.head_in_rig_m - truth.head_in_rig).norm(), 2e-4);
  // Without the scale, the same file cannot be registered at all.
  EXPECT_THROW(register_mocap(rig, head, {}, "test"), InputError);
}

TEST(MocapRegistration, FindsANegativeOffsetAndOneInsideAGivenRange) {
  Truth truth = default_truth();
  truth.offset_s = -1.4;  // the mocap started 1.4 s after the video
  const auto rig = video(6.0);
  const auto head = track(truth, 0.0, 6.0);  // covers video 1.4 .. 6 s: 77 % of the frames
  MocapRegistrationOptions o;
  o.min_overlap = 0.7;
  const MocapRegistrationResult r = register_mocap(rig, head, o, "test");
  EXPECT_NEAR(r.offset_s, truth.offset_s, 1.5e-5);
  EXPECT_GT(r.frames_outside_clip, 0);
  EXPECT_EQ(r.frames_with_mocap + r.frames_outside_clip, static_cast<int>(rig.size()));
  o.offset_min_s = -1.5;
  o.offset_max_s = -1.3;
  const MocapRegistrationResult in_range = register_mocap(rig, head, o, "test");
  EXPECT_NEAR(in_range.offset_s, truth.offset_s, 1.5e-5);
  EXPECT_LT(in_range.offsets_searched, r.offsets_searched);
}

TEST(MocapRegistration, MocapThatDoesNotOverlapTheVideoIsAnInputError) {
  const Truth truth = default_truth();
  const auto rig = video(6.0);
  // 2 s of mocap for 6 s of video: no offset keeps 80 % of the frames inside.
  const auto short_clip = track(truth, 0.0, 2.0);
  try {
    register_mocap(rig, short_clip, {}, "walk");
    FAIL() << "expected an InputError";
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("walk"), std::string::npos) << m;
    EXPECT_NE(m.find("does not overlap the video"), std::string::npos) << m;
    EXPECT_NE(m.find("0.000..2.000"), std::string::npos) << m;
  }
  // A long clip but a range that excludes every overlap.
  const auto clip = track(truth, 0.0, 7.0);
  MocapRegistrationOptions o;
  o.offset_min_s = 20;
  o.offset_max_s = 30;
  EXPECT_THROW(register_mocap(rig, clip, o, "walk"), InputError);
}

TEST(MocapRegistration, AnotherSubjectsMocapIsRefused) {
  const Truth truth = default_truth();
  const auto rig = video(6.0);
  MocapHeadTrack other = track(truth, 0.0, 7.0);
  // Someone else: the same world, a different path.
  for (size_t k = 0; k < other.times_s.size(); ++k) {
    const double t = other.times_s[k];
    other.positions_m[k] = truth.world_from_mocap.inverse() * Vec3(2.0 * std::cos(0.7 * t), 1.5 * std::sin(1.1 * t), 1.6);
  }
  try {
    register_mocap(rig, other, {}, "walk");
    FAIL() << "expected an InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("does not follow the rig"), std::string::npos) << e.what();
  }
}

TEST(MocapRegistration, TooFewFramesAndBadOptionsAreInputErrors) {
  const Truth truth = default_truth();
  const auto head = track(truth, 0.0, 7.0);
  const auto few = video(0.2);  // 7 frames
  try {
    register_mocap(few, head, {}, "walk");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("at least 10 frames"), std::string::npos) << e.what();
  }
  MocapRegistrationOptions o;
  o.min_overlap = 0;
  EXPECT_THROW(o.validate("x"), InputError);
  o = {};
  o.offset_min_s = 1;  // max unset
  try {
    o.validate("x");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("offset_min_s and offset_max_s"), std::string::npos) << e.what();
  }
  o = {};
  o.huber_m = -1;
  EXPECT_THROW(o.validate("x"), InputError);
  o = {};
  o.search_samples = 3;
  EXPECT_THROW(o.validate("x"), InputError);
}

TEST(MocapRegistration, AHeadThatNeverTurnsLeavesItsPointFreeAndSaysSo) {
  // Translation only: the head point in the rig frame cannot be told from the
  // world's translation. The fit still places the head (the labels' world
  // positions are right), and the result says what it could not fix.
  Truth truth = default_truth();
  std::vector<RigSample> rig;
  for (int i = 0; i < 150; ++i) {
    const double t = i / 30.0;
    rig.push_back({t, Rigid3(Eigen::Quaterniond::Identity(), Vec3(0.7 * t, 0.6 * std::sin(0.8 * t), 1.6))});
  }
  MocapHeadTrack head;
  head.source = "still head";
  const auto at = [truth](double tau) {
    const double t = tau - truth.offset_s;
    const Vec3 world = Vec3(0.7 * t, 0.6 * std::sin(0.8 * t), 1.6) + truth.head_in_rig;
    return Vec3(truth.world_from_mocap.inverse() * world);
  };
  for (int k = 0; k <= 700; ++k) {
    head.times_s.push_back(k / 100.0);
    head.positions_m.push_back(at(k / 100.0));
  }
  const MocapRegistrationResult r = register_mocap(rig, head, {}, "test");
  EXPECT_NEAR(r.offset_s, truth.offset_s, 1.5e-5);
  EXPECT_LT(r.rms_m, 5e-5);
  EXPECT_FALSE(r.warnings.empty());
  EXPECT_TRUE(std::isnan(r.sigma_head_in_rig_m) || r.sigma_head_in_rig_m > 1.0) << r.brief();
  // Whatever the split, the head lands where the mocap puts it.
  for (const auto& s : rig) {
    const Vec3 mocap_world = r.world_from_mocap * at(s.t_video_s + r.offset_s);
    EXPECT_LT((s.world_from_rig * r.head_in_rig_m - mocap_world).norm(), 1e-4);
  }
}

}  // namespace
}  // namespace egocap::annotate
