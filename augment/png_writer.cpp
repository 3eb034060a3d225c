#include "augment/png_writer.h"

#include <png.h>
#include <zlib.h>

#include <cctype>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <string>
#include <system_error>

#include "core/error.h"
#include "core/image_io.h"

namespace egocap::augment {

namespace {

struct Sink {
  std::vector<uint8_t>* bytes;
  char message[256];
};

extern "C" void sink_write(png_structp png, png_bytep data, png_size_t n) {
  Sink* s = static_cast<Sink*>(png_get_io_ptr(png));
  s->bytes->insert(s->bytes->end(), data, data + n);
}
extern "C" void sink_flush(png_structp) {}
extern "C" void sink_error(png_structp png, png_const_charp msg) {
  Sink* s = static_cast<Sink*>(png_get_error_ptr(png));
  std::snprintf(s->message, sizeof(s->message), "%s", msg ? msg : "libpng error");
  png_longjmp(png, 1);
}
extern "C" void sink_warning(png_structp, png_const_charp) {}

// Only trivially destructible locals between setjmp and the longjmp target
// (libpng reports errors by longjmp).
bool encode_rows(const cv::Mat& bgr, Sink& sink) {
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &sink, sink_error, sink_warning);
  if (!png) return false;
  png_infop info = png_create_info_struct(png);
  if (!info) {
    png_destroy_write_struct(&png, nullptr);
    return false;
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return false;
  }
  png_set_write_fn(png, &sink, sink_write, sink_flush);
  png_set_IHDR(png, info, static_cast<png_uint_32>(bgr.cols), static_cast<png_uint_32>(bgr.rows), 8,
               PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_compression_level(png, 1);
  png_set_compression_strategy(png, Z_RLE);
  png_set_filter(png, PNG_FILTER_TYPE_BASE, PNG_FILTER_SUB);
  png_write_info(png, info);
  png_set_bgr(png);
  for (int y = 0; y < bgr.rows; ++y) png_write_row(png, const_cast<png_bytep>(bgr.ptr<uint8_t>(y)));
  png_write_end(png, info);
  png_destroy_write_struct(&png, &info);
  return true;
}

}  // namespace

void encode_png_fast(const cv::Mat& bgr, std::vector<uint8_t>& bytes) {
  if (bgr.empty() || bgr.type() != CV_8UC3)
    throw_input_error("png", "expected a non-empty 8-bit BGR image, got type {} ({}x{})", bgr.type(), bgr.cols,
                      bgr.rows);
  bytes.clear();
  bytes.reserve(static_cast<size_t>(bgr.total()) * 3 / 2 + 1024);
  Sink sink{&bytes, {0}};
  if (!encode_rows(bgr, sink)) throw_input_error("png", "libpng could not encode the image: {}", sink.message);
}

void write_png_fast(const std::filesystem::path& path, const cv::Mat& bgr) {
  thread_local std::vector<uint8_t> bytes;
  encode_png_fast(bgr, bytes);
  const std::filesystem::path tmp = path.parent_path() / ("." + path.filename().string() + ".tmp");
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    if (!f) throw_input_error(path.string(), "cannot open '{}' for writing", tmp.string());
    f.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
    f.close();
    if (!f) throw_input_error(path.string(), "writing failed (disk full?)");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::filesystem::remove(tmp, ec);
    throw_input_error(path.string(), "cannot move the written file into place");
  }
}

void write_sample_image(const std::filesystem::path& path, const cv::Mat& bgr) {
  std::string ext = path.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".png" && bgr.type() == CV_8UC3) {
    write_png_fast(path, bgr);
    return;
  }
  ImageWriteOptions w;
  w.png_compression = 1;
  w.jpeg_quality = 95;
  write_image(path, bgr, w);
}

}  // namespace egocap::augment
