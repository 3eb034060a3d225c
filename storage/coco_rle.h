#pragma once
// COCO's run-length encoding of a binary mask (the `segmentation` of an
// annotation when it is a mask rather than polygons), as the COCO data format
// documents it and pycocotools reads it:
//   runs: the mask read in column-major order (down the first column, then the
//         next), as alternating run lengths starting with a run of 0s (which
//         may be empty);
//   compressed "counts" string: each run length x_i is replaced by
//         x_i − x_{i−2} for i > 2, then written 5 bits at a time, least
//         significant group first, each group as one character 48 + g where
//         bit 0x20 of g says that more groups follow and, in the last group,
//         bit 0x10 is the sign (two's complement);
//   JSON: {"size": [height, width], "counts": "<string>"}.
// Area = the number of 1s.

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include <opencv2/core/types.hpp>

namespace cv {
class Mat;
}

namespace egocap::storage {

/// Run lengths of a CV_8U mask (nonzero = 1), column-major, starting with 0s.
std::vector<uint32_t> rle_runs(const cv::Mat& mask);
/// The compressed counts string of run lengths.
std::string rle_counts_string(const std::vector<uint32_t>& runs);
/// {"size": [h, w], "counts": string} of a CV_8U mask.
nlohmann::json coco_rle_json(const cv::Mat& mask);
/// The area (pixels that are 1) of a run-length encoding.
int64_t rle_area(const std::vector<uint32_t>& runs);
/// The smallest rectangle holding every nonzero pixel of a CV_8U mask (pixel
/// indices, OpenCV's x = column); empty (0 × 0) for an empty mask.
cv::Rect mask_box(const cv::Mat& mask);

}  // namespace egocap::storage
