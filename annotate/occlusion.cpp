#include "annotate/occlusion.h"

#include <algorithm>
#include <cmath>
#include <optional>

#include "core/error.h"
#include "tracker/transmittance.h"

namespace egocap::annotate {
namespace {

using L = Label;
int li(L l) { return static_cast<int>(l); }
int ji(Joint j) { return static_cast<int>(j); }

// world_from_torso axes (body frame convention: x forward, y left, z up) from labels.
Mat3 torso_frame(const std::array<Vec3, kNumLabels>& p) {
  const Vec3 mid_hip = 0.5 * (p[li(L::kRightHip)] + p[li(L::kLeftHip)]);
  Vec3 z = p[li(L::kNeck)] - mid_hip;
  if (z.norm() < 1e-9) z = Vec3::UnitZ();
  z.normalize();
  Vec3 y = p[li(L::kLeftShoulder)] - p[li(L::kRightShoulder)];
  y -= y.dot(z) * z;
  if (y.norm() < 1e-9) y = z.unitOrthogonal();
  y.normalize();
  Mat3 r;
  r.col(0) = y.cross(z);
  r.col(1) = y;
  r.col(2) = z;
  return r;
}

// The point each joint's segment runs to (its child for the purpose of stretching), as a
// label index, or -1 for torso joints that move rigidly with the torso.
int segment_end_label(int joint) {
  switch (static_cast<Joint>(joint)) {
    case Joint::kHead: return li(L::kNeck);
    case Joint::kRightShoulder: return li(L::kRightElbow);
    case Joint::kRightElbow: return li(L::kRightWrist);
    case Joint::kRightWrist: return li(L::kRightHand);
    case Joint::kLeftShoulder: return li(L::kLeftElbow);
    case Joint::kLeftElbow: return li(L::kLeftWrist);
    case Joint::kLeftWrist: return li(L::kLeftHand);
    case Joint::kRightHip: return li(L::kRightKnee);
    case Joint::kRightKnee: return li(L::kRightAnkle);
    case Joint::kRightAnkle: return li(L::kRightFoot);
    case Joint::kLeftHip: return li(L::kLeftKnee);
    case Joint::kLeftKnee: return li(L::kLeftAnkle);
    case Joint::kLeftAnkle: return li(L::kLeftFoot);
    default: return -1;
  }
}

// The label sitting on a joint, -1 for spine_upper, spine_lower, pelvis.
int joint_label(int joint) {
  for (int l = 0; l < kNumLabels; ++l)
    if (kLabelJoint[l] == joint && l != li(L::kRightHand) && l != li(L::kLeftHand) && l != li(L::kRightFoot) &&
        l != li(L::kLeftFoot))
      return l;
  return -1;
}

}  // namespace

OcclusionBody::OcclusionBody(const tracker::BodyModel& model, const std::array<Vec3, kNumLabels>& labels,
                             double girth_scale, const TorsoJoints& torso)
    : OcclusionBody(model, labels, uniform_girth(girth_scale), torso) {}

JointGirths uniform_girth(double girth_scale) {
  JointGirths g;
  g.fill(girth_scale);
  return g;
}

OcclusionBody::OcclusionBody(const tracker::BodyModel& model, const std::array<Vec3, kNumLabels>& labels,
                             const JointGirths& girths, const TorsoJoints& torso)
    : labels_(labels) {
  for (const auto* p : {&torso.spine_upper, &torso.spine_lower, &torso.pelvis})
    if (*p && !(*p)->allFinite()) throw_input_error("occlusion body", "a torso joint from the mocap is not finite");
  for (int j = 0; j < kNumJoints; ++j)
    if (!(girths[j] > 0.0) || !std::isfinite(girths[j]))
      throw_input_error("occlusion body", "girth scale of joint '{}' must be a positive number, got {}",
                        kJointNames[j], girths[j]);
  const tracker::PosedBody rest = model.forward(Rigid3::identity(), tracker::Pose{});
  std::array<Vec3, kNumLabels> rest_labels = rest.labels_in_world;
  std::array<Vec3, kNumJoints> rest_joint;
  for (int j = 0; j < kNumJoints; ++j) rest_joint[j] = rest.world_from_joint[j].translation;

  const Mat3 r_torso = torso_frame(labels) * torso_frame(rest_labels).transpose();  // world_from_rest
  const Vec3 mid = 0.5 * (labels[li(L::kRightHip)] + labels[li(L::kLeftHip)]);
  const Vec3 mid_rest = 0.5 * (rest_labels[li(L::kRightHip)] + rest_labels[li(L::kLeftHip)]);
  const double rest_torso = (rest_labels[li(L::kNeck)] - mid_rest).norm();
  const double scale = rest_torso > 1e-9 ? (labels[li(L::kNeck)] - mid).norm() / rest_torso : 1.0;

  // Joint positions in the world.
  std::array<Vec3, kNumJoints> joint_pos;
  for (int j = 0; j < kNumJoints; ++j) {
    const int l = joint_label(j);
    joint_pos[j] = l >= 0 ? labels[l]
                          : Vec3(labels[li(L::kNeck)] + scale * r_torso * (rest_joint[j] - rest_joint[ji(Joint::kNeck)]));
  }
  // Segment rotations (world_from_rest) and along-bone stretch per joint.
  std::array<Mat3, kNumJoints> seg_rot;
  std::array<Vec3, kNumJoints> rest_dir;
  std::array<double, kNumJoints> stretch;
  for (int j = 0; j < kNumJoints; ++j) {
    seg_rot[j] = r_torso;
    // Torso joints (neck, spine, pelvis): their long axis is the body's z, which
    // stretches with the torso's length, not with the girth (as in the model:
    // tracker/body_model.cpp scales z by the bone and x, y by the girth).
    rest_dir[j] = Vec3::UnitZ();
    stretch[j] = scale;
    const int end = segment_end_label(j);
    if (end < 0) continue;
    const Vec3 d_rest = rest_labels[end] - rest_joint[j];
    const Vec3 d_now = labels[end] - joint_pos[j];
    if (d_rest.norm() < 1e-9 || d_now.norm() < 1e-9) continue;
    const Eigen::Quaterniond swing = Eigen::Quaterniond::FromTwoVectors(r_torso * d_rest, d_now);
    seg_rot[j] = swing.toRotationMatrix() * r_torso;
    rest_dir[j] = d_rest.normalized();
    stretch[j] = d_now.norm() / d_rest.norm();
  }
  // The chest (spine_upper) carries the shoulders: its frame and position come from
  // them, not from the torso as a whole. Its y axis is the shoulder line, its
  // rotation about that line the turn of the mid-shoulder -> neck direction, its
  // place the rest offset from the mid-shoulder point scaled by the shoulder
  // width. (The neck's own frame differs from the chest's only by the chest's
  // flex, small in gait; a few millimetres of chest height decide whether the
  // neck label is hidden behind the chest from a head-mounted camera.)
  {
    const Vec3 sh_now = labels[li(L::kLeftShoulder)] - labels[li(L::kRightShoulder)];
    const Vec3 sh_rest = rest_labels[li(L::kLeftShoulder)] - rest_labels[li(L::kRightShoulder)];
    const Vec3 mid_sh = 0.5 * (labels[li(L::kLeftShoulder)] + labels[li(L::kRightShoulder)]);
    const Vec3 mid_sh_rest = 0.5 * (rest_labels[li(L::kLeftShoulder)] + rest_labels[li(L::kRightShoulder)]);
    const auto frame = [](const Vec3& y_dir, const Vec3& up) -> std::optional<Mat3> {
      if (y_dir.norm() < 1e-9) return std::nullopt;
      const Vec3 y = y_dir.normalized();
      Vec3 z = up - up.dot(y) * y;
      if (z.norm() < 1e-9) return std::nullopt;
      z.normalize();
      Mat3 r;
      r.col(0) = y.cross(z);
      r.col(1) = y;
      r.col(2) = z;
      return r;
    };
    const int c = ji(Joint::kSpineUpper), w = ji(Joint::kSpineLower);
    if (torso.spine_upper && torso.spine_lower) {
      // The mocap's chest: its place, the spine's direction below it, its length.
      const Vec3 up_now = *torso.spine_upper - *torso.spine_lower;
      const Vec3 up_rest = rest_joint[c] - rest_joint[w];
      const auto f_now = frame(sh_now, up_now);
      const auto f_rest = frame(sh_rest, up_rest);
      if (f_now && f_rest) {
        seg_rot[c] = *f_now * f_rest->transpose();
        // As in the model, the chest's z (its long axis) stretches with the bone
        // below it (tracker/body_model.cpp: segment scale = first child's bone).
        rest_dir[c] = Vec3::UnitZ();
        stretch[c] = up_now.norm() / up_rest.norm();
      }
      joint_pos[c] = *torso.spine_upper;
    } else {
      const auto f_now = frame(sh_now, labels[li(L::kNeck)] - mid_sh);
      const auto f_rest = frame(sh_rest, rest_labels[li(L::kNeck)] - mid_sh_rest);
      if (f_now && f_rest && sh_rest.norm() > 1e-9) {
        const Mat3 r_chest = *f_now * f_rest->transpose();
        joint_pos[c] = mid_sh + (sh_now.norm() / sh_rest.norm()) * (r_chest * (rest_joint[c] - mid_sh_rest));
        seg_rot[c] = r_chest;
      }
      if (torso.spine_upper) joint_pos[c] = *torso.spine_upper;
    }
  }
  if (torso.spine_lower) joint_pos[ji(Joint::kSpineLower)] = *torso.spine_lower;
  if (torso.pelvis) joint_pos[ji(Joint::kPelvis)] = *torso.pelvis;
  // Rest joint frames are parallel to the head (= world at identity), so a Gaussian's
  // centre in its joint frame is also its rest offset in world axes.
  for (const auto& g : model.gaussians()) {
    const int j = ji(g.joint);
    const double girth_scale = girths[j];
    Vec3 mu = g.centre_in_joint_m;
    if (rest_dir[j].squaredNorm() > 0) {
      const double along = mu.dot(rest_dir[j]);
      mu = along * stretch[j] * rest_dir[j] + girth_scale * scale * (mu - along * rest_dir[j]);
    } else {
      mu *= girth_scale * scale;
    }
    OcclusionGaussian og;
    og.centre_in_world = joint_pos[j] + seg_rot[j] * mu;
    og.sigma_m = g.sigma_m * scale * girth_scale;
    // Keep each Gaussian's central optical depth (density · σ) as in the model.
    og.density_per_m = g.density_per_m / (scale * girth_scale);
    og.joint = j;
    gaussians_.push_back(og);
  }
}

OcclusionBody::OcclusionBody(std::vector<OcclusionGaussian> gaussians, const std::array<Vec3, kNumLabels>& labels)
    : gaussians_(std::move(gaussians)), labels_(labels) {
}

double OcclusionBody::optical_depth(const Vec3& origin, const Vec3& target, double cull_sigmas, int skip_a,
                                    int skip_b) const {
  Vec3 n = target - origin;
  const double len = n.norm();
  if (len <= 0) return 0;
  n /= len;
  const auto skip = [&](const OcclusionGaussian& g) { return g.joint == skip_a || g.joint == skip_b; };
  return tracker::segment_optical_depth(gaussians_, origin, n, len, cull_sigmas, skip);
}

double OcclusionBody::label_transmittance(const Vec3& camera_centre, int label, const OcclusionOptions& options) const {
  const int j = kLabelJoint[label];
  return std::exp(-optical_depth(camera_centre, labels_[label], options.cull_sigmas, j, kJointParent[j]));
}

}  // namespace egocap::annotate
