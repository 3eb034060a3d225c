#pragma once
// Geometric and photometric jitter of a sample, and what it does to labels.
//
// Pixel convention (OpenCV, the whole workbench): the centre of the top-left
// pixel is (0, 0); an image of width W covers x ∈ [−0.5, W − 0.5).
//   resize by s (W → s·W):      x' = (x + 0.5)·s − 0.5        (what cv::resize samples)
//   scale by s about the centre: x' = c + s·(x − c),  c = (W − 1)/2
//   mirror (horizontal flip):    x' = (W − 1) − x,  and label i becomes kLabelFlip[i]
// A label that leaves [−0.5, W − 0.5) × [−0.5, H − 0.5) becomes visibility 0
// with (0, 0) coordinates (COCO's "not labelled").
//
// Gamma: every 8-bit value v becomes 255·(v/255)^γ (γ < 1 brightens).

#include <array>
#include <vector>

#include <opencv2/core.hpp>

#include "core/skeleton.h"

namespace egocap::augment {

struct Keypoint {
  double x_px = 0, y_px = 0;
  Visibility visibility = Visibility::kNotLabelled;
};
using Keypoints = std::array<Keypoint, kNumLabels>;

struct GeometricJitter {
  double scale = 1;     ///< about the image centre, > 0
  bool mirror = false;  ///< horizontal flip with the left/right label swap
};

/// x' = A·x of a resize from `from` to `to` (per-axis factors).
cv::Matx23d resize_transform(cv::Size from, cv::Size to);
/// x' = A·x of scale-about-centre then mirror, in an image of size `size`.
cv::Matx23d jitter_transform(cv::Size size, const GeometricJitter& jitter);
/// b∘a (apply a first).
cv::Matx23d compose(const cv::Matx23d& b, const cv::Matx23d& a);

/// Moves labels by `transform` into an image of `size`; swaps left/right when
/// `mirrored`; labels that end outside become visibility 0.
Keypoints transform_keypoints(const Keypoints& in, const cv::Matx23d& transform, bool mirrored, cv::Size size);

/// Half-open column range [x0, x1) of one image row (empty when x0 >= x1).
struct RowSpan {
  int x0 = 0, x1 = 0;
};

/// Applies the jitter to an 8-bit image (bilinear, black outside) into `dst`
/// (dst must not alias src). Pure mirrors and the identity are exact; a scale is
/// separable bilinear with 1/256 px weights.
/// `nonzero_rows` (optional, one span per source row, or empty): the source
/// is 0 outside those spans (e.g. outside the fisheye image circle); output
/// pixels whose taps all fall there are written as 0 without being computed.
/// Same bytes as without it.
void apply_jitter(const cv::Mat& src, const GeometricJitter& jitter, cv::Mat& dst,
                  const std::vector<RowSpan>& nonzero_rows = {});

/// 256-entry gamma table.
std::array<uchar, 256> gamma_table(double gamma);

}  // namespace egocap::augment
