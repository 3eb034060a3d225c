// The fused guided filter against its definition written on cv::boxFilter
// (six box filters, BORDER_REFLECT, the image is the whole input).
#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "augment/filters.h"

namespace egocap::augment {
namespace {

cv::Mat reference_guided(const cv::Mat& I, const cv::Mat& p, int r, double eps) {
  const cv::Size k(2 * r + 1, 2 * r + 1);
  const int border = cv::BORDER_REFLECT | cv::BORDER_ISOLATED;
  auto box = [&](const cv::Mat& m) {
    cv::Mat o;
    cv::boxFilter(m, o, CV_32F, k, cv::Point(-1, -1), true, border);
    return o;
  };
  const cv::Mat mi = box(I), mp = box(p), cip = box(I.mul(p)), cii = box(I.mul(I));
  cv::Mat a(I.size(), CV_32F), b(I.size(), CV_32F);
  const float e = float(eps);
  for (int y = 0; y < I.rows; ++y)
    for (int x = 0; x < I.cols; ++x) {
      const float m_i = mi.at<float>(y, x), m_p = mp.at<float>(y, x);
      const float var = cii.at<float>(y, x) - m_i * m_i;
      a.at<float>(y, x) = (cip.at<float>(y, x) - m_i * m_p) / (var + e);
      b.at<float>(y, x) = m_p - a.at<float>(y, x) * m_i;
    }
  const cv::Mat ma = box(a), mb = box(b);
  cv::Mat q(I.size(), CV_32F);
  for (int y = 0; y < I.rows; ++y)
    for (int x = 0; x < I.cols; ++x) q.at<float>(y, x) = ma.at<float>(y, x) * I.at<float>(y, x) + mb.at<float>(y, x);
  return q;
}

TEST(GuidedFilter, EqualsTheBoxFilterDefinition) {
  cv::RNG rng(3);
  int total = 0, differing = 0;
  for (const cv::Size size : {cv::Size(97, 61), cv::Size(3, 2), cv::Size(1, 9), cv::Size(40, 40)})
    for (int r : {1, 2, 6})
      for (bool self : {false, true}) {
        // a guide with edges and smooth parts (like the matte's normalised
        // difference or a log-luminance), inside a larger image (ROI view)
        cv::Mat big(size.height + 10, size.width + 10, CV_32F), pbig(big.size(), CV_32F);
        for (int y = 0; y < big.rows; ++y)
          for (int x = 0; x < big.cols; ++x) {
            big.at<float>(y, x) = (x > big.cols / 2 ? 0.9f : 0.1f) + 0.05f * float(rng.gaussian(1.0)) + 3.f;
            pbig.at<float>(y, x) = float(rng.uniform(0.0, 1.0));
          }
        const cv::Rect roi(5, 5, size.width, size.height);
        const cv::Mat I = big(roi), p = self ? I : pbig(roi);
        cv::Mat q;
        GuidedScratch s;
        guided_filter_gray(I, p, r, self ? 0.002 : 0.01, q, s);
        const cv::Mat ref = reference_guided(I, p, r, self ? 0.002 : 0.01);
        ASSERT_EQ(q.size(), size);
        // the same double box sums in another order: equal up to the last bit of a float
        EXPECT_LE(cv::norm(q, ref, cv::NORM_INF), 4e-6) << size << " r " << r << " self " << self;
        cv::Mat ne = q != ref;
        total += int(q.total()), differing += cv::countNonZero(ne);
      }
  std::printf("guided filter: %d of %d pixels differ from the cv::boxFilter definition\n", differing, total);
}

}  // namespace
}  // namespace egocap::augment
