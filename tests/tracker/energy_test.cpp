// The tracker's energy: the colour dissimilarity, the detection term's gradient
// (cheap: the colour term weighed 0), bad input. The gradient checks of the colour
// term and the solves over rendered views are energy_e2e_test.cpp's (seconds each,
// minutes under the sanitizer build, so they run in the e2e tier).
#include "tracker/energy.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "core/error.h"
#include "tests/tracker/scenes.h"
#include "tracker/colour.h"
#include "tracker/render.h"
#include "tracker/tracker.h"

namespace egocap::tracker {
namespace {

TEST(ColourDissimilarity, TwoSidedAndSmooth) {
  EXPECT_DOUBLE_EQ(smooth_step(0.0), -1.0);
  EXPECT_DOUBLE_EQ(smooth_step(1.0), 1.0);
  EXPECT_NEAR(smooth_step(0.5), 1.0 - 0.0625 * 6.0, 1e-15);
  // φ' = 0 at both ends (central differences).
  // φ'(x) = 40 x (1 − x)³: zero at both ends; a forward difference of step h is 20 h off.
  EXPECT_NEAR((smooth_step(1e-6) - smooth_step(0.0)) / 1e-6, 0.0, 1e-4);
  EXPECT_NEAR((smooth_step(1.0) - smooth_step(1.0 - 1e-6)) / 1e-6, 0.0, 1e-4);
  EXPECT_NEAR((smooth_step(0.3 + 1e-7) - smooth_step(0.3 - 1e-7)) / 2e-7, 40 * 0.3 * 0.7 * 0.7 * 0.7, 1e-6);

  const Hsv red = rgb_to_hsv(Vec3(0.8, 0.1, 0.1)), cyan = rgb_to_hsv(Vec3(0.1, 0.8, 0.8));
  EXPECT_NEAR(red.h, 0.0, 1e-12);
  EXPECT_NEAR(cyan.h, 0.5, 1e-12);
  EXPECT_DOUBLE_EQ(colour_dissimilarity(red, red), -1.0);
  EXPECT_DOUBLE_EQ(colour_dissimilarity(red, cyan), 1.0);  // opposite hues
  // Saturated colours: hue decides, a darker shade of the same hue stays similar.
  EXPECT_LT(colour_dissimilarity(red, rgb_to_hsv(Vec3(0.4, 0.05, 0.05))), -0.5);
  // Dark model colour: value decides, hue does not.
  const Hsv dark = rgb_to_hsv(Vec3(0.10, 0.10, 0.10));
  EXPECT_LT(colour_dissimilarity(dark, rgb_to_hsv(Vec3(0.12, 0.10, 0.10))), -0.8);
  EXPECT_GT(colour_dissimilarity(dark, rgb_to_hsv(Vec3(0.9, 0.9, 0.9))), 0.9);
  // Hues 97° apart (the default shirt against the green screen) are dissimilar.
  EXPECT_DOUBLE_EQ(colour_dissimilarity(rgb_to_hsv(Vec3(0.20, 0.35, 0.75)), rgb_to_hsv(Vec3(0.15, 0.65, 0.20))), 1.0);
  // Green screen against skin, shirt, trousers of the default look: dissimilar.
  const Appearance look;
  const Hsv green = rgb_to_hsv(Vec3(0.15, 0.65, 0.20));
  for (int g = 1; g < kNumGarments; ++g)
    EXPECT_GT(colour_dissimilarity(rgb_to_hsv(look.colour_rgb[static_cast<std::size_t>(g)]), green), 0.3)
        << kGarmentNames[static_cast<std::size_t>(g)];
}


TEST(PoseEnergy, RejectsBadInput) {
  const BodyModel body;
  auto views = render_views(body, Pose{});
  EnergyOptions eo;
  eo.resolution = 8;
  EXPECT_THROW(PoseEnergy(body, views, eo), InputError);
  eo.resolution = 64;
  PoseEnergy energy(body, views, eo);
  Pose bad;
  bad[5] = std::nan("");
  try {
    energy.evaluate(bad);
    FAIL() << "a NaN pose was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("spine_upper_twist"), std::string::npos) << e.what();
  }
  auto no_image = views;
  no_image[1].image_bgr8.release();
  EXPECT_THROW(PoseEnergy(body, no_image, eo), InputError);
  auto wrong_size = views;
  cv::resize(views[0].image_bgr8, wrong_size[0].image_bgr8, cv::Size(100, 80));
  EXPECT_THROW(PoseEnergy(body, wrong_size, eo), InputError);
  EXPECT_THROW(PoseEnergy(body, std::vector<TrackerView>{}, eo), InputError);
}

TEST(PoseEnergyGradient, DetectionTermMatchesCentralDifferences) {
  const BodyModel body;
  const auto views = render_views(body, walking_pose());
  EnergyOptions eo = difference_check_options();
  eo.colour_weight = 0.0;  // the detection term alone
  PoseEnergy energy(body, views, eo);
  energy.set_detections(perfect_detections(body, walking_pose(), views));
  std::mt19937 rng(5);
  expect_gradient_matches(energy, random_pose_near(walking_pose(), 0.15, rng), "detections alone");
  // At the detected pose every label lies on its ray: E = −λ (1 − e^{−depth}).
  EXPECT_NEAR(energy.evaluate(walking_pose()).detection, -eo.lambda_detection * -std::expm1(-kDetectionDepth), 1e-6);
}


TEST(PoseEnergy, RejectsBadDetections) {
  const BodyModel body;
  const auto views = render_views(body, Pose{});
  EnergyOptions eo;
  eo.resolution = 32;
  PoseEnergy energy(body, views, eo);
  EXPECT_THROW(energy.set_detections({{}}), InputError);  // one list for two views
  EXPECT_THROW(energy.set_detections({{{Label::kNeck, Vec2(100, 100), 1.5}}, {}}), InputError);
  EXPECT_THROW(energy.set_detections({{{Label::kNeck, Vec2(std::nan(""), 100), 1.0}}, {}}), InputError);
}


TEST(SolvePose, RejectsBadOptions) {
  TrackerOptions o;
  o.iterations = 0;
  EXPECT_THROW(o.validate(), InputError);
  o = TrackerOptions();
  o.energy.colour_term = ColourTerm::kComposite;  // without a backdrop colour
  EXPECT_THROW(o.validate(), InputError);
  o = TrackerOptions();
  o.final_step_rad = 2 * o.step_rad;
  EXPECT_THROW(o.validate(), InputError);
  o = TrackerOptions();
  o.energy.resolution = 8;
  try {
    o.validate("track-body");
    ADD_FAILURE() << "resolution 8 accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("track-body: resolution must be in [16, 1024], got 8"), std::string::npos)
        << e.what();
  }
}

TEST(SolvePose, AFrameResultReportsItself) {
  FrameResult r;
  r.iterations = 42;
  r.converged = true;
  r.energy.colour = 0.5;
  r.energy.pose = 0.25;
  r.pose.theta_rad[3] = 0.125;
  r.labels_in_head.fill(Vec3(1, 2, 3));
  const nlohmann::json j = r.to_json();
  EXPECT_EQ(j.at("iterations"), 42);
  EXPECT_EQ(j.at("converged"), true);
  EXPECT_DOUBLE_EQ(j.at("energy").at("total").get<double>(), 0.75);
  EXPECT_DOUBLE_EQ(j.at("theta_rad").at(3).get<double>(), 0.125);
  ASSERT_EQ(j.at("labels_in_head_m").size(), static_cast<std::size_t>(kNumLabels));
  EXPECT_DOUBLE_EQ(j.at("labels_in_head_m").at(17).at(2).get<double>(), 3.0);
  EXPECT_NE(r.brief().find("42 iterations (converged), E 0.75000"), std::string::npos) << r.brief();
}


}  // namespace
}  // namespace egocap::tracker
