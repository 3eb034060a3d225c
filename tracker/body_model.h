#pragma once
// EgoCap's volumetric body model (paper, "Body Model"; Rhodin et al. 2015):
// a 17-joint skeleton rooted at the head (core/skeleton.h), 37 twist pose
// parameters with anatomical limits, and 91 isotropic Gaussians rigidly
// attached to the joints' frames.
//
// Frames and units
//   body frame     x forward (the way the subject faces), y to the subject's
//                  LEFT, z up; metres. In the rest pose every joint frame is
//                  parallel to the head frame, which is the body frame.
//   joint frame j  origin at joint j; at rest parallel to the head frame.
//                  Gaussians attached to joint j are given in this frame and
//                  move with the segment BELOW j (j -> its children): the head
//                  Gaussians with the head, upper-arm Gaussians with the
//                  shoulder, forearm with the elbow, hand with the wrist,
//                  thigh with the hip, shin with the knee, foot with the ankle.
//   world          z up, metres. world_from_head = identity rotation means the
//                  subject stands upright facing world +x.
//
// Rest pose (all parameters 0): standing upright, arms hanging straight down
// at the sides (palms facing the thighs), legs straight, feet forward.
//
// Kinematics (product of exponentials, Murray/Li/Sastry 1994). Each pose
// parameter θ_k is a rotation about an axis ω_k through joint j(k), given in
// j's rest frame (= parent's frame after the parent's own rotation). For the
// parameters k1..kn of joint j (in table order):
//   R_j = exp(θ_k1 [ω_k1]×) · exp(θ_k2 [ω_k2]×) · … · exp(θ_kn [ω_kn]×)
//   world_from_joint[j] = world_from_joint[parent(j)] · (I, offset_j) · (R_j, 0)
// where offset_j is j's rest position in its parent's frame. The head has no
// parameters: its pose is world_from_head (the 6 global DOF the paper factors
// out). Because the twist axes pass through the joint, R_j never moves joint j
// itself, and a twist whose axis is a bone's direction leaves that bone's
// child joint fixed.
//
// The 37 parameters (index: joint, name, axis in the joint's rest frame,
// limits in radians). "Positive" describes the segment below the joint:
//   0- 2 neck           flex (−y, head nods forward ⇔ torso swings forward
//                       relative to the head), lateral (+x), twist (+z)
//   3- 5 spine_upper    flex (−y), lateral (+x), twist (+z)
//   6- 8 spine_lower    flex (−y), lateral (+x), twist (+z)
//   9-10 pelvis         flex (−y), lateral (+x)
//  11-13 right_shoulder flex (−y, arm forward/up), abduct (−x, arm out to
//                       the right), twist (−z, about the upper-arm bone)
//  14-15 right_elbow    flex (−y, forearm forward), twist (−z, about the
//                       forearm bone: pronation/supination)
//  16-17 right_wrist    flex (+x, towards the palm), deviation (−y)
//  18-24 left shoulder/elbow/wrist: the mirror images (see below)
//  25-27 right_hip      flex (−y, thigh forward), abduct (−x, out to the
//                       right), twist (−z, about the thigh bone)
//  28    right_knee     flex (+y, shin backward)
//  29-30 right_ankle    flex (−y, dorsiflexion: toes up), inversion (+x)
//  31-36 left hip/knee/ankle: mirror images
// Counts: neck 3, spine_upper 3, spine_lower 3, pelvis 2, shoulders 3+3,
// elbows 2+2, wrists 2+2, hips 3+3, knees 1+1, ankles 2+2 = 37.
// Left axes are the right ones mirrored through the sagittal plane (y -> -y):
// a rotation axis ω mirrors to (−ωx, ωy, −ωz), so equal parameter values on
// both sides give mirror-image poses; limits are equal on both sides, and the
// midline x/z limits are symmetric. mirror_pose() maps a pose to its mirror.
//
// Labels (core/skeleton.h order): every label sits on its joint except
//   head  : the head centre (= the head joint, which is placed at the centre
//           of the skull between the ears),
//   hands : a point 0.06·H beyond the wrist along the hand (middle of the palm),
//   feet  : the toe point, 0.11·H forward and 0.03·H below the ankle.
//
// Gaussians: G_q(x) = density_q · exp(−|x − μ_q|² / (2 σ_q²)), density in 1/m
// (an extinction coefficient), so the optical depth through the centre of an
// isolated Gaussian is density·σ·√(2π). The default model uses
// density_q = kCentralOpticalDepth / (σ_q √(2π)) with kCentralOpticalDepth = 5:
// an isolated Gaussian is 99.3 % opaque through its centre (limbs, where
// neighbours overlap, more), and its silhouette edge (alpha 0.99 → 0.01)
// runs from 0.4 σ to 3.2 σ off-centre, alpha 0.5 at 2 σ — so a Gaussian's
// visible radius is ≈ 2 σ, and σ values below are ≈ half the segment radius.

#include <array>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "core/geometry.h"
#include "core/skeleton.h"

namespace egocap::tracker {

constexpr int kNumPoseParams = 37;
constexpr int kNumGaussians = 91;
/// Optical depth through the centre of an isolated default Gaussian (see top).
constexpr double kCentralOpticalDepth = 5.0;

/// Garment ids, as written into garment-id images (0 = no body).
enum class Garment : std::uint8_t { kNone = 0, kSkin = 1, kHair = 2, kShirt = 3, kTrousers = 4, kShoes = 5 };
constexpr int kNumGarments = 6;  ///< including kNone
constexpr std::array<std::string_view, kNumGarments> kGarmentNames = {"none", "skin", "hair", "shirt",
                                                                      "trousers", "shoes"};

/// One pose parameter: a rotation about `axis` (unit, joint's rest frame).
struct PoseDof {
  std::string_view name;  ///< e.g. "right_elbow_flex"
  Joint joint;
  Vec3 axis;
  double min_rad;
  double max_rad;
};

/// The 37 parameters in index order (table above). Index k of this table is
/// index k of Pose::theta_rad.
const std::array<PoseDof, kNumPoseParams>& pose_dofs();
/// Index of a parameter by name ("left_knee_flex"); -1 if unknown.
int pose_index(std::string_view dof_name);
/// Index of the mirror partner of each parameter (itself on the midline), and
/// the sign its value takes in the mirrored pose (−1 for midline x/z axes).
int mirror_dof(int k);
double mirror_sign(int k);

/// Pose: the 37 twist angles, radians, in pose_dofs() order. All zero = rest.
struct Pose {
  std::array<double, kNumPoseParams> theta_rad{};
  double& operator[](int k) { return theta_rad[static_cast<std::size_t>(k)]; }
  double operator[](int k) const { return theta_rad[static_cast<std::size_t>(k)]; }
};

/// The pose with every parameter clamped into its [min_rad, max_rad].
Pose clamp_to_limits(const Pose& pose);
/// Σ_k (amount by which θ_k lies outside its limits)², rad² (0 inside).
double limit_violation(const Pose& pose);
/// The mirror-image pose (through the body's sagittal plane).
Pose mirror_pose(const Pose& pose);

/// A Gaussian of the model, rigidly attached to `joint`.
struct BodyGaussian {
  Joint joint;
  Vec3 centre_in_joint_m;  ///< μ in the joint's frame
  double sigma_m;          ///< standard deviation
  double density_per_m;    ///< density c (extinction at the centre, 1/m)
  Garment garment;
};

/// Per-subject colours, RGB in [0, 1] (display values: the renderer writes
/// them to 8-bit images as they are, no gamma), one per garment (kNone unused).
struct Appearance {
  std::array<Vec3, kNumGarments> colour_rgb = {
      Vec3(0, 0, 0),          // none
      Vec3(0.85, 0.62, 0.50),  // skin
      Vec3(0.18, 0.12, 0.08),  // hair
      Vec3(0.20, 0.35, 0.75),  // shirt
      Vec3(0.30, 0.28, 0.25),  // trousers
      Vec3(0.10, 0.10, 0.10)}; // shoes
};

/// Per-subject shape. Proportions follow Winter's anthropometric segment
/// lengths (fractions of the standing height H), then are scaled.
struct BodyShape {
  double height_m = 1.75;
  /// Multiplies the rest offset of joint j from its parent (bone length);
  /// index = joint (the head's entry is unused).
  std::array<double, kNumJoints> bone_scale;
  /// Multiplies σ (and the centre offsets across the bone) of the Gaussians
  /// attached to joint j: a thicker or thinner segment. Along the bone, the
  /// Gaussians of joint j stretch with the bone_scale of j's first child
  /// (leaves — wrists, ankles — with their own): they follow the bone length.
  std::array<double, kNumJoints> girth_scale;
  BodyShape() { bone_scale.fill(1.0); girth_scale.fill(1.0); }
};

/// A Gaussian after forward kinematics (model order; id = index in the model).
struct PosedGaussian {
  Vec3 centre_in_world;
  double sigma_m;
  double density_per_m;
  Vec3 colour_rgb;  ///< RGB in [0, 1] (display values)
  Garment garment;
  int joint;  ///< core Joint index it is attached to
};

/// Forward kinematics result.
struct PosedBody {
  std::array<Rigid3, kNumJoints> world_from_joint;
  std::array<Vec3, kNumLabels> labels_in_world;  ///< 18 labels, core order
  std::vector<PosedGaussian> gaussians;          ///< kNumGaussians, model order
};

class BodyModel {
 public:
  /// The default EgoCap-like model (91 Gaussians) for a subject.
  explicit BodyModel(const BodyShape& shape = BodyShape(), const Appearance& appearance = Appearance());

  const BodyShape& shape() const { return shape_; }
  const Appearance& appearance() const { return appearance_; }
  /// Rest position of joint j in its parent's frame, metres (zero for the head).
  const Vec3& rest_offset(Joint j) const { return rest_offset_[static_cast<std::size_t>(j)]; }
  /// Label offset from its joint (kLabelJoint) in the joint's frame, metres.
  const Vec3& label_offset(Label l) const { return label_offset_[static_cast<std::size_t>(l)]; }
  const std::vector<BodyGaussian>& gaussians() const { return gaussians_; }
  /// Mirror partner of each Gaussian (index into gaussians(); itself on the
  /// midline). The model is left/right symmetric: every entry is found.
  std::vector<int> gaussian_mirror() const;
  /// The same skeleton, shape and appearance with another set of Gaussians
  /// (centres in their joints' frames, metres): a denser or sparser body,
  /// e.g. for the energy's cost against the Gaussian count (bench/tracker.cpp).
  /// Throws InputError for an empty set, a joint out of range, or a σ or
  /// density that is not positive and finite.
  BodyModel with_gaussians(std::vector<BodyGaussian> gaussians) const;
  /// Replace the appearance (e.g. per-subject colours) keeping the shape.
  void set_appearance(const Appearance& appearance) { appearance_ = appearance; }

  /// Joint frames only (cheap). The pose is used as given (not clamped).
  /// With `axes_in_world`, also every pose parameter's rotation axis in the
  /// world frame (unit), for derivatives: a point p that moves with the
  /// segment below joint(k) or any segment further down changes by
  ///   ∂p/∂θ_k = axes_in_world[k] × (p − world_from_joint[joint(k)].translation),
  /// and points on other segments do not move.
  std::array<Rigid3, kNumJoints> joint_poses(const Rigid3& world_from_head, const Pose& pose,
                                             std::array<Vec3, kNumPoseParams>* axes_in_world = nullptr) const;
  /// Full forward kinematics: joint frames, the 18 labels and the posed
  /// Gaussians. The pose is used as given: call clamp_to_limits() first to
  /// keep it anatomical (synth does).
  PosedBody forward(const Rigid3& world_from_head, const Pose& pose) const;

 private:
  BodyShape shape_;
  Appearance appearance_;
  std::array<Vec3, kNumJoints> rest_offset_;
  std::array<Vec3, kNumLabels> label_offset_;
  std::vector<BodyGaussian> gaussians_;
};

// ---------------------------------------------------------------- rig mount --
// Defaults shared by synth and the tracker so both put the rig in the same
// place. The rig frame has its origin between the two fisheye cameras and its
// axes parallel to the head frame (x forward, y left, z up).

/// head_from_rig: the rig origin 0.12 m in front of and 0.06 m above the head
/// centre (a helmet-mounted boom in front of the forehead), axes as the head.
/// The tracker's and the annotate tests' default. The software studio mounts
/// its boom further out (synth/studio.h HeadRigOptions::head_from_rig, 0.25 m
/// in front, 0.04 m below) and writes its mount in truth/studio.json; the
/// product always takes the mount from the session, never from this default.
Rigid3 default_head_from_rig();

/// rig_from_camera of a downward-looking fisheye camera (OpenCV camera axes):
/// the left camera (left = true) at +y baseline/2, the right one at −y. The
/// optical axis points down and tilts back towards the body by
/// `tilt_back_rad`; image "up" points backwards over the shoulders and image
/// right is the subject's left (the camera looks back at the wearer), so the
/// torso appears near the top of the image and the feet below the centre.
Rigid3 default_rig_from_camera(bool left, double baseline_m = 0.35, double tilt_back_rad = 0.2);

}  // namespace egocap::tracker
