#include "core/png_codec.h"

#include <libdeflate.h>

#include <cctype>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <string>
#include <system_error>
#include <algorithm>

#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/image_io.h"
#include "core/json_io.h"
#include "core/text.h"

namespace egocap {

namespace {

constexpr uint8_t kSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};

void put_u32(uint8_t* p, uint32_t v) {
  p[0] = uint8_t(v >> 24), p[1] = uint8_t(v >> 16), p[2] = uint8_t(v >> 8), p[3] = uint8_t(v);
}
uint32_t get_u32(const uint8_t* p) {
  return uint32_t(p[0]) << 24 | uint32_t(p[1]) << 16 | uint32_t(p[2]) << 8 | uint32_t(p[3]);
}

// Chunk at p: length, type, data already in place; writes both and the CRC
// (over type and data). Returns the chunk's total size.
size_t finish_chunk(uint8_t* p, const char type[4], size_t length) {
  put_u32(p, static_cast<uint32_t>(length));
  std::memcpy(p + 4, type, 4);
  put_u32(p + 8 + length, libdeflate_crc32(0, p + 4, length + 4));
  return length + 12;
}

struct DecompressorDeleter {
  void operator()(libdeflate_decompressor* d) const { libdeflate_free_decompressor(d); }
};

libdeflate_decompressor* decompressor() {
  thread_local std::unique_ptr<libdeflate_decompressor, DecompressorDeleter> d(libdeflate_alloc_decompressor());
  if (!d) throw std::bad_alloc();
  return d.get();
}

inline uint8_t paeth(int a, int b, int c) {
  const int p = a + b - c;
  const int pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
  return static_cast<uint8_t>(pa <= pb && pa <= pc ? a : (pb <= pc ? b : c));
}

// Reverses one row's filter in place; `prior` is the reconstructed previous
// row (zeros for the first). Returns false for an unknown filter type.
template <int bpp>
bool unfilter_row(int type, uint8_t* r, const uint8_t* prior, size_t n) {
  switch (type) {
    case 0:
      return true;
    case 1:
      for (size_t i = bpp; i < n; ++i) r[i] = uint8_t(r[i] + r[i - bpp]);
      return true;
    case 2:
      for (size_t i = 0; i < n; ++i) r[i] = uint8_t(r[i] + prior[i]);
      return true;
    case 3:
      for (size_t i = 0; i < bpp && i < n; ++i) r[i] = uint8_t(r[i] + (prior[i] >> 1));
      for (size_t i = bpp; i < n; ++i) r[i] = uint8_t(r[i] + ((r[i - bpp] + prior[i]) >> 1));
      return true;
    case 4:
      for (size_t i = 0; i < bpp && i < n; ++i) r[i] = uint8_t(r[i] + prior[i]);
      for (size_t i = bpp; i < n; ++i) r[i] = uint8_t(r[i] + paeth(r[i - bpp], prior[i], prior[i - bpp]));
      return true;
    default:
      return false;
  }
}

// RGB rows straight into BGR: reverses one row's filter (type T) from the
// filtered RGB bytes `src` into `dst` in BGR order; `prior` is the previous
// reconstructed BGR row (zeros for the first). PNG's filters work byte by byte
// with the left pixel, the pixel above and the one above-left, so they commute
// with swapping channels. The left and above-left pixels stay in registers
// (no store-to-load chain through `dst`).
template <int T>
void unfilter_rgb_to_bgr(const uint8_t* src, uint8_t* dst, const uint8_t* prior, int width) {
  int l0 = 0, l1 = 0, l2 = 0, ul0 = 0, ul1 = 0, ul2 = 0;
  for (int x = 0; x < width; ++x, src += 3, dst += 3, prior += 3) {
    const int u0 = prior[0], u1 = prior[1], u2 = prior[2];
    int p0 = 0, p1 = 0, p2 = 0;
    if constexpr (T == 1) p0 = l0, p1 = l1, p2 = l2;
    if constexpr (T == 2) p0 = u0, p1 = u1, p2 = u2;
    if constexpr (T == 3) p0 = (l0 + u0) >> 1, p1 = (l1 + u1) >> 1, p2 = (l2 + u2) >> 1;
    if constexpr (T == 4) p0 = paeth(l0, u0, ul0), p1 = paeth(l1, u1, ul1), p2 = paeth(l2, u2, ul2);
    l0 = static_cast<uint8_t>(src[2] + p0), l1 = static_cast<uint8_t>(src[1] + p1), l2 = static_cast<uint8_t>(src[0] + p2);
    dst[0] = static_cast<uint8_t>(l0), dst[1] = static_cast<uint8_t>(l1), dst[2] = static_cast<uint8_t>(l2);
    if constexpr (T == 4) ul0 = u0, ul1 = u1, ul2 = u2;
  }
}

bool unfilter_rgb_to_bgr(int type, const uint8_t* src, uint8_t* dst, const uint8_t* prior, int width) {
  switch (type) {
    case 0: unfilter_rgb_to_bgr<0>(src, dst, prior, width); return true;
    case 1: unfilter_rgb_to_bgr<1>(src, dst, prior, width); return true;
    case 2: unfilter_rgb_to_bgr<2>(src, dst, prior, width); return true;
    case 3: unfilter_rgb_to_bgr<3>(src, dst, prior, width); return true;
    case 4: unfilter_rgb_to_bgr<4>(src, dst, prior, width); return true;
    default: return false;
  }
}

bool unfilter_row(int bpp, int type, uint8_t* r, const uint8_t* prior, size_t n) {
  switch (bpp) {
    case 1: return unfilter_row<1>(type, r, prior, n);
    case 3: return unfilter_row<3>(type, r, prior, n);
    default: return unfilter_row<4>(type, r, prior, n);
  }
}


struct CompressorDeleter {
  void operator()(libdeflate_compressor* c) const { libdeflate_free_compressor(c); }
};
// Level 1: the fastest of libdeflate's levels (greedy matching with a hash
// table), which still beats zlib's level 1 in size and time.
libdeflate_compressor* compressor() {
  thread_local std::unique_ptr<libdeflate_compressor, CompressorDeleter> c(libdeflate_alloc_compressor(1));
  if (!c) throw std::bad_alloc();
  return c.get();
}

}  // namespace

void encode_png_fast(const cv::Mat& bgr, std::vector<uint8_t>& bytes) {
  if (bgr.empty() || bgr.type() != CV_8UC3)
    throw_input_error("png", "expected a non-empty 8-bit BGR image, got type {} ({}x{})", bgr.type(), bgr.cols,
                      bgr.rows);
  const int W = bgr.cols, H = bgr.rows;
  const size_t stride = 1 + 3 * static_cast<size_t>(W);
  // The filtered scanlines: type byte 1 (Sub), then RGB differences to the pixel on the left.
  thread_local std::vector<uint8_t> rows, rgb, buffer;
  rows.resize(stride * static_cast<size_t>(H));
  rgb.resize(3 * static_cast<size_t>(W));
  const int n = 3 * W;
  for (int y = 0; y < H; ++y) {
    // BGR → RGB (OpenCV's SIMD swap), then the Sub differences (a plain, vectorisable loop)
    cv::Mat rgb_row(1, W, CV_8UC3, rgb.data());
    cv::cvtColor(bgr.row(y), rgb_row, cv::COLOR_BGR2RGB);
    const uint8_t* s = rgb.data();
    uint8_t* o = rows.data() + stride * static_cast<size_t>(y);
    o[0] = 1;
    o[1] = s[0], o[2] = s[1], o[3] = s[2];
    uint8_t* d = o + 1;
    for (int i = 3; i < n; ++i) d[i] = uint8_t(s[i] - s[i - 3]);
  }
  libdeflate_compressor* c = compressor();
  const size_t bound = libdeflate_zlib_compress_bound(c, rows.size());
  if (buffer.size() < 8 + 25 + 12 + bound + 12 + 8) buffer.resize(8 + 25 + 12 + bound + 12 + 8);
  uint8_t* p = buffer.data();
  std::memcpy(p, kSignature, 8);
  size_t at = 8;
  uint8_t* ihdr = p + at + 8;
  put_u32(ihdr, static_cast<uint32_t>(W));
  put_u32(ihdr + 4, static_cast<uint32_t>(H));
  ihdr[8] = 8, ihdr[9] = 2, ihdr[10] = 0, ihdr[11] = 0, ihdr[12] = 0;  // 8-bit RGB, deflate, adaptive, no interlace
  at += finish_chunk(p + at, "IHDR", 13);
  const size_t z = libdeflate_zlib_compress(c, rows.data(), rows.size(), p + at + 8, bound);
  if (z == 0) throw JobError("png: libdeflate could not compress the image");
  at += finish_chunk(p + at, "IDAT", z);
  at += finish_chunk(p + at, "IEND", 0);
  bytes.assign(p, p + at);
}

bool decode_png_fast(const uint8_t* data, size_t size, cv::Mat& out, const std::string& where) {
  if (size < 8 + 25 || std::memcmp(data, kSignature, 8) != 0) return false;
  if (get_u32(data + 8) != 13 || std::memcmp(data + 12, "IHDR", 4) != 0) return false;
  const uint8_t* h = data + 16;
  const uint32_t W = get_u32(h), H = get_u32(h + 4);
  const int depth = h[8], colour = h[9];
  if (depth != 8 || h[10] != 0 || h[11] != 0 || h[12] != 0) return false;  // 8-bit, non-interlaced only
  int channels = 0;
  if (colour == 0) channels = 1;
  else if (colour == 2) channels = 3;
  else if (colour == 6) channels = 4;
  else return false;  // palette, grey+alpha: cv::imread's conversions
  if (W == 0 || H == 0 || W > (1u << 15) || H > (1u << 15)) return false;
  thread_local std::vector<uint8_t> idat;
  idat.clear();
  size_t at = 8;
  bool ended = false;
  while (!ended) {
    if (at + 12 > size) throw_input_error(where, "truncated PNG (chunk header past the end of the file)");
    const uint32_t len = get_u32(data + at);
    if (len > size - at - 12) throw_input_error(where, "truncated PNG (chunk of {} bytes past the end)", len);
    const uint8_t* type = data + at + 4;
    if (libdeflate_crc32(0, type, len + 4) != get_u32(data + at + 8 + len))
      throw_input_error(where, "corrupt PNG (CRC mismatch in a '{:.4s}' chunk)", reinterpret_cast<const char*>(type));
    if (!std::memcmp(type, "IDAT", 4)) {
      idat.insert(idat.end(), type + 4, type + 4 + len);
    } else if (!std::memcmp(type, "IEND", 4)) {
      ended = true;
    } else if (!std::memcmp(type, "tRNS", 4)) {
      return false;  // cv::imread turns a tRNS key colour into an alpha channel
    } else if (!(type[0] & 0x20) && std::memcmp(type, "IHDR", 4) && std::memcmp(type, "PLTE", 4)) {
      return false;  // an unknown critical chunk
    }
    at += 12 + len;
  }
  const size_t stride = 1 + static_cast<size_t>(W) * channels;
  thread_local std::vector<uint8_t> raw, zeros;
  raw.resize(stride * H);
  size_t actual = 0;
  if (libdeflate_zlib_decompress(decompressor(), idat.data(), idat.size(), raw.data(), raw.size(), &actual) !=
          LIBDEFLATE_SUCCESS ||
      actual != raw.size())
    throw_input_error(where, "corrupt or truncated PNG (the image data does not inflate to {}x{} pixels)", W, H);
  zeros.assign(stride, 0);
  if (channels == 3) {  // the common case: unfiltered straight into BGR (one pass)
    out.create(static_cast<int>(H), static_cast<int>(W), CV_8UC3);
    for (uint32_t y = 0; y < H; ++y) {
      const uint8_t* r = raw.data() + stride * y;
      const uint8_t* prior = y ? out.ptr<uint8_t>(static_cast<int>(y) - 1) : zeros.data();
      if (!unfilter_rgb_to_bgr(r[0], r + 1, out.ptr<uint8_t>(static_cast<int>(y)), prior, static_cast<int>(W)))
        throw_input_error(where, "corrupt PNG (row {} has filter type {})", y, r[0]);
    }
    return true;
  }
  const size_t n = stride - 1;
  for (uint32_t y = 0; y < H; ++y) {
    uint8_t* r = raw.data() + stride * y;
    const uint8_t* prior = y ? r - stride + 1 : zeros.data();
    if (!unfilter_row(channels, r[0], r + 1, prior, n))
      throw_input_error(where, "corrupt PNG (row {} has filter type {})", y, r[0]);
  }
  out.create(static_cast<int>(H), static_cast<int>(W), CV_8UC(channels));
  // View of the unfiltered rows (each after its filter byte) in the file's channel order.
  const cv::Mat rows(static_cast<int>(H), static_cast<int>(W), CV_8UC(channels), raw.data() + 1, stride);
  if (channels == 3)
    cv::cvtColor(rows, out, cv::COLOR_RGB2BGR);
  else if (channels == 4)
    cv::cvtColor(rows, out, cv::COLOR_RGBA2BGRA);
  else
    rows.copyTo(out);
  return true;
}

cv::Mat read_image_fast(const std::filesystem::path& path) {
  const std::string ext = lower_extension(path);
  if (ext != ".png") return read_image(path);
  thread_local std::vector<uint8_t> bytes;
  {
    std::FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) return read_image(path);  // its message names the problem
    std::fseek(f, 0, SEEK_END);
    const long n = std::ftell(f);
    std::fseek(f, 0, SEEK_SET);
    bytes.resize(n > 0 ? static_cast<size_t>(n) : 0);
    const size_t got = bytes.empty() ? 0 : std::fread(bytes.data(), 1, bytes.size(), f);
    std::fclose(f);
    if (n <= 0 || got != bytes.size()) return read_image(path);
  }
  cv::Mat image;
  if (decode_png_fast(bytes.data(), bytes.size(), image, path.string())) return image;
  return read_image(path);
}

void write_png_fast(const std::filesystem::path& path, const cv::Mat& bgr) {
  thread_local std::vector<uint8_t> bytes;
  encode_png_fast(bgr, bytes);
  write_file_atomic(path, bytes.data(), bytes.size());
}

void write_image_fast(const std::filesystem::path& path, const cv::Mat& bgr) {
  const std::string ext = lower_extension(path);
  if (ext == ".png" && bgr.type() == CV_8UC3) {
    write_png_fast(path, bgr);
    return;
  }
  ImageWriteOptions w;
  w.png_compression = 1;
  w.jpeg_quality = 95;
  write_image(path, bgr, w);
}

}  // namespace egocap
