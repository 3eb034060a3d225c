#include "augment/jitter.h"

#include <cmath>

#include <opencv2/imgproc.hpp>

namespace egocap::augment {

cv::Matx23d resize_transform(cv::Size from, cv::Size to) {
  const double sx = double(to.width) / from.width, sy = double(to.height) / from.height;
  return cv::Matx23d(sx, 0, 0.5 * sx - 0.5, 0, sy, 0.5 * sy - 0.5);
}

cv::Matx23d jitter_transform(cv::Size size, const GeometricJitter& j) {
  const double cx = (size.width - 1) * 0.5, cy = (size.height - 1) * 0.5;
  const double m = j.mirror ? -1.0 : 1.0;
  // x' = cx + m·s·(x − cx)   (mirror: (W−1) − [cx + s(x − cx)] = cx − s(x − cx))
  return cv::Matx23d(m * j.scale, 0, cx - m * j.scale * cx, 0, j.scale, cy - j.scale * cy);
}

cv::Matx23d compose(const cv::Matx23d& b, const cv::Matx23d& a) {
  const cv::Matx33d A(a(0, 0), a(0, 1), a(0, 2), a(1, 0), a(1, 1), a(1, 2), 0, 0, 1);
  const cv::Matx33d B(b(0, 0), b(0, 1), b(0, 2), b(1, 0), b(1, 1), b(1, 2), 0, 0, 1);
  const cv::Matx33d C = B * A;
  return cv::Matx23d(C(0, 0), C(0, 1), C(0, 2), C(1, 0), C(1, 1), C(1, 2));
}

Keypoints transform_keypoints(const Keypoints& in, const cv::Matx23d& t, bool mirrored, cv::Size size) {
  Keypoints out{};
  for (int i = 0; i < kNumLabels; ++i) {
    const Keypoint& k = in[i];
    Keypoint& o = out[mirrored ? kLabelFlip[i] : i];
    if (k.visibility == Visibility::kNotLabelled || !std::isfinite(k.x_px) || !std::isfinite(k.y_px)) {
      o = Keypoint{};
      continue;
    }
    const double x = t(0, 0) * k.x_px + t(0, 1) * k.y_px + t(0, 2);
    const double y = t(1, 0) * k.x_px + t(1, 1) * k.y_px + t(1, 2);
    if (x >= -0.5 && x < size.width - 0.5 && y >= -0.5 && y < size.height - 0.5)
      o = Keypoint{x, y, k.visibility};
    else
      o = Keypoint{};
  }
  return out;
}

void apply_jitter(const cv::Mat& src, const GeometricJitter& j, cv::Mat& dst) {
  CV_Assert(src.data != dst.data || src.empty());
  if (j.scale == 1.0) {
    if (j.mirror)
      cv::flip(src, dst, 1);
    else
      src.copyTo(dst);
    return;
  }
  cv::warpAffine(src, dst, jitter_transform(src.size(), j), src.size(), cv::INTER_LINEAR,
                 cv::BORDER_CONSTANT, cv::Scalar::all(0));
}

std::array<uchar, 256> gamma_table(double gamma) {
  std::array<uchar, 256> t{};
  for (int v = 0; v < 256; ++v) t[v] = cv::saturate_cast<uchar>(255.0 * std::pow(v / 255.0, gamma));
  return t;
}

}  // namespace egocap::augment
