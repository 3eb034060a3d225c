#include "tracker/body_model.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace egocap::tracker {
namespace {

constexpr double kSqrt2Pi = 2.50662827463100050242;

// Axes in the body frame (x forward, y left, z up).
const Vec3 kX(1, 0, 0), kY(0, 1, 0), kZ(0, 0, 1);

/// Mirror of a rotation axis through the sagittal plane y -> -y:
/// M exp([w]) M = exp([-M w]) for the reflection M = diag(1, -1, 1).
Vec3 mirror_axis(const Vec3& w) { return {-w.x(), w.y(), -w.z()}; }
Vec3 mirror_point(const Vec3& p) { return {p.x(), -p.y(), p.z()}; }

std::array<PoseDof, kNumPoseParams> make_dofs() {
  using J = Joint;
  // Right-side limbs; the left side is filled in by mirroring below.
  std::array<PoseDof, kNumPoseParams> d{{
      {"neck_flex", J::kNeck, -kY, deg_to_rad(-40), deg_to_rad(50)},
      {"neck_lateral", J::kNeck, kX, deg_to_rad(-35), deg_to_rad(35)},
      {"neck_twist", J::kNeck, kZ, deg_to_rad(-70), deg_to_rad(70)},
      {"spine_upper_flex", J::kSpineUpper, -kY, deg_to_rad(-20), deg_to_rad(35)},
      {"spine_upper_lateral", J::kSpineUpper, kX, deg_to_rad(-20), deg_to_rad(20)},
      {"spine_upper_twist", J::kSpineUpper, kZ, deg_to_rad(-30), deg_to_rad(30)},
      {"spine_lower_flex", J::kSpineLower, -kY, deg_to_rad(-25), deg_to_rad(50)},
      {"spine_lower_lateral", J::kSpineLower, kX, deg_to_rad(-25), deg_to_rad(25)},
      {"spine_lower_twist", J::kSpineLower, kZ, deg_to_rad(-30), deg_to_rad(30)},
      {"pelvis_flex", J::kPelvis, -kY, deg_to_rad(-30), deg_to_rad(60)},
      {"pelvis_lateral", J::kPelvis, kX, deg_to_rad(-20), deg_to_rad(20)},
      {"right_shoulder_flex", J::kRightShoulder, -kY, deg_to_rad(-50), deg_to_rad(170)},
      {"right_shoulder_abduct", J::kRightShoulder, -kX, deg_to_rad(-20), deg_to_rad(160)},
      {"right_shoulder_twist", J::kRightShoulder, -kZ, deg_to_rad(-80), deg_to_rad(80)},
      {"right_elbow_flex", J::kRightElbow, -kY, deg_to_rad(0), deg_to_rad(150)},
      {"right_elbow_twist", J::kRightElbow, -kZ, deg_to_rad(-80), deg_to_rad(80)},
      {"right_wrist_flex", J::kRightWrist, kX, deg_to_rad(-70), deg_to_rad(70)},
      {"right_wrist_deviation", J::kRightWrist, -kY, deg_to_rad(-20), deg_to_rad(30)},
      {}, {}, {}, {}, {}, {}, {},  // 18-24 left arm (mirrored)
      {"right_hip_flex", J::kRightHip, -kY, deg_to_rad(-30), deg_to_rad(120)},
      {"right_hip_abduct", J::kRightHip, -kX, deg_to_rad(-25), deg_to_rad(50)},
      {"right_hip_twist", J::kRightHip, -kZ, deg_to_rad(-45), deg_to_rad(45)},
      {"right_knee_flex", J::kRightKnee, kY, deg_to_rad(0), deg_to_rad(150)},
      {"right_ankle_flex", J::kRightAnkle, -kY, deg_to_rad(-45), deg_to_rad(25)},
      {"right_ankle_inversion", J::kRightAnkle, kX, deg_to_rad(-25), deg_to_rad(25)},
      {}, {}, {}, {}, {}, {},  // 31-36 left leg (mirrored)
  }};
  static constexpr std::array<std::string_view, 7> kLeftArm = {
      "left_shoulder_flex", "left_shoulder_abduct", "left_shoulder_twist", "left_elbow_flex",
      "left_elbow_twist",   "left_wrist_flex",      "left_wrist_deviation"};
  static constexpr std::array<std::string_view, 6> kLeftLeg = {"left_hip_flex",   "left_hip_abduct",
                                                               "left_hip_twist",  "left_knee_flex",
                                                               "left_ankle_flex", "left_ankle_inversion"};
  for (int i = 0; i < 7; ++i) {
    const PoseDof& r = d[static_cast<std::size_t>(11 + i)];
    d[static_cast<std::size_t>(18 + i)] = {kLeftArm[static_cast<std::size_t>(i)],
                                           static_cast<Joint>(kJointFlip[static_cast<int>(r.joint)]),
                                           mirror_axis(r.axis), r.min_rad, r.max_rad};
  }
  for (int i = 0; i < 6; ++i) {
    const PoseDof& r = d[static_cast<std::size_t>(25 + i)];
    d[static_cast<std::size_t>(31 + i)] = {kLeftLeg[static_cast<std::size_t>(i)],
                                           static_cast<Joint>(kJointFlip[static_cast<int>(r.joint)]),
                                           mirror_axis(r.axis), r.min_rad, r.max_rad};
  }
  return d;
}

/// Parameter ranges [first, last) per joint, from the table.
struct JointDofRange {
  std::array<int, kNumJoints> first{}, count{};
};
const JointDofRange& joint_dof_ranges() {
  static const JointDofRange r = [] {
    JointDofRange out;
    out.first.fill(-1);
    const auto& dofs = pose_dofs();
    for (int k = 0; k < kNumPoseParams; ++k) {
      const int j = static_cast<int>(dofs[static_cast<std::size_t>(k)].joint);
      if (out.first[static_cast<std::size_t>(j)] < 0) out.first[static_cast<std::size_t>(j)] = k;
      ++out.count[static_cast<std::size_t>(j)];
    }
    return out;
  }();
  return r;
}

// Rest joint positions in the body frame, fractions of the height H, with the
// floor at z = -0.925 H relative to the head centre written here as absolute
// heights (Winter, Biomechanics and Motor Control of Human Movement, segment
// proportions: shoulder 0.818 H, elbow 0.630 H, wrist 0.485 H, hip 0.530 H,
// knee 0.285 H, ankle 0.039 H; head centre 0.925 H). Right side (y < 0).
struct RestJoint {
  double x, y, z;
};
constexpr std::array<RestJoint, kNumJoints> kRestAbs = {{
    {0.000, 0.000, 0.925},   // head (centre of the skull)
    {-0.015, 0.000, 0.850},  // neck (base of the neck)
    {-0.020, 0.000, 0.760},  // spine upper (chest)
    {-0.015, 0.000, 0.650},  // spine lower (waist)
    {-0.010, 0.000, 0.570},  // pelvis
    {-0.020, -0.105, 0.815}, {-0.020, -0.105, 0.630}, {-0.020, -0.105, 0.485},  // right arm
    {-0.020, 0.105, 0.815},  {-0.020, 0.105, 0.630},  {-0.020, 0.105, 0.485},   // left arm
    {0.000, -0.050, 0.530},  {0.000, -0.050, 0.285},  {0.000, -0.050, 0.039},   // right leg
    {0.000, 0.050, 0.530},   {0.000, 0.050, 0.285},   {0.000, 0.050, 0.039},    // left leg
}};

struct GaussianDef {
  Joint joint;
  double x, y, z;  // centre in the joint frame, fractions of H
  double sigma;    // fraction of H
  Garment garment;
};

// The 91 Gaussians. Limbs are listed for the right side only (mirrored for
// the left); midline entries with y != 0 are listed for y < 0 and mirrored.
std::vector<GaussianDef> gaussian_defs() {
  using J = Joint;
  using G = Garment;
  std::vector<GaussianDef> out;
  auto add = [&](J j, double x, double y, double z, double s, G g) { out.push_back({j, x, y, z, s, g}); };
  auto add_sym = [&](J j, double x, double y, double z, double s, G g) {
    add(j, x, y, z, s, g);
    add(j, x, -y, z, s, g);
  };
  // Head (8): 5 skin (face, jaw, cheeks, nose), 3 hair.
  add(J::kHead, 0.025, 0.0, -0.005, 0.020, G::kSkin);
  add(J::kHead, 0.020, 0.0, -0.040, 0.016, G::kSkin);
  add_sym(J::kHead, 0.015, -0.025, -0.020, 0.015, G::kSkin);
  add(J::kHead, 0.045, 0.0, -0.005, 0.008, G::kSkin);
  add(J::kHead, -0.005, 0.0, 0.025, 0.022, G::kHair);
  add(J::kHead, -0.030, 0.0, 0.000, 0.018, G::kHair);
  add(J::kHead, 0.000, 0.0, 0.045, 0.015, G::kHair);
  // Neck (3): 2 skin, 1 collar.
  add(J::kNeck, 0.005, 0.0, 0.030, 0.016, G::kSkin);
  add(J::kNeck, 0.000, 0.0, 0.000, 0.018, G::kSkin);
  add(J::kNeck, -0.005, 0.0, -0.030, 0.020, G::kShirt);
  // Chest (12): 3 across x 2 high x 2 deep.
  for (double z : {0.035, -0.015})
    for (double x : {0.025, -0.020}) {
      add(J::kSpineUpper, x, 0.0, z, 0.026, G::kShirt);
      add_sym(J::kSpineUpper, x, -0.050, z, 0.026, G::kShirt);
    }
  // Abdomen (8): 2 across x 2 high x 2 deep.
  for (double z : {0.020, -0.030})
    for (double x : {0.020, -0.020}) add_sym(J::kSpineLower, x, -0.035, z, 0.025, G::kShirt);
  // Pelvis (8).
  for (double z : {0.000, -0.040})
    for (double x : {0.015, -0.025}) add_sym(J::kPelvis, x, -0.040, z, 0.026, G::kTrousers);
  // Right arm: upper arm (4, short sleeve), forearm (4), hand (3).
  add(J::kRightShoulder, 0.0, 0.0, 0.000, 0.020, G::kShirt);
  add(J::kRightShoulder, 0.0, 0.0, -0.055, 0.016, G::kShirt);
  add(J::kRightShoulder, 0.0, 0.0, -0.105, 0.015, G::kSkin);
  add(J::kRightShoulder, 0.0, 0.0, -0.150, 0.014, G::kSkin);
  add(J::kRightElbow, 0.0, 0.0, -0.010, 0.014, G::kSkin);
  add(J::kRightElbow, 0.0, 0.0, -0.050, 0.013, G::kSkin);
  add(J::kRightElbow, 0.0, 0.0, -0.090, 0.012, G::kSkin);
  add(J::kRightElbow, 0.0, 0.0, -0.130, 0.010, G::kSkin);
  add(J::kRightWrist, 0.0, 0.0, -0.025, 0.011, G::kSkin);
  add(J::kRightWrist, 0.0, 0.0, -0.055, 0.011, G::kSkin);
  add(J::kRightWrist, 0.0, 0.0, -0.085, 0.009, G::kSkin);
  // Right leg: thigh (6), shin (5), foot (4).
  const std::array<double, 6> thigh_z = {0.000, -0.045, -0.090, -0.135, -0.180, -0.225};
  const std::array<double, 6> thigh_s = {0.026, 0.025, 0.023, 0.021, 0.019, 0.017};
  for (std::size_t i = 0; i < 6; ++i) add(J::kRightHip, 0.005, 0.0, thigh_z[i], thigh_s[i], G::kTrousers);
  const std::array<double, 5> shin_z = {-0.010, -0.060, -0.110, -0.160, -0.210};
  const std::array<double, 5> shin_s = {0.017, 0.017, 0.015, 0.013, 0.011};
  for (std::size_t i = 0; i < 5; ++i) add(J::kRightKnee, 0.0, 0.0, shin_z[i], shin_s[i], G::kTrousers);
  add(J::kRightAnkle, -0.010, 0.0, -0.012, 0.012, G::kShoes);
  add(J::kRightAnkle, 0.025, 0.0, -0.018, 0.011, G::kShoes);
  add(J::kRightAnkle, 0.060, 0.0, -0.020, 0.010, G::kShoes);
  add(J::kRightAnkle, 0.092, 0.0, -0.022, 0.009, G::kShoes);
  // Left limbs: mirror of the right ones.
  const std::size_t n = out.size();
  for (std::size_t i = 0; i < n; ++i) {
    const GaussianDef g = out[i];
    const int j = static_cast<int>(g.joint);
    if (kJointFlip[static_cast<std::size_t>(j)] != j)
      add(static_cast<J>(kJointFlip[static_cast<std::size_t>(j)]), g.x, -g.y, g.z, g.sigma, g.garment);
  }
  return out;
}

/// First child of a joint (-1 for leaves).
int first_child(int j) {
  for (int c = 0; c < kNumJoints; ++c)
    if (kJointParent[static_cast<std::size_t>(c)] == j) return c;
  return -1;
}

}  // namespace

const std::array<PoseDof, kNumPoseParams>& pose_dofs() {
  static const std::array<PoseDof, kNumPoseParams> dofs = make_dofs();
  return dofs;
}

int pose_index(std::string_view dof_name) {
  const auto& dofs = pose_dofs();
  for (int k = 0; k < kNumPoseParams; ++k)
    if (dofs[static_cast<std::size_t>(k)].name == dof_name) return k;
  return -1;
}

int mirror_dof(int k) {
  if (k >= 11 && k < 18) return k + 7;
  if (k >= 18 && k < 25) return k - 7;
  if (k >= 25 && k < 31) return k + 6;
  if (k >= 31 && k < 37) return k - 6;
  return k;
}

double mirror_sign(int k) {
  // Mirrored axis of k must equal ±(axis of its partner).
  const auto& dofs = pose_dofs();
  const Vec3 m = mirror_axis(dofs[static_cast<std::size_t>(k)].axis);
  return m.dot(dofs[static_cast<std::size_t>(mirror_dof(k))].axis) >= 0.0 ? 1.0 : -1.0;
}

Pose clamp_to_limits(const Pose& pose) {
  Pose out = pose;
  const auto& dofs = pose_dofs();
  for (int k = 0; k < kNumPoseParams; ++k) {
    const auto& d = dofs[static_cast<std::size_t>(k)];
    out[k] = std::clamp(pose[k], d.min_rad, d.max_rad);
  }
  return out;
}

double limit_violation(const Pose& pose) {
  double sum = 0.0;
  const auto& dofs = pose_dofs();
  for (int k = 0; k < kNumPoseParams; ++k) {
    const auto& d = dofs[static_cast<std::size_t>(k)];
    const double over = std::max({0.0, d.min_rad - pose[k], pose[k] - d.max_rad});
    sum += over * over;
  }
  return sum;
}

Pose mirror_pose(const Pose& pose) {
  Pose out;
  for (int k = 0; k < kNumPoseParams; ++k) out[mirror_dof(k)] = mirror_sign(k) * pose[k];
  return out;
}

BodyModel::BodyModel(const BodyShape& shape, const Appearance& appearance)
    : shape_(shape), appearance_(appearance) {
  const double h = shape.height_m;
  const double unit = h;  // table entries are fractions of H
  rest_offset_[0] = Vec3::Zero();
  for (int j = 1; j < kNumJoints; ++j) {
    const auto& c = kRestAbs[static_cast<std::size_t>(j)];
    const auto& p = kRestAbs[static_cast<std::size_t>(kJointParent[static_cast<std::size_t>(j)])];
    rest_offset_[static_cast<std::size_t>(j)] =
        Vec3(c.x - p.x, c.y - p.y, c.z - p.z) * unit * shape.bone_scale[static_cast<std::size_t>(j)];
  }
  // Segment length scale of the segment below joint j: its first child's
  // bone scale (leaves: j's own).
  auto segment_scale = [&](int j) {
    const int c = first_child(j);
    return shape.bone_scale[static_cast<std::size_t>(c >= 0 ? c : j)];
  };
  label_offset_.fill(Vec3::Zero());
  const double wrist_s = unit, ankle_s = unit;
  for (Label l : {Label::kRightHand, Label::kLeftHand})
    label_offset_[static_cast<std::size_t>(l)] =
        Vec3(0, 0, -0.060) * wrist_s * segment_scale(kLabelJoint[static_cast<std::size_t>(l)]);
  for (Label l : {Label::kRightFoot, Label::kLeftFoot})
    label_offset_[static_cast<std::size_t>(l)] =
        Vec3(0.110, 0, -0.030) * ankle_s * segment_scale(kLabelJoint[static_cast<std::size_t>(l)]);

  for (const GaussianDef& d : gaussian_defs()) {
    const int j = static_cast<int>(d.joint);
    const double along = segment_scale(j);
    const double girth = shape.girth_scale[static_cast<std::size_t>(j)];
    // The segment's long axis is z, except for the foot (x).
    const bool foot = d.joint == Joint::kRightAnkle || d.joint == Joint::kLeftAnkle;
    Vec3 c(d.x, d.y, d.z);
    c *= unit;
    if (foot) {
      c.x() *= along;
      c.y() *= girth;
      c.z() *= girth;
    } else {
      c.x() *= girth;
      c.y() *= girth;
      c.z() *= along;
    }
    const double sigma = d.sigma * unit * girth;
    gaussians_.push_back({d.joint, c, sigma, kCentralOpticalDepth / (sigma * kSqrt2Pi), d.garment});
  }
}

BodyModel BodyModel::with_gaussians(std::vector<BodyGaussian> gaussians) const {
  if (gaussians.empty()) throw_input_error("body model", "a body needs at least one Gaussian");
  for (std::size_t i = 0; i < gaussians.size(); ++i) {
    const BodyGaussian& g = gaussians[i];
    const int j = static_cast<int>(g.joint);
    if (j < 0 || j >= kNumJoints) throw_input_error("body model", "Gaussian {}: joint {} is not one of the {} joints", i, j, kNumJoints);
    if (!(std::isfinite(g.sigma_m) && g.sigma_m > 0) || !(std::isfinite(g.density_per_m) && g.density_per_m > 0) ||
        !g.centre_in_joint_m.allFinite())
      throw_input_error("body model", "Gaussian {}: sigma_m {} and density_per_m {} must be positive and finite, the centre finite",
                        i, g.sigma_m, g.density_per_m);
  }
  BodyModel out = *this;
  out.gaussians_ = std::move(gaussians);
  return out;
}

std::vector<int> BodyModel::gaussian_mirror() const {
  std::vector<int> out(gaussians_.size(), -1);
  for (std::size_t a = 0; a < gaussians_.size(); ++a) {
    const auto& ga = gaussians_[a];
    const int ja = kJointFlip[static_cast<std::size_t>(ga.joint)];
    for (std::size_t b = 0; b < gaussians_.size(); ++b) {
      const auto& gb = gaussians_[b];
      if (static_cast<int>(gb.joint) == ja &&
          (mirror_point(ga.centre_in_joint_m) - gb.centre_in_joint_m).norm() < 1e-12 &&
          std::abs(ga.sigma_m - gb.sigma_m) < 1e-12) {
        out[a] = static_cast<int>(b);
        break;
      }
    }
  }
  return out;
}

std::array<Rigid3, kNumJoints> BodyModel::joint_poses(const Rigid3& world_from_head, const Pose& pose,
                                                      std::array<Vec3, kNumPoseParams>* axes_in_world) const {
  std::array<Rigid3, kNumJoints> out;
  out[0] = world_from_head;
  const auto& dofs = pose_dofs();
  const auto& ranges = joint_dof_ranges();
  for (int j = 1; j < kNumJoints; ++j) {
    Eigen::Quaterniond r = Eigen::Quaterniond::Identity();
    const int first = ranges.first[static_cast<std::size_t>(j)];
    const Rigid3& parent = out[static_cast<std::size_t>(kJointParent[static_cast<std::size_t>(j)])];
    for (int i = 0; i < ranges.count[static_cast<std::size_t>(j)]; ++i) {
      const int k = first + i;
      const Vec3& axis = dofs[static_cast<std::size_t>(k)].axis;
      // The axis of θ_k is fixed in the frame the earlier rotations of j left.
      if (axes_in_world) (*axes_in_world)[static_cast<std::size_t>(k)] = parent.rotation * (r * axis);
      r = r * Eigen::Quaterniond(Eigen::AngleAxisd(pose[k], axis));
    }
    out[static_cast<std::size_t>(j)] =
        Rigid3(parent.rotation * r, parent * rest_offset_[static_cast<std::size_t>(j)]);
  }
  return out;
}

PosedBody BodyModel::forward(const Rigid3& world_from_head, const Pose& pose) const {
  PosedBody out;
  out.world_from_joint = joint_poses(world_from_head, pose);
  for (int l = 0; l < kNumLabels; ++l) {
    const Rigid3& wj = out.world_from_joint[static_cast<std::size_t>(kLabelJoint[static_cast<std::size_t>(l)])];
    out.labels_in_world[static_cast<std::size_t>(l)] = wj * label_offset_[static_cast<std::size_t>(l)];
  }
  out.gaussians.reserve(gaussians_.size());
  for (const BodyGaussian& g : gaussians_) {
    const Rigid3& wj = out.world_from_joint[static_cast<std::size_t>(g.joint)];
    out.gaussians.push_back({wj * g.centre_in_joint_m, g.sigma_m, g.density_per_m,
                             appearance_.colour_rgb[static_cast<std::size_t>(g.garment)], g.garment,
                             static_cast<int>(g.joint)});
  }
  return out;
}

Rigid3 default_head_from_rig() { return Rigid3(Eigen::Quaterniond::Identity(), Vec3(0.12, 0.0, 0.06)); }

Rigid3 default_rig_from_camera(bool left, double baseline_m, double tilt_back_rad) {
  const double s = std::sin(tilt_back_rad), c = std::cos(tilt_back_rad);
  Mat3 r;  // columns: camera x, y, z axes in the rig frame
  r.col(0) = Vec3(0, 1, 0);   // image right = subject's left
  r.col(1) = Vec3(c, 0, -s);  // image down = forward
  r.col(2) = Vec3(-s, 0, -c); // optical axis: down, tilted back
  return Rigid3(r, Vec3(0.0, (left ? 0.5 : -0.5) * baseline_m, 0.0));
}

}  // namespace egocap::tracker
