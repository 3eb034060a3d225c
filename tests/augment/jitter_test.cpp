// Labels stay right through resize, scale and mirroring: the transformed
// label must sit on the transformed pixels.
#include <gtest/gtest.h>

#include <cmath>

#include <opencv2/imgproc.hpp>

#include "augment/jitter.h"

namespace egocap::augment {
namespace {

// A Gaussian dot (σ = 2.5 px) centred on (x, y), 8-bit.
cv::Mat dot(cv::Size size, double x, double y) {
  cv::Mat img(size, CV_8UC3);
  for (int r = 0; r < size.height; ++r)
    for (int c = 0; c < size.width; ++c) {
      const double v = 250.0 * std::exp(-((c - x) * (c - x) + (r - y) * (r - y)) / (2 * 2.5 * 2.5));
      img.at<cv::Vec3b>(r, c) = cv::Vec3b::all(cv::saturate_cast<uchar>(v));
    }
  return img;
}

cv::Point2d centroid(const cv::Mat& img) {
  cv::Mat g;
  cv::cvtColor(img, g, cv::COLOR_BGR2GRAY);
  const cv::Moments m = cv::moments(g);
  return {m.m10 / m.m00, m.m01 / m.m00};
}

TEST(Jitter, LabelsFollowThePixelsThroughScaleAndMirror) {
  const cv::Size size(640, 512);
  for (const GeometricJitter j : {GeometricJitter{1.0, true}, GeometricJitter{1.15, false},
                                  GeometricJitter{0.85, true}, GeometricJitter{1.07, true}}) {
    for (const cv::Point2d p : {cv::Point2d(100.3, 80.7), cv::Point2d(319.5, 255.5), cv::Point2d(500.25, 400.6)}) {
      cv::Mat out;
      apply_jitter(dot(size, p.x, p.y), j, out);
      Keypoints k{};
      k[static_cast<int>(Label::kLeftWrist)] = {p.x, p.y, Visibility::kVisible};
      const Keypoints t = transform_keypoints(k, jitter_transform(size, j), j.mirror, size);
      const int idx = static_cast<int>(j.mirror ? Label::kRightWrist : Label::kLeftWrist);
      ASSERT_EQ(t[idx].visibility, Visibility::kVisible);
      const cv::Point2d c = centroid(out);
      // bilinear warp with OpenCV's 1/32 px fixed-point coefficients: ≤ 0.05 px
      EXPECT_NEAR(t[idx].x_px, c.x, 0.05) << "scale " << j.scale << " mirror " << j.mirror;
      EXPECT_NEAR(t[idx].y_px, c.y, 0.05);
      // and against the closed form
      const double cx = 319.5, cy = 255.5;
      const double x = cx + j.scale * (p.x - cx), y = cy + j.scale * (p.y - cy);
      EXPECT_NEAR(t[idx].x_px, j.mirror ? 639.0 - x : x, 1e-9);
      EXPECT_NEAR(t[idx].y_px, y, 1e-9);
    }
  }
}

TEST(Jitter, ResizeUsesThePixelCentreConvention) {
  // 1280×1024 → 640×512: x' = (x + 0.5)·0.5 − 0.5, checked on pixels.
  const cv::Size from(1280, 1024), to(640, 512);
  const cv::Point2d p(701.3, 300.8);
  cv::Mat small;
  cv::resize(dot(from, p.x, p.y), small, to, 0, 0, cv::INTER_AREA);
  Keypoints k{};
  k[0] = {p.x, p.y, Visibility::kOccluded};
  const Keypoints t = transform_keypoints(k, resize_transform(from, to), false, to);
  EXPECT_DOUBLE_EQ(t[0].x_px, (p.x + 0.5) * 0.5 - 0.5);
  EXPECT_DOUBLE_EQ(t[0].y_px, (p.y + 0.5) * 0.5 - 0.5);
  EXPECT_EQ(t[0].visibility, Visibility::kOccluded);
  const cv::Point2d c = centroid(small);
  EXPECT_NEAR(t[0].x_px, c.x, 0.05);
  EXPECT_NEAR(t[0].y_px, c.y, 0.05);
}

TEST(Jitter, MirrorSwapsLeftAndRightAndTwiceIsIdentity) {
  const cv::Size size(640, 512);
  Keypoints k{};
  for (int i = 0; i < kNumLabels; ++i) k[i] = {10.0 + 30 * i, 20.0 + 25 * i, Visibility::kVisible};
  const GeometricJitter m{1.0, true};
  const Keypoints once = transform_keypoints(k, jitter_transform(size, m), true, size);
  EXPECT_DOUBLE_EQ(once[static_cast<int>(Label::kRightShoulder)].x_px,
                   639.0 - k[static_cast<int>(Label::kLeftShoulder)].x_px);
  EXPECT_DOUBLE_EQ(once[static_cast<int>(Label::kHead)].x_px, 639.0 - k[0].x_px);
  const Keypoints twice = transform_keypoints(once, jitter_transform(size, m), true, size);
  for (int i = 0; i < kNumLabels; ++i) {
    EXPECT_DOUBLE_EQ(twice[i].x_px, k[i].x_px);
    EXPECT_DOUBLE_EQ(twice[i].y_px, k[i].y_px);
  }
  cv::Mat img = dot(size, 100, 100), a, b;
  apply_jitter(img, m, a);
  apply_jitter(a, m, b);
  EXPECT_EQ(cv::norm(img, b, cv::NORM_INF), 0.0);
}

// The spans of non-zero source pixels only skip work: the same bytes as the
// full warp, for a noisy image that is black outside a circle (a fisheye
// sample), every scale/mirror kind, a span list with empty rows and one that
// is too wide (still exact).
TEST(Jitter, NonzeroSpansGiveTheSameBytes) {
  const cv::Size size(640, 512);
  cv::Mat img(size, CV_8UC3);
  cv::randu(img, 0, 256);
  cv::Mat circle(size, CV_8U, cv::Scalar(0));
  cv::circle(circle, {330, 250}, 230, cv::Scalar(255), cv::FILLED);
  img.setTo(cv::Scalar(0, 0, 0), circle == 0);
  std::vector<RowSpan> spans(size.height), wide(size.height);
  for (int y = 0; y < size.height; ++y) {
    const uchar* c = circle.ptr<uchar>(y);
    int x0 = 0, x1 = size.width;
    while (x0 < size.width && !c[x0]) ++x0;
    while (x1 > x0 && !c[x1 - 1]) --x1;
    spans[y] = {x0, x1};
    wide[y] = x0 < x1 ? RowSpan{std::max(0, x0 - 9), std::min(size.width, x1 + 9)} : RowSpan{};
  }
  for (const GeometricJitter j : {GeometricJitter{0.85, false}, GeometricJitter{1.15, true}, GeometricJitter{1.0, true},
                                  GeometricJitter{0.93, true}, GeometricJitter{1.07, false}}) {
    cv::Mat full, fast, fast_wide;
    apply_jitter(img, j, full);
    apply_jitter(img, j, fast, spans);
    apply_jitter(img, j, fast_wide, wide);
    EXPECT_EQ(cv::norm(full, fast, cv::NORM_INF), 0.0) << j.scale << " " << j.mirror;
    EXPECT_EQ(cv::norm(full, fast_wide, cv::NORM_INF), 0.0) << j.scale << " " << j.mirror;
    EXPECT_GT(cv::countNonZero(full.reshape(1)), 100000);
  }
}

// apply_jitter against its definition written out per pixel (jitter.h):
// source position c + (x − c)/s per axis (the mirror reflects the output
// column first), 8-bit weights lround(frac·256), taps outside the image black,
// out = (Σ v·wy·wx + 2^15) >> 16. Odd sizes, both scale directions, mirrored
// or not, with and without the nonzero spans.
TEST(Jitter, ScaleEqualsItsPerPixelDefinition) {
  for (const cv::Size size : {cv::Size(97, 64), cv::Size(64, 81)}) {
    cv::Mat img(size, CV_8UC3);
    cv::randu(img, 0, 256);
    std::vector<RowSpan> spans(size.height);  // the whole image: non-zero anywhere
    for (RowSpan& r : spans) r = {0, size.width};
    for (const GeometricJitter j : {GeometricJitter{0.85, false}, GeometricJitter{1.15, true},
                                    GeometricJitter{0.9, true}, GeometricJitter{1.13, false}}) {
      auto taps = [&](int n, int d, bool mirror, int i[2], int w[2]) {
        const double c = (n - 1) * 0.5, x = c + ((mirror ? n - 1 - d : d) - c) / j.scale;
        const double fl = std::floor(x);
        const int wf = static_cast<int>(std::lround((x - fl) * 256.0));
        i[0] = static_cast<int>(fl), i[1] = i[0] + 1, w[0] = 256 - wf, w[1] = wf;
      };
      cv::Mat want(size, CV_8UC3);
      for (int y = 0; y < size.height; ++y)
        for (int x = 0; x < size.width; ++x) {
          int iy[2], wy[2], ix[2], wx[2];
          taps(size.height, y, false, iy, wy);
          taps(size.width, x, j.mirror, ix, wx);
          for (int c = 0; c < 3; ++c) {
            uint32_t sum = 0;
            for (int a = 0; a < 2; ++a)
              for (int b = 0; b < 2; ++b)
                if (iy[a] >= 0 && iy[a] < size.height && ix[b] >= 0 && ix[b] < size.width)
                  sum += uint32_t(img.at<cv::Vec3b>(iy[a], ix[b])[c]) * uint32_t(wy[a] * wx[b]);
            want.at<cv::Vec3b>(y, x)[c] = static_cast<uchar>((sum + 32768u) >> 16);
          }
        }
      cv::Mat got, got_spans;
      apply_jitter(img, j, got);
      apply_jitter(img, j, got_spans, spans);
      EXPECT_EQ(cv::norm(got, want, cv::NORM_INF), 0.0) << size << " " << j.scale << " " << j.mirror;
      EXPECT_EQ(cv::norm(got_spans, want, cv::NORM_INF), 0.0) << size << " " << j.scale << " " << j.mirror;
    }
  }
}

TEST(Jitter, LabelsLeavingTheImageBecomeNotLabelled) {
  const cv::Size size(640, 512);
  Keypoints k{};
  k[3] = {5.0, 5.0, Visibility::kVisible};       // near the corner: leaves at ×1.15
  k[4] = {320.0, 250.0, Visibility::kVisible};   // stays
  k[5] = {-3.0, 10.0, Visibility::kNotLabelled}; // stays unlabelled
  const Keypoints t = transform_keypoints(k, jitter_transform(size, {1.15, false}), false, size);
  EXPECT_EQ(t[3].visibility, Visibility::kNotLabelled);
  EXPECT_EQ(t[3].x_px, 0.0);
  EXPECT_EQ(t[4].visibility, Visibility::kVisible);
  EXPECT_EQ(t[5].visibility, Visibility::kNotLabelled);
}

TEST(Jitter, GammaTable) {
  const auto t = gamma_table(2.0);
  EXPECT_EQ(t[0], 0);
  EXPECT_EQ(t[255], 255);
  EXPECT_EQ(t[128], cv::saturate_cast<uchar>(255 * std::pow(128 / 255.0, 2.0)));
  const auto id = gamma_table(1.0);
  for (int v = 0; v < 256; ++v) EXPECT_EQ(id[v], v);
}

}  // namespace
}  // namespace egocap::augment
