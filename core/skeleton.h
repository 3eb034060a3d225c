#pragma once
// The body as the workbench names it.
//
// Skeleton: EgoCap's 17 joints, rooted at the head (the rig moves with the
// head, so every other joint hangs below it like a puppet). The tracker owns
// the kinematics (twists, limits); this file owns the names, the tree and the
// left/right symmetry.
//
// Labels: EgoCap's 18 detection labels (the 18 heat maps), in this order:
//   head, neck,
//   right shoulder, right elbow, right wrist, right hand,
//   left  shoulder, left  elbow, left  wrist, left  hand,
//   right hip, right knee, right ankle, right foot,
//   left  hip, left  knee, left  ankle, left  foot.
// "right" is the subject's right. Hands and feet are end points (labels that
// sit on the wrist and ankle bones, not joints).

#include <array>
#include <optional>
#include <string_view>
#include <utility>

namespace egocap {

enum class Joint : int {
  kHead = 0,
  kNeck,
  kSpineUpper,   // chest
  kSpineLower,   // waist
  kPelvis,
  kRightShoulder, kRightElbow, kRightWrist,
  kLeftShoulder, kLeftElbow, kLeftWrist,
  kRightHip, kRightKnee, kRightAnkle,
  kLeftHip, kLeftKnee, kLeftAnkle,
};
constexpr int kNumJoints = 17;

/// Parent of each joint in the head-rooted tree (-1 for the head).
constexpr std::array<int, kNumJoints> kJointParent = {
    -1,  // head
    0,   // neck <- head
    1,   // spine upper <- neck
    2,   // spine lower <- spine upper
    3,   // pelvis <- spine lower
    2, 5, 6,     // right shoulder <- spine upper, elbow, wrist
    2, 8, 9,     // left shoulder <- spine upper, elbow, wrist
    4, 11, 12,   // right hip <- pelvis, knee, ankle
    4, 14, 15,   // left hip <- pelvis, knee, ankle
};

constexpr std::array<std::string_view, kNumJoints> kJointNames = {
    "head", "neck", "spine_upper", "spine_lower", "pelvis",
    "right_shoulder", "right_elbow", "right_wrist",
    "left_shoulder", "left_elbow", "left_wrist",
    "right_hip", "right_knee", "right_ankle",
    "left_hip", "left_knee", "left_ankle"};

/// Mirror partner of each joint (itself for joints on the midline).
constexpr std::array<int, kNumJoints> kJointFlip = {0, 1, 2, 3, 4, 8, 9, 10, 5, 6, 7,
                                                    14, 15, 16, 11, 12, 13};

enum class Label : int {
  kHead = 0, kNeck,
  kRightShoulder, kRightElbow, kRightWrist, kRightHand,
  kLeftShoulder, kLeftElbow, kLeftWrist, kLeftHand,
  kRightHip, kRightKnee, kRightAnkle, kRightFoot,
  kLeftHip, kLeftKnee, kLeftAnkle, kLeftFoot,
};
constexpr int kNumLabels = 18;

constexpr std::array<std::string_view, kNumLabels> kLabelNames = {
    "head", "neck",
    "right_shoulder", "right_elbow", "right_wrist", "right_hand",
    "left_shoulder", "left_elbow", "left_wrist", "left_hand",
    "right_hip", "right_knee", "right_ankle", "right_foot",
    "left_hip", "left_knee", "left_ankle", "left_foot"};

/// The one left/right flip map: the label a label becomes in a mirrored image.
/// Applying it twice is the identity (tested).
constexpr std::array<int, kNumLabels> kLabelFlip = {0, 1, 6, 7, 8, 9, 2, 3, 4, 5,
                                                    14, 15, 16, 17, 10, 11, 12, 13};

/// Label bones for drawing and for COCO's `skeleton` (0-based pairs here;
/// the COCO writer adds 1).
constexpr std::array<std::pair<int, int>, 17> kLabelBones = {{
    {0, 1}, {1, 2}, {2, 3}, {3, 4}, {4, 5}, {1, 6}, {6, 7}, {7, 8}, {8, 9},
    {1, 10}, {10, 11}, {11, 12}, {12, 13}, {1, 14}, {14, 15}, {15, 16}, {16, 17}}};

/// The joint a label sits on (hands on the wrist bone, feet on the ankle bone).
constexpr std::array<int, kNumLabels> kLabelJoint = {0, 1, 5, 6, 7, 7, 8, 9, 10, 10,
                                                     11, 12, 13, 13, 14, 15, 16, 16};

constexpr std::string_view joint_name(Joint j) { return kJointNames[static_cast<int>(j)]; }
constexpr std::string_view label_name(Label l) { return kLabelNames[static_cast<int>(l)]; }
constexpr Label flip(Label l) { return static_cast<Label>(kLabelFlip[static_cast<int>(l)]); }

std::optional<Joint> joint_from_name(std::string_view name);
std::optional<Label> label_from_name(std::string_view name);

/// COCO visibility flag of a 2D label.
enum class Visibility : int { kNotLabelled = 0, kOccluded = 1, kVisible = 2 };

}  // namespace egocap
