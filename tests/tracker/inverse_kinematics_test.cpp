#include "tracker/inverse_kinematics.h"

#include <random>

#include <gtest/gtest.h>

#include "core/error.h"

namespace egocap::tracker {
namespace {

Pose some_pose(std::mt19937& rng, double spread) {
  std::uniform_real_distribution<double> u(-spread, spread);
  Pose p;
  for (int k = 0; k < kNumPoseParams; ++k) p[k] = u(rng);
  p[pose_index("right_elbow_flex")] = 0.8;
  p[pose_index("left_knee_flex")] = 0.5;
  return clamp_to_limits(p);
}

TEST(LabelFit, RecoversTheLabelsOfAPoseAndTheHeadFrame) {
  std::mt19937 rng(3);
  BodyShape shape;
  shape.height_m = 1.68;
  const BodyModel body(shape);
  for (int trial = 0; trial < 5; ++trial) {
    const Pose truth = some_pose(rng, 0.35);
    const Rigid3 world_from_head = Rigid3::from_rotation_vector(Vec3(0.2, -0.1, 1.3 * trial), Vec3(1.0, 2.0 - trial, 1.6));
    const auto labels = body.forward(world_from_head, truth).labels_in_world;
    const LabelFitResult fit = fit_pose_to_labels(body, labels);
    const auto fitted = body.forward(fit.frame_from_head, fit.pose).labels_in_world;
    double worst = 0.0;
    for (int l = 0; l < kNumLabels; ++l) worst = std::max(worst, (fitted[static_cast<std::size_t>(l)] - labels[static_cast<std::size_t>(l)]).norm());
    std::printf("trial %d: rms %.2e m, worst label %.2e m, head %.2e m / %.3f deg\n", trial, fit.rms_m, worst,
                translation_distance_m(fit.frame_from_head, world_from_head),
                rad_to_deg(rotation_distance_rad(fit.frame_from_head, world_from_head)));
    EXPECT_LT(worst, 3e-3);  // the prior's pull on twists no label shows (measured 2.1 mm at worst)
    EXPECT_LT(translation_distance_m(fit.frame_from_head, world_from_head), 3e-3);
    // The head's orientation is not fixed by the labels (the header); with
    // the true head frame held, θ is: every label within 2 mm.
    LabelFitResult start;
    start.frame_from_head = world_from_head;
    LabelFitOptions held;
    held.fix_head = true;
    const LabelFitResult with_head = fit_pose_to_labels(body, labels, start, held);
    EXPECT_EQ(with_head.frame_from_head.translation, world_from_head.translation);
    EXPECT_LT(with_head.rms_m, 2e-3);
    const auto refit = body.forward(with_head.frame_from_head, with_head.pose).labels_in_world;
    for (int l = 0; l < kNumLabels; ++l)
      EXPECT_LT((refit[static_cast<std::size_t>(l)] - labels[static_cast<std::size_t>(l)]).norm(), 3e-3) << kLabelNames[static_cast<std::size_t>(l)];
  }
}

TEST(LabelFit, MissingLabelsAndBadInput) {
  const BodyModel body;
  std::mt19937 rng(4);
  const auto labels = body.forward(Rigid3::identity(), some_pose(rng, 0.2)).labels_in_world;
  auto partial = labels;
  partial[static_cast<std::size_t>(Label::kLeftFoot)] = Vec3::Constant(std::nan(""));
  partial[static_cast<std::size_t>(Label::kRightHand)] = Vec3::Constant(std::nan(""));
  const LabelFitResult fit = fit_pose_to_labels(body, partial);
  EXPECT_EQ(fit.labels_used, 16);
  EXPECT_LT(fit.rms_m, 2e-3);
  auto headless = labels;
  headless[0] = Vec3::Constant(std::nan(""));
  EXPECT_THROW(fit_pose_to_labels(body, headless), InputError);

  // The estimator convention: the result reports itself, bad options name their field.
  const nlohmann::json j = fit.to_json();
  EXPECT_EQ(j.at("labels_used"), 16);
  EXPECT_DOUBLE_EQ(j.at("rms_m").get<double>(), fit.rms_m);
  EXPECT_EQ(j.at("theta_rad").size(), static_cast<std::size_t>(kNumPoseParams));
  EXPECT_TRUE(j.at("frame_from_head").contains("rotation_wxyz"));
  EXPECT_NE(fit.brief().find("over 16 labels"), std::string::npos) << fit.brief();
  LabelFitOptions bad;
  bad.iterations = 0;
  try {
    fit_pose_to_labels(body, labels, std::nullopt, bad);
    ADD_FAILURE() << "iterations 0 accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("label fit options: iterations must be in [1, 100000], got 0"),
              std::string::npos)
        << e.what();
  }
  bad = LabelFitOptions();
  bad.prior_weight = -1;
  EXPECT_THROW(bad.validate("here"), InputError);
}

TEST(ShapeFromLabels, RecoversHeightAndBoneScales) {
  BodyShape truth;
  truth.height_m = 1.81;
  truth.bone_scale[static_cast<std::size_t>(Joint::kRightElbow)] = 1.06;
  truth.bone_scale[static_cast<std::size_t>(Joint::kLeftElbow)] = 1.06;
  truth.bone_scale[static_cast<std::size_t>(Joint::kRightKnee)] = 0.95;
  truth.bone_scale[static_cast<std::size_t>(Joint::kLeftKnee)] = 0.95;
  const BodyModel body(truth);
  std::mt19937 rng(9);
  std::vector<std::array<Vec3, kNumLabels>> frames;
  for (int i = 0; i < 5; ++i) frames.push_back(body.forward(Rigid3::identity(), some_pose(rng, 0.3)).labels_in_world);
  const BodyShape fitted = shape_from_labels(frames);
  const BodyModel fitted_body(fitted);
  // Bone lengths between labels agree (the torso joints no label shows keep proportions).
  const auto a = body.forward(Rigid3::identity(), Pose{}).labels_in_world;
  const auto b = fitted_body.forward(Rigid3::identity(), Pose{}).labels_in_world;
  for (const auto& [p, q] : kLabelBones) {
    if (p == 0 || (p == 1 && q != 1)) continue;  // head and torso diagonals
    const double la = (a[static_cast<std::size_t>(p)] - a[static_cast<std::size_t>(q)]).norm();
    const double lb = (b[static_cast<std::size_t>(p)] - b[static_cast<std::size_t>(q)]).norm();
    EXPECT_NEAR(lb, la, 0.005 * la) << kLabelNames[static_cast<std::size_t>(p)] << "-" << kLabelNames[static_cast<std::size_t>(q)];
  }
  EXPECT_THROW(shape_from_labels({}), InputError);
}

}  // namespace
}  // namespace egocap::tracker
