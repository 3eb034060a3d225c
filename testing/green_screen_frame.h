#pragma once
// Test frames for augment, made here until synth's fisheye frames are used:
// shaded coloured ellipses ("garments" and "skin") over a noisy green screen
// with a darker green floor and lens fall-off, inside a black fisheye circle.
// The image is I = αF + (1 − α)B + noise, rendered at 4× resolution and
// area-averaged, so α (coverage) and the premultiplied αF are known exactly.

#include <algorithm>
#include <cmath>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "augment/matte.h"

namespace egocap::augment::testing {

enum TruthId : uchar { kNone = 0, kSkin = 1, kShirt = 2, kTrousers = 3, kShoes = 4, kRed = 5 };

struct SyntheticFrame {
  cv::Mat image;          ///< BGR 8-bit
  cv::Mat alpha;          ///< CV_32F truth coverage
  cv::Mat premult;        ///< CV_32FC3 truth αF (0..255), before noise
  cv::Mat shading;        ///< CV_32F truth shading factor of the foreground (at pixel centres)
  cv::Mat ids;            ///< CV_8U truth garment id of the topmost shape at each pixel centre
  ImageCircle circle;
};

struct Shape {
  cv::Point2d centre;
  cv::Size2d axes;
  double angle_deg;
  cv::Vec3f colour_bgr;  ///< albedo, 0..255
  uchar id;
  double soft_sigma_px;  ///< > 0: a blurred (hair-like) edge, in output pixels
};

inline std::vector<Shape> default_shapes(double dx = 0) {
  return {
      {{300 + dx, 330}, {48, 110}, 8, {60, 58, 66}, kTrousers, 0},     // legs
      {{305 + dx, 200}, {70, 80}, 0, {175, 85, 40}, kShirt, 0},        // torso (blue shirt)
      {{215 + dx, 215}, {22, 70}, 35, {120, 150, 205}, kSkin, 0},      // left arm
      {{400 + dx, 220}, {22, 72}, -40, {118, 148, 200}, kSkin, 0},     // right arm
      {{305 + dx, 105}, {38, 42}, 0, {125, 155, 210}, kSkin, 0},       // head
      {{305 + dx, 78}, {40, 22}, 0, {40, 45, 60}, kShoes, 1.5},        // hair, soft edge
      {{270 + dx, 440}, {30, 16}, 0, {28, 28, 30}, kShoes, 0},         // shoe
      {{335 + dx, 445}, {30, 16}, 0, {28, 28, 30}, kShoes, 0},         // shoe
      {{360 + dx, 300}, {26, 20}, 20, {50, 40, 185}, kRed, 0},         // red bag
  };
}

/// Truth shading at a pixel: a key light from the upper left, cloth folds,
/// darker towards the floor; in [0.45, 1].
inline double shading_at(double X, double Y) {
  return (0.7 + 0.3 * std::cos(0.006 * (X - 200) + 0.004 * (Y - 120))) *
         (1.0 - 0.18 * std::pow(std::sin(0.09 * X + 0.05 * Y), 2.0)) * (1.0 - 0.2 * Y / 512.0);
}

/// Renders a frame of `size`; `spill` adds green bounce light to the subject
/// (percent extra green illumination, low down).
inline SyntheticFrame render_synthetic_frame(cv::Size size = {640, 512}, unsigned seed = 1, double spill = 18,
                                             double dx = 0, int supersample = 4) {
  const int f = supersample;
  const cv::Size hi(size.width * f, size.height * f);
  SyntheticFrame out;
  out.circle = {size.width * 0.5 - 0.5 + 3, size.height * 0.5 - 0.5 - 2, size.height * 0.5 - 6};
  cv::Mat a_hi(hi, CV_32F, cv::Scalar(0)), c_hi(hi, CV_32FC3, cv::Scalar::all(0));
  cv::Mat id_hi(hi, CV_8U, cv::Scalar(0));
  const double sx = size.width / 640.0, sy = size.height / 512.0;
  for (const Shape& s : default_shapes(dx)) {
    cv::Mat m(hi, CV_8U, cv::Scalar(0));
    const cv::Point centre(int(s.centre.x * sx * f), int(s.centre.y * sy * f));
    const cv::Size axes(int(s.axes.width * sx * f), int(s.axes.height * sy * f));
    cv::ellipse(m, centre, axes, s.angle_deg, 0, 360, cv::Scalar(255), cv::FILLED, cv::LINE_8);
    // work only on the shape's bounding box (plus the blur's reach)
    const int pad = int(4 * s.soft_sigma_px * f) + 2, reach = std::max(axes.width, axes.height) + pad;
    const cv::Rect box = cv::Rect(centre.x - reach, centre.y - reach, 2 * reach, 2 * reach) & cv::Rect(cv::Point(), hi);
    cv::Mat mf;
    m(box).convertTo(mf, CV_32F, 1.0 / 255);
    if (s.soft_sigma_px > 0) cv::GaussianBlur(mf, mf, cv::Size(), s.soft_sigma_px * f);
    for (int y = box.y; y < box.y + box.height; ++y) {
      const float* w = mf.ptr<float>(y - box.y) - box.x;
      float* a = a_hi.ptr<float>(y);
      cv::Vec3f* c = c_hi.ptr<cv::Vec3f>(y);
      uchar* id = id_hi.ptr<uchar>(y);
      for (int x = box.x; x < box.x + box.width; ++x) {
        if (w[x] <= 0) continue;
        const double X = (x + 0.5) / f - 0.5, Y = (y + 0.5) / f - 0.5;
        // shading: a key light from the upper left, folds, fall-off downwards
        const double shade = shading_at(X, Y);
        cv::Vec3f col = s.colour_bgr * float(shade);
        // green bounce light from the floor: extra green illumination, so it
        // scales with the green albedo (strongest low down)
        col[1] *= float(1.0 + spill / 100.0 * (0.5 + 0.5 * Y / 512.0));
        c[x] = c[x] * (1 - w[x]) + col * w[x];
        a[x] = a[x] * (1 - w[x]) + w[x];
        if (w[x] >= 0.5f) id[x] = s.id;
      }
    }
  }
  cv::resize(a_hi, out.alpha, size, 0, 0, cv::INTER_AREA);
  cv::resize(c_hi, out.premult, size, 0, 0, cv::INTER_AREA);
  cv::resize(id_hi, out.ids, size, 0, 0, cv::INTER_NEAREST);
  out.shading.create(size, CV_32F);
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x)
      out.shading.at<float>(y, x) = float(shading_at(x, y));
  // screen: bright wall at the top, darker floor below, lens fall-off, noise
  cv::RNG rng(seed);
  cv::Mat noise(size, CV_32FC3);
  rng.fill(noise, cv::RNG::NORMAL, 0.0, 2.5);
  out.image.create(size, CV_8UC3);
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x) {
      const double r = std::hypot(x - out.circle.cx_px, y - out.circle.cy_px) / out.circle.radius_px;
      cv::Vec3b& q = out.image.at<cv::Vec3b>(y, x);
      if (r > 1.0) {
        q = cv::Vec3b(0, 0, 0);
        out.alpha.at<float>(y, x) = 0;
        out.premult.at<cv::Vec3f>(y, x) = cv::Vec3f(0, 0, 0);
        out.ids.at<uchar>(y, x) = 0;
        continue;
      }
      const double t = std::clamp((y / double(size.height) - 0.35) / 0.3, 0.0, 1.0);  // wall → floor
      const double fall = 1.0 - 0.35 * r * r;
      const cv::Vec3d wall(55, 185, 50), floor(40, 120, 38);
      const cv::Vec3d B = (wall * (1 - t) + floor * t) * fall;
      const float a = out.alpha.at<float>(y, x);
      const cv::Vec3f& F = out.premult.at<cv::Vec3f>(y, x);
      const cv::Vec3f& n = noise.at<cv::Vec3f>(y, x);
      for (int c = 0; c < 3; ++c) q[c] = cv::saturate_cast<uchar>(F[c] + (1 - a) * B[c] + n[c]);
    }
  return out;
}

}  // namespace egocap::augment::testing
