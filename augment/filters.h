#pragma once
// Guided filter with a single-channel guide (He, Sun, Tang 2013, Alg. 1):
//   mean_I = f(I), mean_p = f(p), cov = f(I·p) − mean_I·mean_p,
//   var = f(I²) − mean_I², a = cov / (var + eps), b = mean_p − a·mean_I,
//   q = f(a)·I + f(b),   f = normalised box filter of radius r,
// with f's borders reflected (cv::BORDER_REFLECT, the image is the whole
// input: a ROI view is not read beyond itself).
// I, p: CV_32F of the same size; q: CV_32F (reallocated if needed).
//
// Computed as cv::boxFilter does for float input: each box sum is a running
// sum in double of the float values (products I·p, I² rounded to float first,
// as cv::multiply gives them), times 1/(2r+1)² in double, rounded to float;
// a, b and q in float in the order above. So the result is cv::boxFilter's up
// to the summation order of those double sums (≈ 1e-16 relative, nearly
// always the same float). The four first-level sums run in one fused pass
// (vertical running sums, then horizontal running sums, then a and b per
// row), the two second-level ones in a second pass that writes q: ~3–4× less
// than six cv::boxFilter calls plus the products (measured). The horizontal
// running sums (one dependent chain of double adds per row and quantity) run
// for 4 rows side by side; every sum is still the same sequence of
// additions, so the result does not depend on that blocking.
// `p` may be the same Mat as `I` (self-guided): then f(I·p) = f(I²) and
// f(p) = f(I) are summed once.

#include <vector>

#include <opencv2/core.hpp>

namespace egocap::augment {

struct GuidedScratch {
  cv::Mat a, b;                ///< CV_32F: a and b of the filter
  std::vector<double> col;     ///< vertical running sums (4 rows × up to 4 quantities × width)
  std::vector<double> sums;    ///< window sums of those rows (same layout)
  std::vector<float> in, out;  ///< one source row entering / leaving the window
  std::vector<int> row_idx, col_idx;
};

void guided_filter_gray(const cv::Mat& guide, const cv::Mat& src, int radius, double eps, cv::Mat& dst,
                        GuidedScratch& scratch);

}  // namespace egocap::augment
