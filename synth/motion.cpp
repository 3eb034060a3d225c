#include "synth/motion.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>

#include "core/error.h"

namespace egocap::synth {
namespace {

using tracker::BodyModel;
using tracker::Pose;
using tracker::pose_index;

Eigen::Quaterniond yaw_pitch_roll(double yaw, double pitch, double roll) {
  // Pitch > 0 nods the face down (rotation about the head's +y, which points left).
  return Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3::UnitY()) *
                            Eigen::AngleAxisd(roll, Vec3::UnitX()));
}

void set(Pose& p, const char* name, double value) {
  const int k = pose_index(name);
  if (k < 0) throw JobError(std::string("synth motion: the body model has no parameter ") + name);
  p[k] = value;
}

/// Sagittal-plane posture from world pitches of the segments (positive pitch =
/// the segment's top leans forward), see the kinematic table in body_model.h:
/// a joint's flex about −y swings the segment below it forward, so the
/// segment pitch below joint j is (pitch above) − flex_j.
struct Sagittal {
  double head = 0;        ///< world pitch of the head (face down > 0)
  double chest = 0;       ///< neck → spine_upper segment
  double belly = 0;       ///< spine_upper → spine_lower segment
  double waist = 0;       ///< spine_lower → pelvis segment
  double pelvis = 0;      ///< pelvis → hips segment
  double thigh_fwd[2] = {0, 0};   ///< thigh forward from vertical, right/left
  double shin_back[2] = {0, 0};   ///< shin backward from vertical (knee bends)
  double foot_pitch[2] = {0, 0};  ///< foot pitch (toes up > 0)
  double arm_fwd[2] = {0, 0};     ///< upper arm forward from hanging
  double elbow[2] = {0, 0};       ///< elbow flex
};

void apply(const Sagittal& s, Pose& p) {
  set(p, "neck_flex", s.head - s.chest);
  set(p, "spine_upper_flex", s.chest - s.belly);
  set(p, "spine_lower_flex", s.belly - s.waist);
  set(p, "pelvis_flex", s.waist - s.pelvis);
  const char* side[2] = {"right", "left"};
  for (int i = 0; i < 2; ++i) {
    const std::string sd = side[i];
    const double thigh_pitch = -s.thigh_fwd[i];
    set(p, (sd + "_hip_flex").c_str(), s.pelvis - thigh_pitch);
    const double shin_pitch = s.shin_back[i];
    set(p, (sd + "_knee_flex").c_str(), shin_pitch - thigh_pitch);
    set(p, (sd + "_ankle_flex").c_str(), shin_pitch + s.foot_pitch[i]);
    // Shoulders hang from spine_upper, whose frame carries the belly segment's pitch.
    set(p, (sd + "_shoulder_flex").c_str(), s.belly + s.arm_fwd[i]);
    set(p, (sd + "_elbow_flex").c_str(), s.elbow[i]);
  }
}

/// Smooth bump 0 → 1 → 0 over one period (raised cosine).
double bump(double phase) { return 0.5 - 0.5 * std::cos(2.0 * kPi * phase); }

MotionSample finish(const BodyModel& body, const Vec3& xy_floor, const Eigen::Quaterniond& q, Pose pose) {
  pose = tracker::clamp_to_limits(pose);
  MotionSample s;
  s.pose = pose;
  const double z = floor_contact_head_height(body, q, pose);
  s.world_from_head = Rigid3(q, Vec3(xy_floor.x(), xy_floor.y(), z));
  return s;
}

MotionSample walk(const BodyModel& body, double t) {
  const double lap_s = 10.0, a = 0.75, b = 0.55;
  const double u = 2.0 * kPi * t / lap_s;
  const Vec3 pos(a * std::cos(u), b * std::sin(u), 0);
  const double yaw = std::atan2(b * std::cos(u), -a * std::sin(u));  // along the tangent
  const double phi = 2.0 * kPi * 0.9 * t;                            // gait phase
  Sagittal s;
  s.head = 0.30 + 0.03 * std::sin(2 * phi);
  s.chest = s.belly = s.waist = 0.04;
  s.pelvis = 0.06;
  for (int i = 0; i < 2; ++i) {
    const double ph = phi + (i == 0 ? 0.0 : kPi);
    s.thigh_fwd[i] = 0.08 + 0.38 * std::sin(ph);
    s.shin_back[i] = std::max(0.0, 0.05 + 0.45 * std::sin(ph + 2.2)) - s.thigh_fwd[i] * 0.0;
    s.foot_pitch[i] = 0.15 * std::sin(ph + 0.6);
    s.arm_fwd[i] = -0.30 * std::sin(ph);  // counter-swing
    s.elbow[i] = 0.35 + 0.15 * std::sin(ph + 1.0);
  }
  Pose p;
  apply(s, p);
  set(p, "spine_lower_twist", 0.10 * std::sin(phi));
  set(p, "right_shoulder_abduct", 0.12);
  set(p, "left_shoulder_abduct", 0.12);
  return finish(body, pos, yaw_pitch_roll(yaw, s.head, 0.03 * std::sin(phi)), p);
}

MotionSample gesture(const BodyModel& body, double t) {
  const double yaw = 2.0 * kPi * t / 16.0 + 0.4;
  const Vec3 pos(0.15 * std::cos(0.3 * t), 0.10 * std::sin(0.3 * t), 0);
  Sagittal s;
  s.head = 0.35 + 0.15 * std::sin(2.0 * kPi * t / 3.0);  // nodding
  s.chest = s.belly = s.waist = 0.03;
  s.pelvis = 0.04;
  // Right hand: up over the head and behind it, once every 4 s.
  const double g = std::pow(bump(t / 4.0), 0.7);
  // Left hand: reaches forward, once every 5 s.
  const double k = bump(t / 5.0 + 0.3);
  for (int i = 0; i < 2; ++i) {
    s.thigh_fwd[i] = 0.02;
    s.shin_back[i] = 0.04;
  }
  s.arm_fwd[0] = 2.95 * g;
  s.elbow[0] = 0.2 + 1.9 * g;
  s.arm_fwd[1] = 1.35 * k;
  s.elbow[1] = 0.25 + 0.3 * (1.0 - k);
  Pose p;
  apply(s, p);
  set(p, "right_shoulder_abduct", 0.10 - 0.25 * g);
  set(p, "right_shoulder_twist", 0.3 * g);
  set(p, "left_shoulder_abduct", 0.12);
  set(p, "left_wrist_flex", 0.4 * std::sin(2.0 * kPi * t));  // waving
  set(p, "neck_twist", 0.25 * std::sin(2.0 * kPi * t / 7.0));
  return finish(body, pos, yaw_pitch_roll(yaw, s.head, 0.0), p);
}

MotionSample crouch(const BodyModel& body, double t) {
  const double c = bump(t / 4.0);  // 0 standing .. 1 deepest
  const double yaw = 2.0 * kPi * t / 20.0 - 0.8;
  const Vec3 pos(-0.2, 0.25, 0);
  Sagittal s;
  s.head = 0.30 + 0.15 * c;
  s.chest = 0.05 + 0.35 * c;
  s.belly = 0.05 + 0.45 * c;
  s.waist = 0.05 + 0.55 * c;
  s.pelvis = 0.05 + 0.65 * c;
  for (int i = 0; i < 2; ++i) {
    s.thigh_fwd[i] = 0.02 + 1.45 * c;
    s.shin_back[i] = 0.03 + 0.85 * c;
    s.foot_pitch[i] = 0.0;
    s.arm_fwd[i] = 0.15 + 1.15 * c;
    s.elbow[i] = 0.2 + 0.3 * c;
  }
  Pose p;
  apply(s, p);
  set(p, "right_hip_abduct", 0.08 + 0.12 * c);
  set(p, "left_hip_abduct", 0.08 + 0.12 * c);
  return finish(body, pos, yaw_pitch_roll(yaw, s.head, 0.0), p);
}

}  // namespace

double floor_contact_head_height(const BodyModel& body, const Eigen::Quaterniond& q, const Pose& pose) {
  const auto joints = body.joint_poses(Rigid3(q, Vec3::Zero()), pose);
  const double sole = 0.03 * body.shape().height_m;  // ankle joint to sole
  double lowest = 0;
  bool first = true;
  for (const Label l : {Label::kRightFoot, Label::kLeftFoot}) {
    const int j = kLabelJoint[static_cast<int>(l)];
    const Vec3 toe = joints[j] * body.label_offset(l);
    const double z = std::min(toe.z(), joints[j].translation.z() - sole);
    lowest = first ? z : std::min(lowest, z);
    first = false;
  }
  return -lowest;
}

const std::vector<std::string>& builtin_motion_names() {
  static const std::vector<std::string> names = {"walk", "gesture", "crouch"};
  return names;
}

Motion make_builtin_motion(const std::string& name, const BodyModel& body) {
  if (name == "walk") return [body](double t) { return walk(body, t); };
  if (name == "gesture") return [body](double t) { return gesture(body, t); };
  if (name == "crouch") return [body](double t) { return crouch(body, t); };
  throw InputError("--motion: unknown motion '" + name + "' (expected walk, gesture, crouch or a .bvh file)");
}

// ------------------------------------------------------------ tracked motion --
namespace {

constexpr int kNumIkParams = 6 + tracker::kNumPoseParams;

MotionSample unpack(const Eigen::Matrix<double, kNumIkParams, 1>& x, const Rigid3& base) {
  MotionSample s;
  const Vec3 dr = x.segment<3>(3);
  s.world_from_head = Rigid3(Eigen::Quaterniond(Eigen::AngleAxisd(dr.norm(), dr.norm() > 0 ? Vec3(dr.normalized()) : Vec3(Vec3::UnitZ()))) *
                                 base.rotation,
                             base.translation + x.segment<3>(0));
  for (int k = 0; k < tracker::kNumPoseParams; ++k) s.pose[k] = x(6 + k);
  return s;
}

Eigen::VectorXd ik_residual(const BodyModel& body, const Eigen::Matrix<double, kNumIkParams, 1>& x,
                            const Rigid3& base, const std::array<Vec3, kNumLabels>& target,
                            const std::array<bool, kNumLabels>& observed, double prior_weight) {
  const MotionSample s = unpack(x, base);
  const auto joints = body.joint_poses(s.world_from_head, s.pose);
  Eigen::VectorXd r(3 * kNumLabels + tracker::kNumPoseParams);
  for (int l = 0; l < kNumLabels; ++l) {
    const Vec3 p = joints[kLabelJoint[l]] * body.label_offset(static_cast<Label>(l));
    r.segment<3>(3 * l) = observed[l] ? Vec3(p - target[l]) : Vec3::Zero();
  }
  for (int k = 0; k < tracker::kNumPoseParams; ++k) r(3 * kNumLabels + k) = prior_weight * x(6 + k);
  return r;
}

/// Levenberg–Marquardt from `start`; returns the fitted sample and its RMS joint error.
MotionSample fit_frame(const BodyModel& body, const MotionSample& start, const std::array<Vec3, kNumLabels>& target,
                       const std::array<bool, kNumLabels>& observed, double* rms_m) {
  const Rigid3 base = start.world_from_head;
  Eigen::Matrix<double, kNumIkParams, 1> x = Eigen::Matrix<double, kNumIkParams, 1>::Zero();
  for (int k = 0; k < tracker::kNumPoseParams; ++k) x(6 + k) = start.pose[k];
  const double prior = 0.02;  // m per rad: keeps unobserved DOFs (twists) near rest
  double lambda = 1e-3;
  Eigen::VectorXd r = ik_residual(body, x, base, target, observed, prior);
  for (int it = 0; it < 60; ++it) {
    Eigen::MatrixXd jac(r.size(), kNumIkParams);
    const double h = 1e-6;
    for (int p = 0; p < kNumIkParams; ++p) {
      auto xp = x;
      xp(p) += h;
      jac.col(p) = (ik_residual(body, xp, base, target, observed, prior) - r) / h;
    }
    const Eigen::MatrixXd jtj = jac.transpose() * jac;
    const Eigen::VectorXd jtr = jac.transpose() * r;
    bool improved = false;
    for (int tries = 0; tries < 8 && !improved; ++tries) {
      Eigen::MatrixXd a = jtj;
      a.diagonal() += lambda * (jtj.diagonal().array() + 1e-9).matrix();
      const Eigen::Matrix<double, kNumIkParams, 1> step = a.ldlt().solve(-jtr);
      Eigen::Matrix<double, kNumIkParams, 1> xn = x + step;
      Pose clamped;
      for (int k = 0; k < tracker::kNumPoseParams; ++k) clamped[k] = xn(6 + k);
      clamped = tracker::clamp_to_limits(clamped);
      for (int k = 0; k < tracker::kNumPoseParams; ++k) xn(6 + k) = clamped[k];
      const Eigen::VectorXd rn = ik_residual(body, xn, base, target, observed, prior);
      if (rn.squaredNorm() < r.squaredNorm()) {
        const double gain = r.squaredNorm() - rn.squaredNorm();
        x = xn;
        r = rn;
        lambda = std::max(1e-7, lambda * 0.3);
        improved = true;
        if (gain < 1e-12) it = 1000;
      } else {
        lambda *= 10;
      }
    }
    if (!improved) break;
  }
  int n = 0;
  double ss = 0;
  for (int l = 0; l < kNumLabels; ++l)
    if (observed[l]) {
      ss += r.segment<3>(3 * l).squaredNorm();
      ++n;
    }
  if (rms_m) *rms_m = n ? std::sqrt(ss / n) : 0.0;
  return unpack(x, base);
}

MotionSample initial_guess(const std::array<Vec3, kNumLabels>& p, const std::array<bool, kNumLabels>& obs) {
  auto has = [&](Label l) { return obs[static_cast<int>(l)]; };
  auto at = [&](Label l) { return p[static_cast<int>(l)]; };
  MotionSample s;
  const Vec3 head = has(Label::kHead) ? at(Label::kHead) : Vec3(0, 0, 1.6);
  Vec3 left = Vec3::UnitY();
  if (has(Label::kLeftShoulder) && has(Label::kRightShoulder))
    left = at(Label::kLeftShoulder) - at(Label::kRightShoulder);
  else if (has(Label::kLeftHip) && has(Label::kRightHip))
    left = at(Label::kLeftHip) - at(Label::kRightHip);
  left.z() = 0;
  if (left.norm() < 1e-6) left = Vec3::UnitY();
  left.normalize();
  const Vec3 up = Vec3::UnitZ();
  const Vec3 fwd = left.cross(up);
  Mat3 r;
  r.col(0) = fwd;
  r.col(1) = left;
  r.col(2) = up;
  s.world_from_head = Rigid3(r, head);
  return s;
}

}  // namespace

Motion make_tracked_motion(const LabelTrack& track, const BodyModel& body, double* rms_m) {
  if (track.times_s.empty() || track.times_s.size() != track.positions_m.size())
    throw InputError("label track: no samples, or times and positions differ in length");
  int observed = 0;
  for (bool b : track.observed) observed += b ? 1 : 0;
  if (observed < 6) throw InputError("label track: fewer than 6 of the 18 labels are observed");
  for (size_t i = 1; i < track.times_s.size(); ++i)
    if (!(track.times_s[i] > track.times_s[i - 1])) throw InputError("label track: times are not ascending");
  auto samples = std::make_shared<std::vector<MotionSample>>();
  samples->reserve(track.times_s.size());
  double ss = 0;
  for (size_t i = 0; i < track.times_s.size(); ++i) {
    MotionSample start = i == 0 ? initial_guess(track.positions_m[i], track.observed) : samples->back();
    if (i > 0) start.world_from_head.translation += track.positions_m[i][0] - track.positions_m[i - 1][0];
    double rms = 0;
    // The first frame starts from rest: a few restarts of LM converge to the posture.
    MotionSample s = fit_frame(body, start, track.positions_m[i], track.observed, &rms);
    if (i == 0) s = fit_frame(body, s, track.positions_m[i], track.observed, &rms);
    ss += rms * rms;
    samples->push_back(s);
  }
  if (rms_m) *rms_m = std::sqrt(ss / static_cast<double>(track.times_s.size()));
  auto times = std::make_shared<std::vector<double>>(track.times_s);
  return [samples, times](double t) {
    const auto& ts = *times;
    if (t <= ts.front()) return samples->front();
    if (t >= ts.back()) return samples->back();
    const size_t hi = static_cast<size_t>(std::upper_bound(ts.begin(), ts.end(), t) - ts.begin());
    const size_t lo = hi - 1;
    const double a = (t - ts[lo]) / (ts[hi] - ts[lo]);
    const MotionSample& s0 = (*samples)[lo];
    const MotionSample& s1 = (*samples)[hi];
    MotionSample out;
    out.world_from_head = interpolate(s0.world_from_head, s1.world_from_head, a);
    for (int k = 0; k < tracker::kNumPoseParams; ++k) out.pose[k] = (1 - a) * s0.pose[k] + a * s1.pose[k];
    return out;
  };
}

}  // namespace egocap::synth
