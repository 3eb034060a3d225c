// The girth fit (annotate/girth_fit.h) against silhouettes of known build.
// e2e tier: each fit renders and scores full 1280x1024 views (6 s in all,
// 64 s under ASan+UBSan, the slowest suite of the sanitizer stage).
#include <gtest/gtest.h>

#include <cstdio>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "annotate/girth_fit.h"
#include "annotate/occlusion.h"
#include "core/error.h"
#include "tracker/body_model.h"
#include "tracker/render.h"
#include "test_lens.h"

namespace egocap::annotate {
namespace {

// One view of the default body in a walking-like pose from the rig's left
// camera; its matte is the alpha of the occlusion body at `true_girth`,
// rendered by the tracker's renderer (every Gaussian, the head included).
SilhouetteView view_at(const JointGirths& true_girths, double arm_swing_rad) {
  const tracker::BodyModel model;
  tracker::Pose pose{};
  pose[tracker::pose_index("right_shoulder_flex")] = arm_swing_rad;
  pose[tracker::pose_index("left_shoulder_flex")] = -arm_swing_rad;
  pose[tracker::pose_index("right_elbow_flex")] = 0.4;
  pose[tracker::pose_index("right_hip_flex")] = -0.3;
  pose[tracker::pose_index("left_hip_flex")] = 0.3;
  pose = tracker::clamp_to_limits(pose);
  const Rigid3 world_from_head(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Vec3::UnitY())), Vec3(0, 0, 1.6));
  const tracker::PosedBody posed = model.forward(world_from_head, pose);
  SilhouetteView v;
  v.camera = test::annotate_test_lens();
  v.cam_from_world =
      (world_from_head * tracker::default_head_from_rig() * tracker::default_rig_from_camera(true)).inverse();
  v.labels_in_world = posed.labels_in_world;
  const OcclusionBody truth(model, v.labels_in_world, true_girths);
  std::vector<tracker::PosedGaussian> gs;
  for (const auto& g : truth.gaussians()) {
    tracker::PosedGaussian p;
    p.centre_in_world = g.centre_in_world;
    p.sigma_m = g.sigma_m;
    p.density_per_m = g.density_per_m;
    p.colour_rgb = Vec3(0.5, 0.5, 0.5);
    p.garment = tracker::Garment::kShirt;
    p.joint = g.joint;
    gs.push_back(p);
  }
  v.alpha = tracker::render(gs, v.camera, v.cam_from_world).alpha.clone();
  return v;
}

SilhouetteView view_at(double true_girth, double arm_swing_rad) {
  return view_at(uniform_girth(true_girth), arm_swing_rad);
}

TEST(GirthFit, RecoversTheBuildOfASilhouette) {
  const tracker::BodyModel model;
  for (const double truth : {0.92, 1.0, 1.12}) {
    const std::vector<SilhouetteView> views = {view_at(truth, 0.4), view_at(truth, -0.5)};
    const GirthFitResult fit = fit_girth_scale(model, views);
    // Model and matte come from the same body here, so the overlap peaks at
    // the true scale; what limits the fit is the pixel grid (every 6th pixel)
    // and the golden-section tolerance (0.002).
    EXPECT_NEAR(fit.girth_scale, truth, 0.01) << "true girth " << truth;
    EXPECT_GT(fit.soft_iou, 0.97);
    EXPECT_EQ(fit.views, 2);
    EXPECT_GT(fit.pixels, 1000);
    const nlohmann::json j = fit.to_json();
    EXPECT_DOUBLE_EQ(j.at("girth_scale").get<double>(), fit.girth_scale);
    EXPECT_EQ(j.at("verdict"), "accepted");
    EXPECT_EQ(j.at("joint_girths").size(), fit.joint_girths.size());
    EXPECT_NE(fit.brief().find(fmt::format("girth {:.3f}", fit.girth_scale)), std::string::npos) << fit.brief();
  }
}

// The chest decides whether the neck label is hidden (occlusion.h), and a
// subject's segments need not follow one build (synth varies each by ±4 %):
// after the one-scale fit segments seen well enough get their own girth
// (every one here; the upper body's by default).
TEST(GirthFit, FitsEverySegmentOfItsOwn) {
  const tracker::BodyModel model;
  // Each segment 1.06 ± up to 4 % (left = right), the chest 1.00.
  const std::vector<double> offsets = {0.0, 0.03, -0.035, 0.02, -0.03, 0.04, -0.02, 0.035, -0.04, 0.01};
  JointGirths truth = uniform_girth(1.06);
  const auto& groups = segment_groups();
  ASSERT_EQ(groups.size(), offsets.size());
  for (size_t s = 0; s < groups.size(); ++s)
    for (const int j : groups[s].joints) truth[j] = 1.06 * (1 + offsets[s]);
  truth[static_cast<int>(Joint::kSpineUpper)] = 1.00;
  const std::vector<SilhouetteView> views = {view_at(truth, 0.4), view_at(truth, -0.5)};
  GirthFitOptions every;
  every.segments = GirthSegments::kEvery;
  const GirthFitResult fit = fit_girth_scale(model, views, every);
  std::printf("%s (%d sweeps)\n", fit.brief().c_str(), fit.segment_sweeps);
  for (size_t s = 0; s < groups.size(); ++s) {
    const int j = groups[s].joints.front();
    std::printf("  %-10s true %.4f fitted %.4f\n", groups[s].name.c_str(), truth[j], fit.joint_girths[j]);
  }
  EXPECT_EQ(fit.verdict, GirthFitVerdict::kAccepted) << fit.reason;
  // Measured: every fitted segment within 0.006 of its truth (pelvis 1.0445 for
  // 1.0388, waist 1.0979 for 1.1024, the torso's three overlapping in every
  // view), the chest 1.0007, in 4 sweeps. The neck hides under the head's
  // excluded rays (too few pixels) and stays at the one-scale fit.
  ASSERT_EQ(fit.segments_held.size(), 1u);
  EXPECT_NE(fit.segments_held[0].find("neck: seen in too few pixels"), std::string::npos) << fit.segments_held[0];
  EXPECT_EQ(fit.joint_girths[static_cast<int>(Joint::kNeck)], fit.girth_scale);
  for (size_t s = 0; s < groups.size(); ++s) {
    if (groups[s].name == "neck") continue;
    for (const int j : groups[s].joints)
      EXPECT_NEAR(fit.joint_girths[j], truth[j], 0.01) << groups[s].name;  // margin ~1.7x
  }
  EXPECT_NEAR(fit.joint_girths[static_cast<int>(Joint::kSpineUpper)], 1.00, 0.003);
  EXPECT_GE(fit.segment_sweeps, 2);
  EXPECT_LE(fit.segment_sweeps, GirthFitOptions().segment_passes);
  EXPECT_EQ(fit.to_json().at("segments_held").size(), 1u);
  const std::string segments = fit.segments_brief();
  EXPECT_NE(segments.find(fmt::format("upper arms {:.3f}", fit.joint_girths[static_cast<int>(Joint::kLeftShoulder)])),
            std::string::npos)
      << segments;
  EXPECT_NE(segments.find("; held: neck: seen in too few pixels"), std::string::npos) << segments;
  // The default: the upper body's own (chest, upper arms, forearms, hands),
  // the rest at the one-scale fit.
  const GirthFitResult upper = fit_girth_scale(model, views);
  EXPECT_EQ(upper.segments_refined, 4);
  for (size_t s = 0; s < groups.size(); ++s)
    for (const int j : groups[s].joints) {
      if (s < 4) {
        EXPECT_NEAR(upper.joint_girths[j], truth[j], 0.015) << groups[s].name;
      } else {
        EXPECT_EQ(upper.joint_girths[j], upper.girth_scale) << groups[s].name;
      }
    }
  EXPECT_EQ(upper.segments_brief().find("neck"), std::string::npos) << upper.segments_brief();
  GirthFitOptions chest_only;
  chest_only.segments = GirthSegments::kChest;
  const GirthFitResult chest = fit_girth_scale(model, views, chest_only);
  EXPECT_NEAR(chest.joint_girths[static_cast<int>(Joint::kRightElbow)], chest.girth_scale, 1e-12);
  GirthFitOptions one;
  one.segment_refine_range = 0;
  const GirthFitResult single = fit_girth_scale(model, views, one);
  EXPECT_EQ(single.joint_girths[static_cast<int>(Joint::kSpineUpper)], single.girth_scale);
}

TEST(GirthFit, IgnoresKeyedBackdropAwayFromTheBody) {
  // A studio backdrop above the green screen keys as foreground (the synth
  // studio's grey band at the top of the circle): outside the body's reach it
  // must not move the fit.
  const tracker::BodyModel model;
  std::vector<SilhouetteView> views = {view_at(1.05, 0.4)};
  const GirthFitResult clean = fit_girth_scale(model, views);
  cv::Mat& a = views[0].alpha;
  // A disc of "foreground" inside the image circle (380 px from its centre)
  // where the body's matte is empty.
  bool placed = false;
  for (int k = 0; k < 16 && !placed; ++k) {
    const cv::Point c(static_cast<int>(639.5 + 380 * std::cos(k * kPi / 8)),
                      static_cast<int>(514.7 + 380 * std::sin(k * kPi / 8)));
    cv::Mat disc = cv::Mat::zeros(a.size(), CV_8U);
    cv::circle(disc, c, 70, cv::Scalar(255), cv::FILLED);
    double max_alpha = 0;
    cv::minMaxLoc(a, nullptr, &max_alpha, nullptr, nullptr, disc);
    if (max_alpha > 1e-3) continue;
    a.setTo(cv::Scalar(1.0), disc);
    placed = true;
  }
  ASSERT_TRUE(placed) << "no empty spot for the backdrop disc";
  const GirthFitResult dirty = fit_girth_scale(model, views);
  EXPECT_NEAR(dirty.girth_scale, clean.girth_scale, 0.005);
  EXPECT_NEAR(clean.girth_scale, 1.05, 0.01);
}

TEST(GirthFit, BadInputsAreInputErrors) {
  const tracker::BodyModel model;
  EXPECT_THROW(fit_girth_scale(model, {}), InputError);
  SilhouetteView v = view_at(1.0, 0.0);
  v.alpha = cv::Mat(10, 10, CV_32F, cv::Scalar(0));
  EXPECT_THROW(fit_girth_scale(model, std::vector<SilhouetteView>{v}), InputError);
  EXPECT_THROW(OcclusionBody(model, v.labels_in_world, 0.0), InputError);
  // Options out of range: the message names the field (the estimator convention).
  GirthFitOptions o;
  o.max_scale = 0.5;  // below min_scale
  try {
    fit_girth_scale(model, std::vector<SilhouetteView>{view_at(1.0, 0.0)}, o);
    ADD_FAILURE() << "max_scale below min_scale accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("girth fit: max_scale must be > min_scale (0.75), got 0.5"), std::string::npos)
        << e.what();
  }
  o = GirthFitOptions();
  o.stride_px = 0;
  EXPECT_THROW(o.validate(), InputError);
}

}  // namespace
}  // namespace egocap::annotate

namespace egocap::annotate {
namespace {

// Frames that show no wearer: a plain grey frame keys to a uniform partial
// alpha, which the widest body overlaps best, so the search runs to the top of
// its range. The chest's search (± 12 % about the one-scale fit) then ran a
// second time centred on its own first result and ended at 1.35 x 1.12² = 1.69,
// outside every stated range (issue 15 item 15).
std::vector<SilhouetteView> grey_views(float alpha) {
  std::vector<SilhouetteView> views = {view_at(1.0, 0.4), view_at(1.0, -0.5)};
  for (auto& v : views) v.alpha.setTo(cv::Scalar(alpha));
  return views;
}

TEST(GirthFit, EveryFactorStaysInItsRange) {
  const tracker::BodyModel model;
  const GirthFitOptions o;
  const GirthFitResult fit = fit_girth_scale(model, grey_views(0.45f), o);
  for (int j = 0; j < kNumJoints; ++j) {
    EXPECT_GE(fit.joint_girths[j], o.min_scale) << joint_name(static_cast<Joint>(j));
    EXPECT_LE(fit.joint_girths[j], o.max_scale) << joint_name(static_cast<Joint>(j));
  }
}

TEST(GirthFit, AFitAtABoundOrThatMissesTheBodyIsNotEvidence) {
  const tracker::BodyModel model;
  // Grey frames: the girth ends at the top of its range (within the 0.002 tolerance).
  const GirthFitResult grey = fit_girth_scale(model, grey_views(0.45f));
  EXPECT_GT(grey.girth_scale, 1.35 - 0.002);
  EXPECT_EQ(grey.verdict, GirthFitVerdict::kNotEvidence);
  EXPECT_NE(grey.reason.find("girth 1.349 at the top of its range [0.750, 1.350]"), std::string::npos) << grey.reason;
  // An empty matte (nothing keyed where the mocap puts the body): no overlap at all.
  const GirthFitResult empty = fit_girth_scale(model, grey_views(0.0f));
  EXPECT_EQ(empty.verdict, GirthFitVerdict::kMismatch);
  EXPECT_EQ(empty.soft_iou, 0.0);
  EXPECT_NE(empty.reason.find("barely overlap"), std::string::npos) << empty.reason;
  // The body's own silhouette: accepted (soft IoU 0.97+, RecoversTheBuildOfASilhouette).
  const std::vector<SilhouetteView> good = {view_at(1.04, 0.4), view_at(1.04, -0.5)};
  const GirthFitResult fit = fit_girth_scale(model, good);
  EXPECT_EQ(fit.verdict, GirthFitVerdict::kAccepted) << fit.reason;
  EXPECT_TRUE(fit.reason.empty());
  std::printf("soft IoU: grey %.3f (girth %.3f), empty %.3f, own silhouette %.4f (girth %.3f)\n", grey.soft_iou,
              grey.girth_scale, empty.soft_iou, fit.soft_iou, fit.girth_scale);
  // A poor overlap without a bound is not evidence either: the same fit against
  // a threshold above its soft IoU.
  GirthFitOptions strict;
  strict.min_soft_iou = 0.5 * (1 + fit.soft_iou);
  const GirthFitResult picky = fit_girth_scale(model, good, strict);
  EXPECT_EQ(picky.verdict, GirthFitVerdict::kNotEvidence);
  EXPECT_NE(picky.reason.find(fmt::format("soft IoU {:.3f} < {:.3g}", picky.soft_iou, strict.min_soft_iou)),
            std::string::npos)
      << picky.reason;
}

}  // namespace
}  // namespace egocap::annotate
