#include "storage/coco_rle.h"

#include <algorithm>

#include <opencv2/core.hpp>

#include "core/error.h"

namespace egocap::storage {

std::vector<uint32_t> rle_runs(const cv::Mat& mask) {
  if (mask.type() != CV_8U) throw JobError("rle_runs: expected a CV_8U mask");
  std::vector<uint32_t> runs;
  uint8_t current = 0;
  uint32_t run = 0;
  for (int x = 0; x < mask.cols; ++x)
    for (int y = 0; y < mask.rows; ++y) {
      const uint8_t v = mask.at<uint8_t>(y, x) ? 1 : 0;
      if (v != current) {
        runs.push_back(run);
        run = 0;
        current = v;
      }
      ++run;
    }
  runs.push_back(run);
  return runs;
}

std::string rle_counts_string(const std::vector<uint32_t>& runs) {
  std::string s;
  for (size_t i = 0; i < runs.size(); ++i) {
    int64_t x = runs[i];
    if (i > 2) x -= static_cast<int64_t>(runs[i - 2]);
    bool more = true;
    while (more) {
      int64_t g = x & 0x1f;
      x >>= 5;  // arithmetic shift: a negative x ends at -1
      more = (g & 0x10) ? x != -1 : x != 0;
      if (more) g |= 0x20;
      s.push_back(static_cast<char>(g + 48));
    }
  }
  return s;
}

nlohmann::json coco_rle_json(const cv::Mat& mask) {
  return {{"size", {mask.rows, mask.cols}}, {"counts", rle_counts_string(rle_runs(mask))}};
}

int64_t rle_area(const std::vector<uint32_t>& runs) {
  int64_t a = 0;
  for (size_t i = 1; i < runs.size(); i += 2) a += runs[i];
  return a;
}

cv::Rect mask_box(const cv::Mat& mask) {
  int x0 = mask.cols, y0 = mask.rows, x1 = -1, y1 = -1;
  for (int y = 0; y < mask.rows; ++y) {
    const uint8_t* row = mask.ptr<uint8_t>(y);
    for (int x = 0; x < mask.cols; ++x)
      if (row[x]) {
        x0 = std::min(x0, x), x1 = std::max(x1, x);
        y0 = std::min(y0, y), y1 = std::max(y1, y);
      }
  }
  return x1 < 0 ? cv::Rect() : cv::Rect(x0, y0, x1 - x0 + 1, y1 - y0 + 1);
}

}  // namespace egocap::storage
