#include "core/image_io.h"

#include <OpenImageIO/imageio.h>

#include <opencv2/core.hpp>

#include "core/error.h"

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

}  // namespace

cv::Mat read_image(const std::filesystem::path& path) {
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
  spec.attribute("Compression", "jpeg:" + std::to_string(options.jpeg_quality));
  spec.attribute("CompressionQuality", options.jpeg_quality);
  // Reproducible bytes: no timestamps or software tags that change between runs.
  spec.erase_attribute("DateTime");
  if (!out->open(tmp.string(), spec) || !out->write_image(spec.format, pixels.data) || !out->close()) {
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    throw_input_error(path.string(), "cannot write image: {}", out->geterror());
  }
  std::filesystem::rename(tmp, path);
}

}  // namespace egocap
