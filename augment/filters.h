#pragma once
// Guided filter with a single-channel guide (He, Sun, Tang 2013, Alg. 1),
// written on cv::boxFilter so that it reuses caller-owned scratch buffers and
// costs six box filters (ximgproc's colour-guided version cost ~10× more per
// matte on 640×512 frames).
//   mean_I = f(I), mean_p = f(p), cov = f(I·p) − mean_I·mean_p,
//   var = f(I²) − mean_I², a = cov / (var + eps), b = mean_p − a·mean_I,
//   q = f(a)·I + f(b),   f = normalised box filter of radius r.
// I, p: CV_32F of the same size; q: CV_32F (reallocated if needed).

#include <opencv2/core.hpp>

namespace egocap::augment {

struct GuidedScratch {
  cv::Mat mean_i, mean_p, corr_ip, corr_ii, tmp;
};

void guided_filter_gray(const cv::Mat& guide, const cv::Mat& src, int radius, double eps, cv::Mat& dst,
                        GuidedScratch& scratch);

}  // namespace egocap::augment
