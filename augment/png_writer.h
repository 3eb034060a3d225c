#pragma once
// Fast lossless PNG input and output for augmentation, on libdeflate.
//
// Output: an ordinary 8-bit RGB PNG, every row with the "Sub" filter, the
// filtered rows compressed the way zlib's Z_RLE strategy does (literals and
// runs of the previous byte, 3–258 long, i.e. matches at distance 1 only;
// dynamic Huffman blocks of ≤ 16383 symbols, zlib's block size at memLevel 8).
// These are exactly the settings of cv::imwrite's PNG defaults in OpenCV 4.6
// (Sub filter, zlib level 1, Z_RLE; bench/augment_baseline.py uses those
// defaults): the files are the same size within ~0.2 % (bench/augment.sh
// prints both), written ~3× faster than zlib does by a coder that does only what Z_RLE needs
// (no hash chains; run starts found 16 bytes at a time). Any reader (zlib,
// libdeflate, OpenCV, OIIO, PIL) decodes exactly the same pixels.
//
// Input: read_png_fast decodes 8-bit, non-interlaced grey / grey+alpha / RGB /
// RGBA PNGs (all five row filters; RGB rows unfiltered straight into BGR) with
// libdeflate's inflate (~2–3× zlib's) and checks every chunk's CRC; anything
// else (16-bit, palette, interlaced, other formats) goes through core's
// read_image. The pixels are exactly
// those of cv::imread (tests/augment/png_codec_test.cpp).

#include <cstdint>
#include <filesystem>
#include <vector>

#include <opencv2/core.hpp>

namespace egocap::augment {

/// Encodes a BGR 8-bit image as PNG (RGB, filter Sub, RLE deflate as above).
/// Deterministic: the same pixels give the same bytes.
void encode_png_fast(const cv::Mat& bgr, std::vector<uint8_t>& bytes);

/// Writes `bgr` as PNG to `path` atomically (core's write_file_atomic:
/// temporary file in the same folder, then rename). JobError naming the file
/// when it cannot be written (a full disk); no partial file is left.
void write_png_fast(const std::filesystem::path& path, const cv::Mat& bgr);

/// Writes a sample image: ".png" through write_png_fast, anything else through
/// core's write_image (JPEG at quality 95).
void write_sample_image(const std::filesystem::path& path, const cv::Mat& bgr);

/// Decodes PNG bytes of the fast-path kinds above into `out` (CV_8UC1, CV_8UC2,
/// CV_8UC3 BGR or CV_8UC4 BGRA, as cv::IMREAD_UNCHANGED gives). Returns false
/// (out untouched) when the stream is not one of those kinds; InputError
/// naming `where` when it is one but is corrupt or truncated.
bool decode_png_fast(const uint8_t* data, size_t size, cv::Mat& out, const std::string& where);

/// Reads an image file: PNGs of the fast-path kinds through decode_png_fast,
/// everything else through core's read_image (same pixels either way).
cv::Mat read_image_fast(const std::filesystem::path& path);

}  // namespace egocap::augment
