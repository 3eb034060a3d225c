#pragma once
// Fast lossless PNG input and output (augmented samples, the viewer, the
// exports), on libdeflate.
//
// Output: an ordinary 8-bit RGB PNG, every row with the "Sub" filter (the
// filter cv::imwrite's PNG defaults pick in OpenCV 4.6), the filtered rows
// compressed by libdeflate at level 1. Any reader (zlib, libdeflate, OpenCV,
// OIIO, PIL) decodes exactly the same pixels. (Until issue 17 the rows were
// compressed by a coder of our own that did what zlib's Z_RLE strategy does,
// ~2× faster and ~4 % smaller; an entropy coder that nobody else tests or
// fuzzes is not worth that. bench/augment.sh prints the sizes and times.)
//
// Input: decode_png_fast decodes 8-bit, non-interlaced grey / RGB / RGBA PNGs
// (all five row filters; RGB rows unfiltered straight into BGR) with
// libdeflate's inflate (~2–3× zlib's) and checks every chunk's CRC; anything
// else (16-bit, palette, grey+alpha, interlaced, other formats) goes through
// core's read_image. The pixels are exactly those of cv::imread
// (tests/augment/png_codec_test.cpp; the decoder is fuzzed, fuzz/).

#include <cstdint>
#include <filesystem>
#include <vector>

#include <opencv2/core.hpp>

namespace egocap {

/// Encodes a BGR 8-bit image as PNG (RGB, filter Sub, libdeflate level 1).
/// Deterministic: the same pixels give the same bytes.
void encode_png_fast(const cv::Mat& bgr, std::vector<uint8_t>& bytes);

/// Writes `bgr` as PNG to `path` atomically (core's write_file_atomic:
/// temporary file in the same folder, then rename). JobError naming the file
/// when it cannot be written (a full disk); no partial file is left.
void write_png_fast(const std::filesystem::path& path, const cv::Mat& bgr);

/// Writes an image by its extension: a BGR ".png" through write_png_fast,
/// anything else through write_image (JPEG at quality 95).
void write_image_fast(const std::filesystem::path& path, const cv::Mat& bgr);

/// Decodes PNG bytes of the fast-path kinds above into `out` (CV_8UC1, CV_8UC2,
/// CV_8UC3 BGR or CV_8UC4 BGRA, as cv::IMREAD_UNCHANGED gives). Returns false
/// (out untouched) when the stream is not one of those kinds; InputError
/// naming `where` when it is one but is corrupt or truncated.
bool decode_png_fast(const uint8_t* data, size_t size, cv::Mat& out, const std::string& where);

/// Reads an image file: PNGs of the fast-path kinds through decode_png_fast,
/// everything else through core's read_image (same pixels either way).
cv::Mat read_image_fast(const std::filesystem::path& path);

}  // namespace egocap
