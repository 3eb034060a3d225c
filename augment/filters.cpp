#include "augment/filters.h"

#include <opencv2/imgproc.hpp>

namespace egocap::augment {

void guided_filter_gray(const cv::Mat& I, const cv::Mat& p, int r, double eps, cv::Mat& q, GuidedScratch& s) {
  CV_Assert(I.type() == CV_32F && p.type() == CV_32F && I.size() == p.size());
  const cv::Size k(2 * r + 1, 2 * r + 1);
  // ISOLATED: a ROI view must not read its parent beyond the ROI
  const int border = cv::BORDER_REFLECT | cv::BORDER_ISOLATED;
  cv::boxFilter(I, s.mean_i, CV_32F, k, cv::Point(-1, -1), true, border);
  cv::boxFilter(p, s.mean_p, CV_32F, k, cv::Point(-1, -1), true, border);
  cv::multiply(I, p, s.tmp);
  cv::boxFilter(s.tmp, s.corr_ip, CV_32F, k, cv::Point(-1, -1), true, border);
  cv::multiply(I, I, s.tmp);
  cv::boxFilter(s.tmp, s.corr_ii, CV_32F, k, cv::Point(-1, -1), true, border);
  // a -> corr_ip, b -> mean_p (in place)
  const float e = static_cast<float>(eps);
  for (int y = 0; y < I.rows; ++y) {
    const float* mi = s.mean_i.ptr<float>(y);
    float* mp = s.mean_p.ptr<float>(y);
    float* cip = s.corr_ip.ptr<float>(y);
    const float* cii = s.corr_ii.ptr<float>(y);
    for (int x = 0; x < I.cols; ++x) {
      const float var = cii[x] - mi[x] * mi[x];
      const float a = (cip[x] - mi[x] * mp[x]) / (var + e);
      cip[x] = a;
      mp[x] = mp[x] - a * mi[x];
    }
  }
  cv::boxFilter(s.corr_ip, s.mean_i, CV_32F, k, cv::Point(-1, -1), true, border);  // mean_a
  cv::boxFilter(s.mean_p, s.corr_ii, CV_32F, k, cv::Point(-1, -1), true, border);  // mean_b
  q.create(I.size(), CV_32F);
  for (int y = 0; y < I.rows; ++y) {
    const float* ma = s.mean_i.ptr<float>(y);
    const float* mb = s.corr_ii.ptr<float>(y);
    const float* g = I.ptr<float>(y);
    float* o = q.ptr<float>(y);
    for (int x = 0; x < I.cols; ++x) o[x] = ma[x] * g[x] + mb[x];
  }
}

}  // namespace egocap::augment
