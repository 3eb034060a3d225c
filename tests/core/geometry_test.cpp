#include <random>

#include <gtest/gtest.h>

#include "core/geometry.h"
#include "core/skeleton.h"

namespace egocap {
namespace {

TEST(Rigid3, ComposeAndInverseReadRightToLeft) {
  const Rigid3 world_from_board = Rigid3::from_rotation_vector(Vec3(0.2, -0.1, 0.7), Vec3(1, 2, 3));
  const Rigid3 board_from_rig = Rigid3::from_rotation_vector(Vec3(-0.5, 0.3, 0.1), Vec3(-0.1, 0.05, 0.2));
  const Rigid3 world_from_rig = world_from_board * board_from_rig;
  const Vec3 x_in_rig(0.3, -0.2, 0.9);
  EXPECT_LT((world_from_rig * x_in_rig - world_from_board * (board_from_rig * x_in_rig)).norm(), 1e-12);
  const Rigid3 id = world_from_rig * world_from_rig.inverse();
  EXPECT_LT(rotation_distance_rad(id, Rigid3::identity()), 1e-12);
  EXPECT_LT(id.translation.norm(), 1e-12);
  EXPECT_LT((Rigid3::from_matrix(world_from_rig.matrix()).matrix() - world_from_rig.matrix()).norm(), 1e-12);
  EXPECT_LT((world_from_rig.rotation_vector() -
             Rigid3::from_rotation_vector(world_from_rig.rotation_vector(), Vec3::Zero()).rotation_vector())
                .norm(),
            1e-12);
}

TEST(Rigid3, InterpolateEndsAndMidpoint) {
  const Rigid3 a = Rigid3::from_rotation_vector(Vec3(0, 0, 0.2), Vec3(0, 0, 0));
  const Rigid3 b = Rigid3::from_rotation_vector(Vec3(0, 0, 0.6), Vec3(2, 0, 0));
  const Rigid3 mid = interpolate(a, b, 0.5);
  EXPECT_NEAR(mid.rotation_vector().z(), 0.4, 1e-12);
  EXPECT_NEAR(mid.translation.x(), 1.0, 1e-12);
  EXPECT_LT(rotation_distance_rad(interpolate(a, b, 0), a), 1e-12);
  EXPECT_LT(rotation_distance_rad(interpolate(a, b, 1), b), 1e-12);
}

TEST(LookAt, CameraLooksAtTargetWithImageUpUp) {
  const Vec3 eye(4, 0, 2), target(0, 0, 1);
  const Rigid3 cam_from_world = look_at(eye, target, Vec3::UnitZ());
  const Vec3 t = cam_from_world * target;
  EXPECT_NEAR(t.x(), 0, 1e-12);
  EXPECT_NEAR(t.y(), 0, 1e-12);
  EXPECT_GT(t.z(), 0);
  // A point above the target appears higher in the image (smaller y: y points down).
  EXPECT_LT((cam_from_world * (target + Vec3(0, 0, 0.5))).y(), 0);
  EXPECT_LT((cam_from_world * eye).norm(), 1e-12);
}

TEST(Skeleton, FlipMapsAreInvolutionsThatSwapSides) {
  for (int i = 0; i < kNumLabels; ++i) {
    EXPECT_EQ(kLabelFlip[kLabelFlip[i]], i);
    const std::string_view name = kLabelNames[i], flipped = kLabelNames[kLabelFlip[i]];
    if (name.starts_with("left_")) {
      EXPECT_EQ(std::string("right_") + std::string(name.substr(5)), flipped);
    }
    if (name.starts_with("right_")) {
      EXPECT_EQ(std::string("left_") + std::string(name.substr(6)), flipped);
    }
    if (!name.starts_with("left_") && !name.starts_with("right_")) {
      EXPECT_EQ(name, flipped);
    }
    EXPECT_EQ(label_from_name(name), static_cast<Label>(i));
    // A label's joint is the mirror of its mirror's joint.
    EXPECT_EQ(kJointFlip[kLabelJoint[i]], kLabelJoint[kLabelFlip[i]]);
  }
  for (int j = 0; j < kNumJoints; ++j) {
    EXPECT_EQ(kJointFlip[kJointFlip[j]], j);
    if (j > 0) {
      EXPECT_LT(kJointParent[j], j);  // parents come first: FK can run in order
    }
    EXPECT_EQ(kJointParent[kJointFlip[j]] < 0 ? -1 : kJointFlip[kJointParent[j]],
              kJointParent[kJointFlip[j]]);
  }
}

}  // namespace
}  // namespace egocap
