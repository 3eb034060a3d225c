#pragma once
// Fast lossless PNG output for augmented samples, through libpng directly.
//
// OpenCV's PNG encoder (core's write_image) lets libpng try all five row
// filters on every row (adaptive filtering) and uses zlib's default strategy.
// For training samples (photographic, noisy textures) a fixed "Sub" filter with
// zlib level 1 and the Z_RLE strategy is ~2.2× faster to encode and gives
// files ~10 % smaller (measured on 640×512 samples: 7.2 ms / 181 kB against
// 16.1 ms / 200 kB; see bench/augment.sh). The file is an ordinary 8-bit RGB
// PNG: any reader (OpenCV, OIIO, PIL) decodes exactly the same pixels.

#include <cstdint>
#include <filesystem>
#include <vector>

#include <opencv2/core.hpp>

namespace egocap::augment {

/// Encodes a BGR 8-bit image as PNG (RGB, filter Sub, zlib level 1, Z_RLE).
/// Deterministic: the same pixels give the same bytes.
void encode_png_fast(const cv::Mat& bgr, std::vector<uint8_t>& bytes);

/// Writes `bgr` as PNG to `path` atomically (temporary file in the same folder,
/// then rename). InputError naming the file when it cannot be written.
void write_png_fast(const std::filesystem::path& path, const cv::Mat& bgr);

/// Writes a sample image: ".png" through write_png_fast, anything else through
/// core's write_image (JPEG at quality 95).
void write_sample_image(const std::filesystem::path& path, const cv::Mat& bgr);

}  // namespace egocap::augment
