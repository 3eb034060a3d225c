// PCK and AUC (validate/keypoint_metrics.h) against a hand-computed example and
// against a numerical integral of the PCK curve.
#include "validate/keypoint_metrics.h"

#include <cmath>
#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/error.h"

namespace egocap::validate {
namespace {

using ::testing::HasSubstr;

// Seven keypoints, distances worked out by hand:
//   head 5 (3-4-5), right shoulder 0, left shoulder missing, right elbow 20
//   (exactly at the threshold: correct), left elbow 25, neck 10 (no group),
//   right hip 10 (6-8-10).
PckTable hand_example() {
  PckAccumulator acc(20, 20);
  const Vec2 r(100, 100);
  acc.add(Label::kHead, r, Vec2(103, 104));
  acc.add(Label::kRightShoulder, r, r);
  acc.add(Label::kLeftShoulder, r, std::nullopt);
  acc.add(Label::kRightElbow, r, Vec2(120, 100));
  acc.add(Label::kLeftElbow, r, Vec2(100, 125));
  acc.add(Label::kNeck, r, Vec2(90, 100));
  acc.add(Label::kRightHip, r, Vec2(106, 108));
  return acc.table();
}

const PckFigure& group(const PckTable& t, JointGroup g) { return t.groups[static_cast<size_t>(g)]; }

TEST(KeypointMetrics, PckAndAucOfAHandComputedExample) {
  const PckTable t = hand_example();
  // head: 1 of 1 within 20 px; AUC 1 - 5/20.
  EXPECT_EQ(group(t, JointGroup::kHead).evaluated, 1);
  EXPECT_DOUBLE_EQ(group(t, JointGroup::kHead).pck_percent, 100.0);
  EXPECT_DOUBLE_EQ(group(t, JointGroup::kHead).auc_percent, 75.0);
  // shoulders: 0 px and missing: 1 of 2; AUC (1 + 0) / 2.
  EXPECT_EQ(group(t, JointGroup::kShoulder).evaluated, 2);
  EXPECT_DOUBLE_EQ(group(t, JointGroup::kShoulder).pck_percent, 50.0);
  EXPECT_DOUBLE_EQ(group(t, JointGroup::kShoulder).auc_percent, 50.0);
  // elbows: 20 px counts (d <= t), 25 px does not; both add 0 to the AUC.
  EXPECT_DOUBLE_EQ(group(t, JointGroup::kElbow).pck_percent, 50.0);
  EXPECT_DOUBLE_EQ(group(t, JointGroup::kElbow).auc_percent, 0.0);
  // no wrist was evaluated.
  EXPECT_EQ(group(t, JointGroup::kWrist).evaluated, 0);
  EXPECT_DOUBLE_EQ(group(t, JointGroup::kWrist).pck_percent, 0.0);
  // hip: 10 px: correct, AUC 1/2.
  EXPECT_DOUBLE_EQ(group(t, JointGroup::kHip).pck_percent, 100.0);
  EXPECT_DOUBLE_EQ(group(t, JointGroup::kHip).auc_percent, 50.0);
  // every label, the neck included: {5, 0, inf, 20, 25, 10, 10}: 5 of 7 within
  // 20 px; AUC (0.75 + 1 + 0 + 0 + 0 + 0.5 + 0.5) / 7.
  EXPECT_EQ(t.all.evaluated, 7);
  EXPECT_EQ(t.all.correct, 5);
  EXPECT_NEAR(t.all.pck_percent, 100.0 * 5 / 7, 1e-12);
  EXPECT_NEAR(t.all.auc_percent, 100.0 * 2.75 / 7, 1e-12);
  // The curve at 0, 5, 10 and 20 px: {0}, {0, 5}, {0, 5, 10, 10}, and the 20 too.
  ASSERT_EQ(t.all.curve_percent.size(), 21u);
  EXPECT_NEAR(t.all.curve_percent[0], 100.0 / 7, 1e-12);
  EXPECT_NEAR(t.all.curve_percent[5], 200.0 / 7, 1e-12);
  EXPECT_NEAR(t.all.curve_percent[10], 400.0 / 7, 1e-12);
  EXPECT_NEAR(t.all.curve_percent[19], 400.0 / 7, 1e-12);
  EXPECT_NEAR(t.all.curve_percent[20], 500.0 / 7, 1e-12);
  const nlohmann::json j = t.to_json();
  EXPECT_DOUBLE_EQ(j["groups"]["head"]["auc_percent"].get<double>(), 75.0);
  EXPECT_EQ(j["all"]["evaluated"].get<int>(), 7);
  EXPECT_THAT(t.brief(), HasSubstr("AUC(0-20 px) 39.3 %"));
}

TEST(KeypointMetrics, TheAucIsTheIntegralOfThePckCurve) {
  // The closed form against a midpoint-rule integral of PCK(t) on a fine grid,
  // over distances that straddle T, with missing predictions among them. Each
  // of the curve's steps moves the midpoint sum by at most h/2 of its height,
  // so the sum is within 100·h/(2T) = 5e-4 % of the integral (h = T/n).
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> dist(0.0, 30.0), angle(0.0, 6.283185307179586);
  PckAccumulator acc(12.5, 20);
  std::vector<double> d;
  for (int i = 0; i < 500; ++i) {
    const Label l = static_cast<Label>(i % kNumLabels);
    const Vec2 ref(320, 256);
    if (i % 17 == 0) {
      acc.add(l, ref, std::nullopt);
      d.push_back(std::numeric_limits<double>::infinity());
      continue;
    }
    const double r = dist(rng), a = angle(rng);
    acc.add(l, ref, ref + r * Vec2(std::cos(a), std::sin(a)));
    d.push_back(r);
  }
  const PckTable t = acc.table();
  const int n = 100000;
  double integral = 0;
  for (int s = 0; s < n; ++s) {
    const double th = (s + 0.5) * 20.0 / n;
    int within = 0;
    for (const double x : d) within += x <= th;
    integral += static_cast<double>(within) / static_cast<double>(d.size());
  }
  integral = 100.0 * integral / n;
  EXPECT_NEAR(t.all.auc_percent, integral, 1e-3);
  int correct = 0;
  for (const double x : d) correct += x <= 12.5;
  EXPECT_EQ(t.all.correct, correct);
  EXPECT_EQ(t.all.evaluated, 500);
}

TEST(KeypointMetrics, ANonFinitePredictionIsMissingAndBadSettingsAreNamed) {
  PckAccumulator acc;
  acc.add(Label::kLeftKnee, Vec2(10, 10), Vec2(std::nan(""), 10));
  const PckTable t = acc.table();
  EXPECT_EQ(group(t, JointGroup::kKnee).evaluated, 1);
  EXPECT_EQ(group(t, JointGroup::kKnee).correct, 0);
  EXPECT_DOUBLE_EQ(group(t, JointGroup::kKnee).auc_percent, 0.0);
  try {
    PckAccumulator bad(0, 20);
    FAIL() << "a threshold of 0 px was accepted";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("threshold must be a finite number of pixels > 0, got 0"));
  }
  try {
    acc.add(Label::kHead, Vec2(std::nan(""), 1), Vec2(1, 1));
    FAIL() << "a NaN reference was accepted";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("the reference of 'head' is not finite"));
  }
}

}  // namespace
}  // namespace egocap::validate
