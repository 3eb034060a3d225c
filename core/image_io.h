#pragma once
// Image files; pixels in cv::Mat, BGR(A) like the rest of OpenCV, 8 or 16 bit.
// PNG and JPEG use OpenCV's codecs (about twice as fast as OIIO's PNG path on
// these machines, measured); every other format (TIFF, EXR, ...) OpenImageIO.
// PNG compression defaults to level 1 (a 640×512 frame encodes at ~100/s at
// level 1, ~15/s at level 6, measured here), JPEG quality to 95. Writes are deterministic: the same
// pixels give the same bytes.

#include <filesystem>

#include <opencv2/core.hpp>

namespace egocap {

struct ImageWriteOptions {
  int png_compression = 1;  ///< 0..9
  int jpeg_quality = 95;    ///< 1..100
};

/// Reads an image; throws InputError naming the file when it cannot.
/// Grey images come back 1-channel, colour BGR(A).
cv::Mat read_image(const std::filesystem::path& path);
/// As read_image, decoding into `image`: a PNG or JPEG reuses its buffer when
/// its size and type already fit (else it is reallocated). For a process that
/// decodes many frames of one size (the viewer): fresh multi-MB buffers cost
/// their page faults, ~8 ms per 1280x1024 BGR frame on these VMs, a third of
/// the decode itself.
void read_image_into(const std::filesystem::path& path, cv::Mat& image);
/// Reads an image through OpenCV's codecs as cv::imread(path, imread_flags)
/// does (e.g. cv::IMREAD_GRAYSCALE), for any format OpenCV reads. A PNG's chunk
/// structure is checked before the codec sees it, so that a truncated or
/// corrupt file gives one InputError naming it, not libpng's own stderr line.
cv::Mat read_image_opencv(const std::filesystem::path& path, int imread_flags);
/// Whether `path`'s extension (any case) is one a camera's folder of stills
/// holds: .png .jpg .jpeg .bmp .tif .tiff (calibration images, numbered frames).
bool is_still_image_file(const std::filesystem::path& path);
/// Writes atomically (temporary file, then rename); format from the extension.
/// InputError for an image that cannot be encoded; JobError naming the file
/// when it cannot be written (a full disk), leaving no partial file.
void write_image(const std::filesystem::path& path, const cv::Mat& image,
                 const ImageWriteOptions& options = {});

}  // namespace egocap
