#include "exports/record_files.h"

#include <cerrno>
#include <cstring>

#include <fmt/format.h>
#include <opencv2/core.hpp>

#include "core/error.h"
#include "core/frame_source.h"
#include "core/image_io.h"
#include "core/png_codec.h"
#include "storage/atomic_file.h"

namespace egocap::exports {

namespace {
std::string clean(const std::string& s) {
  std::string out = s;
  for (char& c : out)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-')) c = '-';
  return out;
}
}  // namespace

std::string record_stem(const storage::ExportRecord& record) {
  const auto& r = record.image.first;
  const std::string cam = record.mirrored ? r.camera_name + "_from_" + r.image_camera_name : r.camera_name;
  return fmt::format("{}__{}__{}__{:06d}", clean(r.session), clean(r.sequence), clean(cam), r.frame_index);
}

std::pair<int, int> record_image_size(const storage::ExportRecord& record) {
  const auto& r = record.image.first;
  if (r.image_width_px > 0 && r.image_height_px > 0) return {r.image_width_px, r.image_height_px};
  if (record.camera && record.camera->model)
    return {image_width(*record.camera->model), image_height(*record.camera->model)};
  const cv::Mat im = read_frame(record.image_file());
  return {im.cols, im.rows};
}

bool is_video_frame(const storage::ExportRecord& record) {
  return parse_frame_path(record.image_file()).video_frame.has_value();
}

std::string image_extension(const storage::ExportRecord& record) {
  if (is_video_frame(record)) return ".png";
  const std::string ext = std::filesystem::path(record.image.first.image_path).extension().string();
  return ext.empty() ? ".png" : ext;
}

void create_folder(const std::filesystem::path& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw JobError(fmt::format("{}: cannot create the folder: {}", dir.string(), ec.message()));
}

bool place_image(const storage::ExportRecord& record, const std::filesystem::path& dest, storage::RecentFrameReader& frames,
                 ImageWriterPool* writer) {
  std::error_code ec;
  if (std::filesystem::exists(std::filesystem::symlink_status(dest, ec))) return false;
  create_folder(dest.parent_path());
  const auto write = [&](cv::Mat image) {  // atomic either way
    if (writer) writer->put(dest, std::move(image));
    else write_image_fast(dest, image);
  };
  if (record.mirrored) {
    cv::Mat flipped;
    cv::flip(frames.read(record.image_file()), flipped, 1);
    write(std::move(flipped));
    return true;
  }
  if (is_video_frame(record)) {
    write(frames.read(record.image_file()));  // no file to link to
    return true;
  }
  const std::filesystem::path tmp = dest.string() + ".tmp";
  std::filesystem::remove(tmp, ec);
  std::filesystem::create_symlink(std::filesystem::absolute(record.image_file()), tmp, ec);
  if (ec) throw JobError(fmt::format("{}: cannot create a link: {}", dest.string(), ec.message()));
  storage::publish_temporary(tmp, dest);
  return true;
}

}  // namespace egocap::exports
