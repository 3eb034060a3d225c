#include "core/image_io.h"

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <OpenImageIO/imageio.h>
#include <zlib.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "core/json_io.h"
#include "core/text.h"

namespace egocap {
namespace {

// OIIO stores RGB(A); OpenCV works in BGR(A). Swap the first and third channel.
cv::Mat swap_red_blue(const cv::Mat& image) {
  if (image.channels() < 3) return image;
  cv::Mat out(image.size(), image.type());
  const int from_to_3[] = {0, 2, 1, 1, 2, 0};
  const int from_to_4[] = {0, 2, 1, 1, 2, 0, 3, 3};
  cv::mixChannels(&image, 1, &out, 1, image.channels() == 3 ? from_to_3 : from_to_4,
                  image.channels() == 3 ? 3 : 4);
  return out;
}

// PNG and JPEG go through OpenCV's codecs: measured on these 2-core machines,
// OIIO's PNG path decodes a 1280x1024 frame in ~116 ms against ~57 ms for
// cv::imread, and the RGB<->BGR copy comes on top. Every other format (TIFF,
// EXR, DPX, ...) goes through OpenImageIO.
bool is_png_or_jpeg(const std::filesystem::path& path) {
  const std::string ext = lower_extension(path);
  return ext == ".png" || ext == ".jpg" || ext == ".jpeg";
}

bool is_png(const std::filesystem::path& path) { return lower_extension(path) == ".png"; }

uint32_t big_endian_u32(const uint8_t* p) {
  return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) | (uint32_t{p[2]} << 8) | uint32_t{p[3]};
}

// OpenCV's PNG decoder gives libpng no error handler, so on a damaged file
// libpng prints its own line on stderr ("libpng error: Read Error") before
// imread returns nothing. The chunk structure is therefore checked first —
// signature, every chunk whole with the right CRC, IHDR first, IEND reached —
// and a damaged file refused with the workbench's message before libpng sees
// it. (Chunks that are whole and intact but carry bad compressed data would
// still reach libpng; only a faulty encoder writes those.)
void check_png_chunks(const std::vector<uint8_t>& bytes, const std::string& where) {
  static const uint8_t kSignature[8] = {0x89, 'P', 'N', 'G', 0x0D, 0x0A, 0x1A, 0x0A};
  if (bytes.size() < 8 || std::memcmp(bytes.data(), kSignature, 8) != 0)
    throw_input_error(where, "not a PNG file (no PNG signature in its first 8 bytes)");
  size_t at = 8;
  for (bool first = true;; first = false) {
    if (bytes.size() - at < 12)
      throw_input_error(where, "truncated PNG: the file ends after {} bytes, before its IEND chunk", bytes.size());
    const uint32_t length = big_endian_u32(bytes.data() + at);
    const char* type = reinterpret_cast<const char*>(bytes.data() + at + 4);
    const std::string name(type, 4);
    if (length > bytes.size() - at - 12)
      throw_input_error(where, "truncated PNG: its '{}' chunk at byte {} needs {} bytes, the file ends after {}",
                        name, at, uint64_t{length} + 12, bytes.size());
    const uLong crc = crc32(crc32(0L, Z_NULL, 0), bytes.data() + at + 4, length + 4);
    if (crc != big_endian_u32(bytes.data() + at + 8 + length))
      throw_input_error(where, "corrupt PNG: the CRC of its '{}' chunk at byte {} does not match", name, at);
    if (first && name != "IHDR") throw_input_error(where, "corrupt PNG: the first chunk is '{}', not IHDR", name);
    if (name == "IEND") return;
    at += 12 + length;
  }
}

// One read of the whole file (an istreambuf_iterator copy costs ~15 ms for a
// 3 MB frame; this ~0.2 ms, the CRCs ~0.5 ms, the decode ~60 ms).
void read_file_bytes_into(const std::filesystem::path& path, std::vector<uint8_t>& bytes) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  std::FILE* f = ec ? nullptr : std::fopen(path.c_str(), "rb");
  if (!f) throw_input_error(path.string(), "cannot read image: cannot open the file");
  bytes.resize(size);
  const size_t got = size ? std::fread(bytes.data(), 1, size, f) : 0;
  std::fclose(f);
  if (got != size) throw_input_error(path.string(), "cannot read image: read {} of its {} bytes", got, size);
}

std::vector<uint8_t> read_file_bytes(const std::filesystem::path& path) {
  std::vector<uint8_t> bytes;
  read_file_bytes_into(path, bytes);
  return bytes;
}

}  // namespace

cv::Mat read_image_opencv(const std::filesystem::path& path, int imread_flags) {
  if (!std::filesystem::is_regular_file(path)) throw_input_error(path.string(), "cannot read image: no such file");
  cv::Mat image;
  try {
    if (is_png(path)) {
      const std::vector<uint8_t> bytes = read_file_bytes(path);
      check_png_chunks(bytes, path.string());
      image = cv::imdecode(bytes, imread_flags);
    } else {
      image = cv::imread(path.string(), imread_flags);
    }
  } catch (const cv::Exception& e) {
    throw_input_error(path.string(), "corrupt or truncated image: {}", e.msg);
  }
  if (image.empty()) throw_input_error(path.string(), "corrupt, truncated or unsupported image");
  return image;
}

void read_image_into(const std::filesystem::path& path, cv::Mat& image) {
  if (!is_png_or_jpeg(path)) {
    image = read_image(path);
    return;
  }
  if (!std::filesystem::is_regular_file(path)) throw_input_error(path.string(), "cannot read image: no such file");
  // The file's bytes in a buffer kept per thread (same reason as `image`).
  thread_local std::vector<uint8_t> bytes;
  read_file_bytes_into(path, bytes);
  cv::Mat decoded;
  try {
    if (is_png(path)) check_png_chunks(bytes, path.string());
    decoded = cv::imdecode(bytes, cv::IMREAD_UNCHANGED, &image);
  } catch (const cv::Exception& e) {
    throw_input_error(path.string(), "corrupt or truncated image: {}", e.msg);
  }
  if (decoded.empty()) throw_input_error(path.string(), "corrupt, truncated or unsupported image");
}

cv::Mat read_image(const std::filesystem::path& path) {
  if (is_png_or_jpeg(path)) return read_image_opencv(path, cv::IMREAD_UNCHANGED);
  auto in = OIIO::ImageInput::open(path.string());
  if (!in) throw_input_error(path.string(), "cannot read image: {}", OIIO::geterror());
  const OIIO::ImageSpec& spec = in->spec();
  const bool sixteen = spec.format.size() > 1;
  const int depth = sixteen ? CV_16U : CV_8U;
  const int channels = std::min(spec.nchannels, 4);
  cv::Mat image(spec.height, spec.width, CV_MAKETYPE(depth, channels));
  if (!in->read_image(0, 0, 0, channels, sixteen ? OIIO::TypeDesc::UINT16 : OIIO::TypeDesc::UINT8,
                      image.data)) {
    throw_input_error(path.string(), "corrupt or truncated image: {}", in->geterror());
  }
  in->close();
  return swap_red_blue(image);
}

void write_image(const std::filesystem::path& path, const cv::Mat& image, const ImageWriteOptions& options) {
  if (image.empty()) throw_input_error(path.string(), "refusing to write an empty image");
  if (image.depth() != CV_8U && image.depth() != CV_16U)
    throw_input_error(path.string(), "only 8- and 16-bit images can be written (got depth {})", image.depth());
  if (path.has_parent_path()) std::filesystem::create_directories(path.parent_path());
  if (is_png_or_jpeg(path)) {
    // Encoded in memory and written by write_file_atomic: cv::imwrite does not
    // check the close of its file, so a full disk could leave a truncated
    // image that it reports as written.
    std::string ext = path.extension().string();
    for (auto& ch : ext) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    const std::vector<int> params = {cv::IMWRITE_PNG_COMPRESSION, options.png_compression,
                                     cv::IMWRITE_JPEG_QUALITY, options.jpeg_quality};
    std::vector<uchar> bytes;
    bool ok = false;
    try {
      ok = cv::imencode(ext, image, bytes, params);
    } catch (const cv::Exception& e) {
      throw_input_error(path.string(), "cannot encode image: {}", e.msg);
    }
    if (!ok) throw_input_error(path.string(), "cannot encode a {}x{} image of type {}", image.cols, image.rows, image.type());
    write_file_atomic(path, bytes.data(), bytes.size());
    return;
  }
  // Same extension on the temporary file: OIIO picks the format from it.
  const std::filesystem::path tmp =
      path.parent_path() / ("." + path.stem().string() + ".tmp" + path.extension().string());
  auto out = OIIO::ImageOutput::create(tmp.string());
  if (!out) throw_input_error(path.string(), "no image writer for this extension: {}", OIIO::geterror());
  const cv::Mat rgb = swap_red_blue(image.isContinuous() ? image : image.clone());
  const cv::Mat pixels = rgb.isContinuous() ? rgb : rgb.clone();
  OIIO::ImageSpec spec(image.cols, image.rows, image.channels(),
                       image.depth() == CV_16U ? OIIO::TypeDesc::UINT16 : OIIO::TypeDesc::UINT8);
  spec.attribute("png:compressionLevel", options.png_compression);
  // No "Compression" attribute: for TIFF it would select lossy JPEG compression.
  spec.attribute("CompressionQuality", options.jpeg_quality);
  // Reproducible bytes: no timestamps or software tags that change between runs.
  spec.erase_attribute("DateTime");
  std::error_code ec;
  if (!out->open(tmp.string(), spec) || !out->write_image(spec.format, pixels.data) || !out->close()) {
    std::filesystem::remove(tmp, ec);
    throw JobError(fmt::format("{}: cannot write image: {} (disk full?)", path.string(), out->geterror()));
  }
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    throw JobError(fmt::format("{}: cannot move '{}' into place: {}", path.string(), tmp.string(), ec.message()));
  }
}

bool is_still_image_file(const std::filesystem::path& path) {
  const std::string ext = lower_extension(path);
  return ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".bmp" || ext == ".tif" || ext == ".tiff";
}

}  // namespace egocap
