#pragma once
// Sub-pixel image sampling shared by the detectors (AprilGrid edge fits,
// guided checkerboard corners). Pixels are OpenCV's (centre of the top-left
// pixel at (0, 0)).

#include <cstdint>
#include <optional>

#include <opencv2/core.hpp>

namespace egocap::capture {

/// Bilinear grey value at (x, y) (OpenCV pixel centres); nullopt when the
/// 2×2 neighbourhood leaves the image.
inline std::optional<double> bilinear(const cv::Mat& grey, double x, double y) {
  if (!(x >= 0 && y >= 0 && x < grey.cols - 1 && y < grey.rows - 1)) return std::nullopt;
  const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
  const double fx = x - x0, fy = y - y0;
  const uint8_t* r0 = grey.ptr<uint8_t>(y0) + x0;
  const uint8_t* r1 = grey.ptr<uint8_t>(y0 + 1) + x0;
  return (1 - fy) * ((1 - fx) * r0[0] + fx * r0[1]) + fy * ((1 - fx) * r1[0] + fx * r1[1]);
}

}  // namespace egocap::capture
