// Intrinsic recolouring keeps shading and leaves skin alone.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>

#include <opencv2/imgproc.hpp>

#include "augment/matte.h"
#include "augment/recolour.h"
#include "testing/green_screen_frame.h"

namespace egocap::augment {
namespace {

using testing::SyntheticFrame;

double pearson(const std::vector<double>& a, const std::vector<double>& b) {
  double ma = 0, mb = 0;
  for (size_t i = 0; i < a.size(); ++i) ma += a[i], mb += b[i];
  ma /= a.size(), mb /= b.size();
  double sab = 0, saa = 0, sbb = 0;
  for (size_t i = 0; i < a.size(); ++i)
    sab += (a[i] - ma) * (b[i] - mb), saa += (a[i] - ma) * (a[i] - ma), sbb += (b[i] - mb) * (b[i] - mb);
  return sab / std::sqrt(saa * sbb);
}

// Interior pixels of a truth garment: truth id, full coverage, 3 px from any other id.
cv::Mat interior(const SyntheticFrame& f, uchar id) {
  cv::Mat m = (f.ids == id) & (f.alpha > 0.999f);
  cv::erode(m, m, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(7, 7)));
  return m;
}

int majority_slot(const IntrinsicFrame& fr, const cv::Mat& where) {
  std::map<int, int> votes;
  for (int y = 0; y < where.rows; ++y)
    for (int x = 0; x < where.cols; ++x)
      if (where.at<uchar>(y, x)) ++votes[fr.garment.at<uchar>(y, x)];
  int best = 0, n = -1;
  for (auto [k, v] : votes)
    if (v > n) best = k, n = v;
  return best;
}

struct Keyed {
  SyntheticFrame f;
  Matte m;
  cv::Mat fg;
};

Keyed key_frame(unsigned seed) {
  Keyed k{testing::render_synthetic_frame({640, 512}, seed, 10), {}, {}};
  compute_matte(k.f.image, KeyOptions{}, k.m);
  extract_foreground(k.f.image, k.m, KeyOptions{}, k.fg);
  return k;
}

void check_recolouring(const Keyed& k, const IntrinsicFrame& fr, double texture_keep) {
  const RecolourOptions o;
  const cv::Mat shirt = interior(k.f, testing::kShirt), skin = interior(k.f, testing::kSkin);
  const int shirt_slot = majority_slot(fr, shirt);
  ASSERT_GT(shirt_slot, 0);
  EXPECT_FALSE(fr.garments[shirt_slot].skin) << "the blue shirt was taken for skin";
  EXPECT_TRUE(fr.garments[majority_slot(fr, skin)].skin) << "skin was not recognised";

  RecolourPlan plan{};
  for (auto& g : plan) g = GarmentRecolour{true, 20.0, 0.6, 1.2, texture_keep};  // orange, every garment
  cv::Mat after;
  recolour_foreground(k.fg, k.m.alpha, fr, plan, o, after);

  // Luminance-normalised shading on the shirt, before and after.
  std::vector<double> before_y, after_y, truth_s;
  double hue_shift = 0;
  for (int y = 0; y < 512; ++y)
    for (int x = 0; x < 640; ++x) {
      if (!shirt.at<uchar>(y, x)) continue;
      const float a = k.m.alpha.at<float>(y, x);
      const cv::Vec3f b = k.fg.at<cv::Vec3f>(y, x) / a, c = after.at<cv::Vec3f>(y, x) / a;
      before_y.push_back(luma(b[0], b[1], b[2]));
      after_y.push_back(luma(c[0], c[1], c[2]));
      truth_s.push_back(k.f.shading.at<float>(y, x));
      hue_shift += (c[2] - c[0]) - (b[2] - b[0]);  // red minus blue went up
    }
  const double r = pearson(before_y, after_y), r_truth = pearson(after_y, truth_s);
  std::printf("recolour (texture keep %.2f): shading correlation before/after %.4f, after/truth shading %.4f, "
              "%zu shirt pixels\n", texture_keep, r, r_truth, before_y.size());
  EXPECT_GE(r, 0.95);
  EXPECT_GE(r_truth, 0.95);
  EXPECT_GT(hue_shift / before_y.size(), 60.0) << "the shirt did not turn orange";

  // Skin untouched, bit for bit — every pixel the decomposition calls skin,
  // and in particular every truth skin pixel.
  int changed = 0, checked = 0;
  for (int y = 0; y < 512; ++y)
    for (int x = 0; x < 640; ++x) {
      const bool is_skin = fr.garments[fr.garment.at<uchar>(y, x)].skin || skin.at<uchar>(y, x);
      if (!is_skin) continue;
      ++checked;
      changed += cv::norm(after.at<cv::Vec3f>(y, x) - k.fg.at<cv::Vec3f>(y, x)) != 0.0;
    }
  EXPECT_GT(checked, 5000);
  EXPECT_EQ(changed, 0);
}

TEST(Recolour, KeepsShadingAndSkinWithKMeansGarments) {
  const Keyed k = key_frame(3);
  IntrinsicFrame fr;
  decompose_foreground(k.fg, k.m.alpha, RecolourOptions{}, fr);
  check_recolouring(k, fr, 1.0);
  check_recolouring(k, fr, 0.5);
}

TEST(Recolour, KeepsShadingAndSkinWithGarmentMasks) {
  const Keyed k = key_frame(5);
  IntrinsicFrame fr;
  decompose_foreground(k.fg, k.m.alpha, RecolourOptions{}, fr, k.f.ids, {testing::kSkin});
  EXPECT_TRUE(fr.garments[testing::kSkin].skin);
  EXPECT_EQ(fr.garment.at<uchar>(200, 305), testing::kShirt);
  check_recolouring(k, fr, 0.75);
}

TEST(Recolour, ShadingLayerFollowsTheTruthShading) {
  const Keyed k = key_frame(6);
  IntrinsicFrame fr;
  decompose_foreground(k.fg, k.m.alpha, RecolourOptions{}, fr);
  const cv::Mat shirt = interior(k.f, testing::kShirt);
  std::vector<double> s, t;
  for (int y = 0; y < 512; ++y)
    for (int x = 0; x < 640; ++x)
      if (shirt.at<uchar>(y, x)) s.push_back(fr.shading.at<float>(y, x)), t.push_back(k.f.shading.at<float>(y, x));
  // S is smoothed log-luminance: it follows the light and the folds (period
  // ~35 px, well above the 6 px filter radius).
  EXPECT_GE(pearson(s, t), 0.97);
}

// decompose_foreground clusters with kmeans_pp_centres instead of cv::kmeans
// (same computation, ~5x cheaper): the centres must be cv::kmeans's bit for
// bit — on the Lab samples of a keyed frame (what the decomposition feeds it)
// and on random blobs with more clusters than blobs (empty clusters repaired).
TEST(Recolour, KMeansCentresAreOpenCVsBitForBit) {
  auto reference = [](const std::vector<cv::Vec3f>& pts, int k, int iters, double eps, int attempts, uint64_t seed) {
    cv::Mat data(static_cast<int>(pts.size()), 3, CV_32F, const_cast<cv::Vec3f*>(pts.data())), labels, centres;
    const cv::RNG saved = cv::theRNG();
    cv::theRNG() = cv::RNG(seed);
    cv::kmeans(data, k, labels, cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, iters, eps),
               attempts, cv::KMEANS_PP_CENTERS, centres);
    cv::theRNG() = saved;
    return centres;
  };
  // Lab-like samples of a keyed frame's foreground (L weighted 0.5)
  const Keyed kf = key_frame(3);
  cv::Mat lab;
  cv::Mat unpremult(kf.fg.size(), CV_32FC3, cv::Scalar::all(0));
  std::vector<cv::Vec3f> pts;
  for (int y = 0; y < 512; ++y)
    for (int x = 0; x < 640; ++x) {
      const float a = kf.m.alpha.at<float>(y, x);
      if (a >= 0.5f) unpremult.at<cv::Vec3f>(y, x) = kf.fg.at<cv::Vec3f>(y, x) / (255.f * a);
    }
  cv::cvtColor(unpremult, lab, cv::COLOR_BGR2Lab);
  for (int y = 0; y < 512; y += 2)
    for (int x = 0; x < 640; x += 2)
      if (kf.m.alpha.at<float>(y, x) >= 0.5f) {
        const cv::Vec3f v = lab.at<cv::Vec3f>(y, x);
        pts.emplace_back(0.5f * v[0], v[1], v[2]);
      }
  ASSERT_GT(pts.size(), 5000u);
  for (int k : {2, 5, 8}) {
    const cv::Mat ours = kmeans_pp_centres(pts, k, 30, 0.05, 2, 0x9e3779b97f4a7c15ull);
    EXPECT_EQ(cv::norm(ours, reference(pts, k, 30, 0.05, 2, 0x9e3779b97f4a7c15ull), cv::NORM_INF), 0.0) << k;
  }
  // 3 tight blobs plus duplicates, 6 clusters: forces empty clusters
  cv::RNG rng(11);
  std::vector<cv::Vec3f> blobs;
  for (int i = 0; i < 600; ++i) {
    const int b = i % 3;
    blobs.emplace_back(float(20 * b) + rng.gaussian(0.5), float(-10 * b) + rng.gaussian(0.5), rng.gaussian(0.5));
    if (i % 50 == 0) blobs.push_back(blobs.back());
  }
  for (uint64_t seed : {1ull, 2ull, 77ull}) {
    const cv::Mat ours = kmeans_pp_centres(blobs, 6, 30, 0.0, 3, seed);
    EXPECT_EQ(cv::norm(ours, reference(blobs, 6, 30, 0.0, 3, seed), cv::NORM_INF), 0.0) << seed;
  }
}

TEST(Recolour, DisabledPlanIsTheIdentity) {
  const Keyed k = key_frame(2);
  IntrinsicFrame fr;
  decompose_foreground(k.fg, k.m.alpha, RecolourOptions{}, fr);
  cv::Mat after;
  recolour_foreground(k.fg, k.m.alpha, fr, RecolourPlan{}, RecolourOptions{}, after);
  EXPECT_EQ(cv::norm(after, k.fg, cv::NORM_INF), 0.0);
}

}  // namespace
}  // namespace egocap::augment
