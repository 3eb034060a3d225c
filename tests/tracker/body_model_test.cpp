#include "tracker/body_model.h"

#include <cmath>
#include <random>
#include <set>

#include <gtest/gtest.h>

#include "core/error.h"

namespace egocap::tracker {
namespace {

Pose random_pose(std::mt19937& rng, double fraction = 1.0) {
  Pose p;
  const auto& dofs = pose_dofs();
  for (int k = 0; k < kNumPoseParams; ++k) {
    const auto& d = dofs[static_cast<std::size_t>(k)];
    const double mid = 0.5 * (d.min_rad + d.max_rad), half = 0.5 * (d.max_rad - d.min_rad) * fraction;
    p[k] = std::uniform_real_distribution<double>(mid - half, mid + half)(rng);
  }
  return p;
}

Rigid3 random_head(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return Rigid3::from_rotation_vector(Vec3(n(rng), n(rng), n(rng)) * 0.5, Vec3(n(rng), n(rng), 1.6 + 0.1 * n(rng)));
}

Vec3 mirror(const Vec3& p) { return {p.x(), -p.y(), p.z()}; }

TEST(BodyModel, ThirtySevenDofsWithDocumentedCountsPerJoint) {
  const auto& dofs = pose_dofs();
  std::array<int, kNumJoints> count{};
  std::set<std::string_view> names;
  for (int k = 0; k < kNumPoseParams; ++k) {
    const auto& d = dofs[static_cast<std::size_t>(k)];
    ++count[static_cast<std::size_t>(d.joint)];
    names.insert(d.name);
    EXPECT_NEAR(d.axis.norm(), 1.0, 1e-15) << d.name;
    EXPECT_LT(d.min_rad, d.max_rad) << d.name;
    EXPECT_EQ(pose_index(d.name), k);
    EXPECT_EQ(mirror_dof(mirror_dof(k)), k);
  }
  EXPECT_EQ(names.size(), 37u);
  EXPECT_EQ(pose_index("no_such_dof"), -1);
  // neck 3, spine_upper 3, spine_lower 3, pelvis 2, shoulders 3, elbows 2,
  // wrists 2, hips 3, knees 1, ankles 2; the head (root) has none.
  const std::array<int, kNumJoints> expected = {0, 3, 3, 3, 2, 3, 2, 2, 3, 2, 2, 3, 1, 2, 3, 1, 2};
  EXPECT_EQ(count, expected);
}

TEST(BodyModel, NinetyOneGaussiansOnEveryJointWithGarmentsAndOpaqueDensity) {
  const BodyModel model;
  ASSERT_EQ(model.gaussians().size(), static_cast<std::size_t>(kNumGaussians));
  std::array<int, kNumJoints> per_joint{};
  for (const auto& g : model.gaussians()) {
    ++per_joint[static_cast<std::size_t>(g.joint)];
    EXPECT_GE(static_cast<int>(g.garment), 1);
    EXPECT_LT(static_cast<int>(g.garment), kNumGarments);
    // Central optical depth c σ √(2π) = 5: an isolated Gaussian is > 99 % opaque.
    EXPECT_NEAR(g.density_per_m * g.sigma_m * 2.50662827463100050242, kCentralOpticalDepth, 1e-12);
    EXPECT_GT(1.0 - std::exp(-g.density_per_m * g.sigma_m * 2.50662827463100050242), 0.99);
  }
  for (int j = 0; j < kNumJoints; ++j) EXPECT_GE(per_joint[static_cast<std::size_t>(j)], 2) << kJointNames[j];
}

TEST(BodyModel, BoneLengthsAndLabelOffsetsArePreservedUnderAnyPose) {
  const BodyModel model;
  std::mt19937 rng(7);
  for (int trial = 0; trial < 50; ++trial) {
    const Rigid3 head = random_head(rng);
    // 1.5 × the limit range: FK must keep lengths even outside the limits.
    const PosedBody body = model.forward(head, random_pose(rng, 1.5));
    for (int j = 1; j < kNumJoints; ++j) {
      const int p = kJointParent[static_cast<std::size_t>(j)];
      const double len = (body.world_from_joint[static_cast<std::size_t>(j)].translation -
                          body.world_from_joint[static_cast<std::size_t>(p)].translation)
                             .norm();
      EXPECT_NEAR(len, model.rest_offset(static_cast<Joint>(j)).norm(), 1e-12) << kJointNames[j];
    }
    for (int l = 0; l < kNumLabels; ++l) {
      const auto& joint = body.world_from_joint[static_cast<std::size_t>(kLabelJoint[static_cast<std::size_t>(l)])];
      EXPECT_NEAR((body.labels_in_world[static_cast<std::size_t>(l)] - joint.translation).norm(),
                  model.label_offset(static_cast<Label>(l)).norm(), 1e-12);
    }
    // Gaussians are rigid in their joint frames.
    for (std::size_t q = 0; q < model.gaussians().size(); ++q) {
      const auto& g = model.gaussians()[q];
      const auto& joint = body.world_from_joint[static_cast<std::size_t>(g.joint)];
      EXPECT_NEAR((body.gaussians[q].centre_in_world - joint.translation).norm(), g.centre_in_joint_m.norm(), 1e-12);
    }
    EXPECT_NEAR((body.world_from_joint[0].translation - head.translation).norm(), 0.0, 1e-15);
  }
}

TEST(BodyModel, JointLimitsClamp) {
  std::mt19937 rng(11);
  const auto& dofs = pose_dofs();
  for (int trial = 0; trial < 20; ++trial) {
    const Pose wild = random_pose(rng, 3.0);
    const Pose clamped = clamp_to_limits(wild);
    EXPECT_GT(limit_violation(wild), 0.0);
    EXPECT_EQ(limit_violation(clamped), 0.0);
    for (int k = 0; k < kNumPoseParams; ++k) {
      const auto& d = dofs[static_cast<std::size_t>(k)];
      EXPECT_GE(clamped[k], d.min_rad);
      EXPECT_LE(clamped[k], d.max_rad);
      if (wild[k] >= d.min_rad && wild[k] <= d.max_rad) EXPECT_EQ(clamped[k], wild[k]);
      else EXPECT_EQ(clamped[k], wild[k] < d.min_rad ? d.min_rad : d.max_rad);
    }
    const Pose inside = random_pose(rng, 0.9);
    EXPECT_EQ(clamp_to_limits(inside).theta_rad, inside.theta_rad);
  }
  // One parameter 0.1 rad over its maximum: violation 0.01 rad².
  Pose p;
  p[pose_index("right_knee_flex")] = dofs[static_cast<std::size_t>(pose_index("right_knee_flex"))].max_rad + 0.1;
  EXPECT_NEAR(limit_violation(p), 0.01, 1e-12);
}

TEST(BodyModel, TwistAboutABoneKeepsItsChildJointFixed) {
  const BodyModel model;
  std::mt19937 rng(3);
  struct Case {
    const char* dof;
    Joint child;
    Joint grandchild;  // or the joint itself for a label check
  };
  const std::array<Case, 6> cases = {{{"right_shoulder_twist", Joint::kRightElbow, Joint::kRightWrist},
                                      {"left_shoulder_twist", Joint::kLeftElbow, Joint::kLeftWrist},
                                      {"right_elbow_twist", Joint::kRightWrist, Joint::kRightWrist},
                                      {"left_elbow_twist", Joint::kLeftWrist, Joint::kLeftWrist},
                                      {"right_hip_twist", Joint::kRightKnee, Joint::kRightAnkle},
                                      {"left_hip_twist", Joint::kLeftKnee, Joint::kLeftAnkle}}};
  for (int trial = 0; trial < 10; ++trial) {
    const Rigid3 head = random_head(rng);
    Pose base = random_pose(rng);
    // Bend elbows and knees so that a twist of the upper bone moves the next one.
    base[pose_index("right_elbow_flex")] = base[pose_index("left_elbow_flex")] = 1.2;
    base[pose_index("right_knee_flex")] = base[pose_index("left_knee_flex")] = 1.2;
    const auto before = model.joint_poses(head, base);
    for (const Case& c : cases) {
      Pose p = base;
      p[pose_index(c.dof)] += 0.7;
      const auto after = model.joint_poses(head, p);
      const auto ci = static_cast<std::size_t>(c.child), gi = static_cast<std::size_t>(c.grandchild);
      EXPECT_NEAR((after[ci].translation - before[ci].translation).norm(), 0.0, 1e-12) << c.dof;
      if (c.grandchild != c.child)
        EXPECT_GT((after[gi].translation - before[gi].translation).norm(), 0.05) << c.dof;
      else  // the frame at the child still turns (the hand rotates)
        EXPECT_GT(rotation_distance_rad(after[ci], before[ci]), 0.69) << c.dof;
    }
  }
}

TEST(BodyModel, EveryTwistLeavesItsOwnJointFixed) {
  const BodyModel model;
  std::mt19937 rng(5);
  const Rigid3 head = random_head(rng);
  const Pose base = random_pose(rng);
  const auto before = model.joint_poses(head, base);
  for (int k = 0; k < kNumPoseParams; ++k) {
    Pose p = base;
    p[k] += 0.3;
    const auto after = model.joint_poses(head, p);
    const auto j = static_cast<std::size_t>(pose_dofs()[static_cast<std::size_t>(k)].joint);
    EXPECT_NEAR((after[j].translation - before[j].translation).norm(), 0.0, 1e-12);
    EXPECT_NEAR(rotation_distance_rad(after[j], before[j]), 0.3, 1e-9);
  }
}

TEST(BodyModel, EighteenLabelsHandsAndFeetBeyondTheirJoints) {
  const BodyModel model;
  const PosedBody rest = model.forward(Rigid3::identity(), Pose());
  ASSERT_EQ(rest.labels_in_world.size(), static_cast<std::size_t>(kNumLabels));
  const double h = model.shape().height_m;
  for (Label l : {Label::kRightHand, Label::kLeftHand}) {
    const Vec3 wrist = rest.world_from_joint[static_cast<std::size_t>(kLabelJoint[static_cast<std::size_t>(l)])].translation;
    const Vec3 hand = rest.labels_in_world[static_cast<std::size_t>(l)];
    EXPECT_NEAR(wrist.z() - hand.z(), 0.06 * h, 1e-12);  // below the wrist, arms hanging
  }
  for (Label l : {Label::kRightFoot, Label::kLeftFoot}) {
    const Vec3 ankle = rest.world_from_joint[static_cast<std::size_t>(kLabelJoint[static_cast<std::size_t>(l)])].translation;
    const Vec3 toe = rest.labels_in_world[static_cast<std::size_t>(l)];
    EXPECT_NEAR(toe.x() - ankle.x(), 0.11 * h, 1e-12);  // forward of the ankle
  }
  // Floor: the toes end about 0.925 H − 0.039 H − 0.03 H below the head centre.
  EXPECT_NEAR(rest.labels_in_world[static_cast<std::size_t>(Label::kLeftFoot)].z(), -(0.925 - 0.009) * h, 1e-9);
  // Head label = head centre; plausible proportions: shoulders ~35 cm apart at 1.75 m.
  EXPECT_NEAR(rest.labels_in_world[0].norm(), 0.0, 1e-15);
  const double shoulders = (rest.labels_in_world[2] - rest.labels_in_world[6]).norm();
  EXPECT_NEAR(shoulders, 0.21 * h, 1e-12);
}

TEST(BodyModel, RestPoseIsLeftRightSymmetric) {
  const BodyModel model;
  const PosedBody rest = model.forward(Rigid3::identity(), Pose());
  for (int j = 0; j < kNumJoints; ++j)
    EXPECT_NEAR((mirror(rest.world_from_joint[static_cast<std::size_t>(j)].translation) -
                 rest.world_from_joint[static_cast<std::size_t>(kJointFlip[static_cast<std::size_t>(j)])].translation)
                    .norm(),
                0.0, 1e-15)
        << kJointNames[j];
  for (int l = 0; l < kNumLabels; ++l)
    EXPECT_NEAR((mirror(rest.labels_in_world[static_cast<std::size_t>(l)]) -
                 rest.labels_in_world[static_cast<std::size_t>(kLabelFlip[static_cast<std::size_t>(l)])])
                    .norm(),
                0.0, 1e-15)
        << kLabelNames[l];
  // Right-side joints are on the subject's right (y < 0 in the body frame).
  EXPECT_LT(rest.world_from_joint[static_cast<std::size_t>(Joint::kRightShoulder)].translation.y(), -0.1);
  const auto flip = model.gaussian_mirror();
  for (std::size_t q = 0; q < flip.size(); ++q) {
    ASSERT_GE(flip[q], 0) << q;
    EXPECT_EQ(flip[static_cast<std::size_t>(flip[q])], static_cast<int>(q));
    const auto& a = rest.gaussians[q];
    const auto& b = rest.gaussians[static_cast<std::size_t>(flip[q])];
    EXPECT_NEAR((mirror(a.centre_in_world) - b.centre_in_world).norm(), 0.0, 1e-15);
    EXPECT_EQ(a.garment, b.garment);
  }
}

TEST(BodyModel, MirroredPoseGivesTheMirrorImage) {
  const BodyModel model;
  const auto flip = model.gaussian_mirror();
  std::mt19937 rng(13);
  for (int trial = 0; trial < 20; ++trial) {
    const Pose p = random_pose(rng);
    const Pose m = mirror_pose(p);
    EXPECT_EQ(mirror_pose(m).theta_rad, p.theta_rad);
    EXPECT_EQ(limit_violation(m), 0.0);  // limits are mirror-symmetric
    const PosedBody a = model.forward(Rigid3::identity(), p);
    const PosedBody b = model.forward(Rigid3::identity(), m);
    for (int l = 0; l < kNumLabels; ++l)
      EXPECT_NEAR((mirror(a.labels_in_world[static_cast<std::size_t>(l)]) -
                   b.labels_in_world[static_cast<std::size_t>(kLabelFlip[static_cast<std::size_t>(l)])])
                      .norm(),
                  0.0, 1e-12);
    for (std::size_t q = 0; q < flip.size(); ++q)
      EXPECT_NEAR((mirror(a.gaussians[q].centre_in_world) -
                   b.gaussians[static_cast<std::size_t>(flip[q])].centre_in_world)
                      .norm(),
                  0.0, 1e-12);
  }
}

TEST(BodyModel, PositiveFlexionMovesLimbsTheDocumentedWay) {
  const BodyModel model;
  const PosedBody rest = model.forward(Rigid3::identity(), Pose());
  auto at = [&](const char* dof, double v, Label l) {
    Pose p;
    p[pose_index(dof)] = v;
    return model.forward(Rigid3::identity(), p).labels_in_world[static_cast<std::size_t>(l)];
  };
  auto rest_at = [&](Label l) { return rest.labels_in_world[static_cast<std::size_t>(l)]; };
  EXPECT_GT(at("right_shoulder_flex", 1.5, Label::kRightWrist).x(), rest_at(Label::kRightWrist).x() + 0.2);
  EXPECT_LT(at("right_shoulder_abduct", 1.5, Label::kRightWrist).y(), rest_at(Label::kRightWrist).y() - 0.2);
  EXPECT_GT(at("left_shoulder_abduct", 1.5, Label::kLeftWrist).y(), rest_at(Label::kLeftWrist).y() + 0.2);
  EXPECT_GT(at("right_elbow_flex", 1.5, Label::kRightWrist).x(), rest_at(Label::kRightWrist).x() + 0.2);
  EXPECT_GT(at("right_hip_flex", 1.5, Label::kRightKnee).x(), rest_at(Label::kRightKnee).x() + 0.3);
  EXPECT_LT(at("right_knee_flex", 1.5, Label::kRightAnkle).x(), rest_at(Label::kRightAnkle).x() - 0.3);
  EXPECT_GT(at("right_ankle_flex", 0.4, Label::kRightFoot).z(), rest_at(Label::kRightFoot).z() + 0.05);
  EXPECT_GT(at("spine_lower_flex", 0.8, Label::kLeftAnkle).x(), rest_at(Label::kLeftAnkle).x() + 0.3);
}

TEST(BodyModel, SubjectScalingOfHeightBonesAndGirth) {
  const BodyModel base;
  BodyShape tall;
  tall.height_m = 2.0 * base.shape().height_m;
  const BodyModel big(tall);
  std::mt19937 rng(17);
  const Pose p = random_pose(rng);
  const PosedBody a = base.forward(Rigid3::identity(), p), b = big.forward(Rigid3::identity(), p);
  for (int l = 0; l < kNumLabels; ++l)
    EXPECT_NEAR((2.0 * a.labels_in_world[static_cast<std::size_t>(l)] - b.labels_in_world[static_cast<std::size_t>(l)]).norm(),
                0.0, 1e-12);
  for (std::size_t q = 0; q < a.gaussians.size(); ++q) EXPECT_NEAR(b.gaussians[q].sigma_m, 2.0 * a.gaussians[q].sigma_m, 1e-15);

  BodyShape long_forearm;
  long_forearm.bone_scale[static_cast<std::size_t>(Joint::kRightWrist)] = 1.2;
  long_forearm.girth_scale[static_cast<std::size_t>(Joint::kRightElbow)] = 0.8;
  const BodyModel m(long_forearm);
  EXPECT_NEAR(m.rest_offset(Joint::kRightWrist).norm(), 1.2 * base.rest_offset(Joint::kRightWrist).norm(), 1e-15);
  EXPECT_NEAR(m.rest_offset(Joint::kLeftWrist).norm(), base.rest_offset(Joint::kLeftWrist).norm(), 1e-15);
  for (std::size_t q = 0; q < m.gaussians().size(); ++q) {
    const auto& g = m.gaussians()[q];
    const auto& g0 = base.gaussians()[q];
    if (g.joint == Joint::kRightElbow) {
      EXPECT_NEAR(g.sigma_m, 0.8 * g0.sigma_m, 1e-15);
      EXPECT_NEAR(g.centre_in_joint_m.z(), 1.2 * g0.centre_in_joint_m.z(), 1e-15);  // stretch with the forearm
    } else {
      EXPECT_EQ(g.sigma_m, g0.sigma_m);
    }
  }
}

TEST(BodyModel, DefaultRigLooksDownAtTheBody) {
  const Rigid3 head_from_rig = default_head_from_rig();
  EXPECT_NEAR(head_from_rig.translation.x(), 0.12, 1e-15);
  for (bool left : {true, false}) {
    const Rigid3 rig_from_cam = default_rig_from_camera(left, 0.35);
    const Mat3 r = rig_from_cam.rotation_matrix();
    EXPECT_NEAR((r.transpose() * r - Mat3::Identity()).norm(), 0.0, 1e-12);
    EXPECT_NEAR(r.determinant(), 1.0, 1e-12);
    EXPECT_NEAR(rig_from_cam.translation.y(), left ? 0.175 : -0.175, 1e-15);
    // Every label of the rest pose lies in front of the camera (z > 0) and
    // within 90° of the optical axis: a 180° fisheye sees the whole body.
    const BodyModel model;
    const PosedBody body = model.forward(Rigid3::identity(), Pose());
    const Rigid3 cam_from_head = (head_from_rig * rig_from_cam).inverse();
    for (int l = 1; l < kNumLabels; ++l) {
      const Vec3 p = cam_from_head * body.labels_in_world[static_cast<std::size_t>(l)];
      EXPECT_GT(p.z(), 0.0) << kLabelNames[l];
    }
    // The feet are below the image centre ("image down" = +y).
    const Vec3 foot = cam_from_head * body.labels_in_world[static_cast<std::size_t>(Label::kLeftFoot)];
    EXPECT_GT(foot.y(), 0.0);
  }
}

TEST(BodyModel, WithGaussiansKeepsTheSkeletonAndChecksTheSet) {
  const BodyModel model;
  const Pose pose = clamp_to_limits(Pose{});
  // Its own set: the same posed body.
  const BodyModel same = model.with_gaussians(model.gaussians());
  const PosedBody a = model.forward(Rigid3::identity(), pose), b = same.forward(Rigid3::identity(), pose);
  ASSERT_EQ(b.gaussians.size(), a.gaussians.size());
  for (std::size_t i = 0; i < a.gaussians.size(); ++i) EXPECT_EQ(a.gaussians[i].centre_in_world, b.gaussians[i].centre_in_world);
  // One Gaussian on the left hand: posed with the hand, labels unchanged.
  std::vector<BodyGaussian> one = {model.gaussians().back()};
  const PosedBody c = model.with_gaussians(one).forward(Rigid3::identity(), pose);
  ASSERT_EQ(c.gaussians.size(), 1u);
  EXPECT_EQ(c.gaussians[0].centre_in_world, a.gaussians.back().centre_in_world);
  EXPECT_EQ(c.labels_in_world, a.labels_in_world);
  // Bad sets.
  EXPECT_THROW(model.with_gaussians({}), InputError);
  for (const double bad : {0.0, -0.01, std::nan("")}) {
    std::vector<BodyGaussian> s = {model.gaussians().front()};
    s[0].sigma_m = bad;
    EXPECT_THROW(model.with_gaussians(s), InputError) << bad;
    s = {model.gaussians().front()};
    s[0].density_per_m = bad;
    EXPECT_THROW(model.with_gaussians(s), InputError) << bad;
  }
  std::vector<BodyGaussian> s = {model.gaussians().front()};
  s[0].joint = static_cast<Joint>(kNumJoints);
  EXPECT_THROW(model.with_gaussians(s), InputError);
}

}  // namespace
}  // namespace egocap::tracker
