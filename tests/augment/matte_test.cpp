// Chroma keying against exact truth: synthetic green-screen frames whose
// coverage α is known (testing/green_screen_frame.h).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "augment/backgrounds.h"
#include "core/error.h"
#include "augment/matte.h"
#include "testing/green_screen_frame.h"

namespace egocap::augment {
namespace {

struct MatteScore {
  double iou = 0, mae = 0, mae_edge = 0;
  double mae_soft = 0, bias_soft = 0;  ///< soft-edge pixels only (the hair's blurred edge)
};

// Edge pixels: truth 0.02 < α < 0.98; "soft" among them where the truth's
// gradient (Sobel / 8) is below 0.25 per px, i.e. a falloff wider than ~4 px
// (the hair, σ 1.5 px); the anti-aliased ellipse outlines are steeper.
MatteScore score(const cv::Mat& alpha, const testing::SyntheticFrame& f) {
  cv::Mat gx, gy;
  cv::Sobel(f.alpha, gx, CV_32F, 1, 0, 3, 1.0 / 8);
  cv::Sobel(f.alpha, gy, CV_32F, 0, 1, 3, 1.0 / 8);
  int64_t inter = 0, uni = 0, n = 0, n_edge = 0, n_soft = 0;
  double err = 0, err_edge = 0, err_soft = 0, sum_soft = 0;
  for (int y = 0; y < alpha.rows; ++y)
    for (int x = 0; x < alpha.cols; ++x) {
      if (!f.circle.contains(x, y)) continue;
      const float a = alpha.at<float>(y, x), t = f.alpha.at<float>(y, x);
      const bool pa = a >= 0.5f, pt = t >= 0.5f;
      inter += pa && pt;
      uni += pa || pt;
      err += std::abs(a - t);
      ++n;
      if (t > 0.02f && t < 0.98f) {
        err_edge += std::abs(a - t), ++n_edge;
        if (std::hypot(gx.at<float>(y, x), gy.at<float>(y, x)) < 0.25f)
          err_soft += std::abs(a - t), sum_soft += a - t, ++n_soft;
      }
    }
  MatteScore s{double(inter) / double(uni), err / double(n), n_edge ? err_edge / double(n_edge) : 0.0};
  if (n_soft) s.mae_soft = err_soft / double(n_soft), s.bias_soft = sum_soft / double(n_soft);
  return s;
}

TEST(Matte, MatchesTruthAlphaOnSyntheticFrames) {
  for (unsigned seed : {1u, 2u, 3u}) {
    const auto f = testing::render_synthetic_frame({640, 512}, seed, 18, (double(seed) - 2.0) * 25.0);
    KeyOptions o;  // defaults, circle detected from the image
    Matte m;
    compute_matte(f.image, o, m);
    const MatteScore s = score(m.alpha, f);
    std::printf("matte seed %u: IoU %.4f  mean |alpha error| %.4f (inside circle)  %.4f (edge pixels)  "
                "%.4f, bias %+.4f (soft-edge pixels)\n",
                seed, s.iou, s.mae, s.mae_edge, s.mae_soft, s.bias_soft);
    // The must-show bar of the issue (measured 0.9982–0.9984).
    EXPECT_GE(s.iou, 0.98);
    // Noise σ = 2.5 on a screen of D ≈ 100 gives α noise ≈ 0.03 only in the
    // edge band; everywhere else α is exactly 0 or 1 (measured 0.0011).
    EXPECT_LT(s.mae, 0.002);
    // The band's plane fit against the local foreground colour (matte.h):
    // measured 0.0336–0.0343 on all edge pixels and 0.040–0.041 (bias
    // −0.027) on the soft ones; the colour-difference unmixing it replaced
    // gave 0.0425–0.0436 and ~0.060 (bias −0.037), so these bounds catch a
    // return of that bias with ~15 % margin over the deterministic frames.
    EXPECT_LT(s.mae_edge, 0.039);
    EXPECT_LT(s.mae_soft, 0.048);
    // The detected circle is the rendered one to about a pixel.
    EXPECT_NEAR(m.circle.cx_px, f.circle.cx_px, 1.5);
    EXPECT_NEAR(m.circle.cy_px, f.circle.cy_px, 1.5);
    EXPECT_NEAR(m.circle.radius_px, f.circle.radius_px, 2.5);
  }
}

TEST(Matte, OutsideTheImageCircleIsNeverForeground) {
  const auto f = testing::render_synthetic_frame();
  Matte m;
  compute_matte(f.image, KeyOptions{}, m);
  for (int y = 0; y < f.image.rows; ++y)
    for (int x = 0; x < f.image.cols; ++x)
      if (!m.circle.contains(x, y)) {
        ASSERT_EQ(m.alpha.at<float>(y, x), 0.f) << x << "," << y;
      }
  // Without the circle, the black corners (D = 0) would read as foreground.
  KeyOptions whole;
  whole.circle = ImageCircle{319.5, 255.5, 1000};
  Matte m2;
  compute_matte(f.image, whole, m2);
  EXPECT_EQ(m2.alpha.at<float>(0, 0), 1.f);
}

// "Key-coloured": the key channel leads the others by more than T = 12
// (8-bit units) — the key's hue with a visible margin; the screen has
// g − max(r, b) ≈ 70..130, the background below ≤ a few units.
int count_key_coloured(const cv::Mat& img, const cv::Mat& where, int T = 12) {
  int n = 0;
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x) {
      if (!where.at<uchar>(y, x)) continue;
      const cv::Vec3b p = img.at<cv::Vec3b>(y, x);
      n += p[1] > std::max(p[0], p[2]) + T;
    }
  return n;
}

cv::Mat composite(const cv::Mat& premult, const cv::Mat& alpha, const cv::Mat& bg) {
  cv::Mat out(bg.size(), CV_8UC3);
  for (int y = 0; y < bg.rows; ++y)
    for (int x = 0; x < bg.cols; ++x) {
      const float a = alpha.at<float>(y, x);
      const cv::Vec3f F = premult.at<cv::Vec3f>(y, x);
      const cv::Vec3b B = bg.at<cv::Vec3b>(y, x);
      for (int c = 0; c < 3; ++c) out.at<cv::Vec3b>(y, x)[c] = cv::saturate_cast<uchar>(F[c] + (1 - a) * B[c]);
    }
  return out;
}

TEST(Matte, NoKeyColouredPixelsLeftInTheCompositedForeground) {
  const auto f = testing::render_synthetic_frame({640, 512}, 7, 18);
  KeyOptions o;
  Matte m;
  compute_matte(f.image, o, m);
  cv::Mat premult;
  extract_foreground(f.image, m, o, premult);
  // A grey concrete floor: not key-coloured itself.
  cv::Mat canvas = render_procedural_background(BackgroundKind::kConcrete, 5, 832);
  cv::Mat bg = canvas(cv::Rect(0, 0, 640, 512)).clone();
  // bg itself: a hue-jittered grey — check it is clean, or the test means nothing.
  cv::Mat all(bg.size(), CV_8U, cv::Scalar(255));
  ASSERT_EQ(count_key_coloured(bg, all), 0);
  cv::Mat fg_region;  // every pixel the matte or the truth gives any coverage
  cv::Mat t = f.alpha > 0.01f, a = m.alpha > 0.f;
  cv::bitwise_or(t, a, fg_region);
  const int n_fg = cv::countNonZero(fg_region);
  const cv::Mat out = composite(premult, m.alpha, bg);
  const int left = count_key_coloured(out, fg_region);
  std::printf("key-coloured pixels in the composited foreground: %d of %d\n", left, n_fg);
  EXPECT_EQ(left, 0);

  // The test has teeth: compositing the raw pixels with the same matte (no
  // unmixing against the plate, no despill) leaves green fringes behind.
  cv::Mat premult_raw(f.image.size(), CV_32FC3);
  for (int y = 0; y < f.image.rows; ++y)
    for (int x = 0; x < f.image.cols; ++x)
      premult_raw.at<cv::Vec3f>(y, x) = cv::Vec3f(f.image.at<cv::Vec3b>(y, x)) * m.alpha.at<float>(y, x);
  const int left_raw = count_key_coloured(composite(premult_raw, m.alpha, bg), fg_region);
  std::printf("... naive compositing (no unmixing, no despill): %d\n", left_raw);
  EXPECT_GT(left_raw, 100);
}

TEST(Matte, ForegroundColourIsRecovered) {
  // Unmixing against the plate: inside the subject, αF equals the truth up to
  // noise (σ 2.5) and the despill of the +18 green bounce (key channel clamp).
  const auto f = testing::render_synthetic_frame({640, 512}, 4, 0);
  KeyOptions o;
  Matte m;
  compute_matte(f.image, o, m);
  cv::Mat premult;
  extract_foreground(f.image, m, o, premult);
  double err = 0;
  int n = 0;
  for (int y = 0; y < 512; ++y)
    for (int x = 0; x < 640; ++x)
      if (f.alpha.at<float>(y, x) > 0.999f) {
        const cv::Vec3f d = premult.at<cv::Vec3f>(y, x) - f.premult.at<cv::Vec3f>(y, x);
        err += std::abs(d[0]) + std::abs(d[2]);  // non-key channels are untouched by despill
        n += 2;
      }
  EXPECT_LT(err / n, 2.5);
}

TEST(Matte, BadInputIsAnInputError) {
  Matte m;
  EXPECT_THROW(compute_matte(cv::Mat(), KeyOptions{}, m, "x.png"), InputError);
  EXPECT_THROW(compute_matte(cv::Mat(10, 10, CV_8U), KeyOptions{}, m, "x.png"), InputError);
  KeyOptions o;
  o.key_bgr = cv::Vec3b(100, 100, 100);
  EXPECT_THROW(o.validate("settings"), InputError);
  o = KeyOptions{};
  o.t_foreground = 0.9;
  EXPECT_THROW(o.validate("settings"), InputError);
}

}  // namespace
}  // namespace egocap::augment
