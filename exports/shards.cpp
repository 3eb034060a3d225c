#include "exports/shards.h"

#include <archive.h>
#include <archive_entry.h>

#include <cctype>
#include <chrono>
#include <cmath>
#include <cerrno>
#include <cstring>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/camera_io.h"
#include "core/error.h"
#include "core/frame_source.h"
#include "core/json_io.h"
#include "core/log.h"
#include "core/skeleton.h"
#include "exports/record_files.h"
#include "storage/atomic_file.h"

namespace egocap::exports {

void ShardOptions::validate(const std::string& where) const {
  if (out_dir.empty()) throw_input_error(where, "out_dir: empty");
  if (shard_bytes < 1) throw_input_error(where, "shards: expected a size >= 1 byte");
}

std::string ShardSummary::brief() const {
  return fmt::format(
      "export shards: {} samples, {} shards written ({:.1f} MB in {:.2f} s, {:.0f} MB/s), {} kept from an earlier run, "
      "{} images skipped",
      samples, shards_written, bytes_written / 1e6, write_seconds,
      write_seconds > 0 ? bytes_written / 1e6 / write_seconds : 0.0, shards_resumed, skipped_images);
}

uint64_t parse_byte_size(const std::string& text, const std::string& where) {
  std::string t = text;
  for (const char* suffix : {"iB", "B"})
    if (t.size() > std::strlen(suffix) && t.ends_with(suffix)) {
      t.resize(t.size() - std::strlen(suffix));
      break;
    }
  double mult = 1;
  if (!t.empty()) {
    const char c = static_cast<char>(std::toupper(static_cast<unsigned char>(t.back())));
    const std::string units = "KMGT";
    if (const auto p = units.find(c); p != std::string::npos) {
      mult = std::pow(1024.0, static_cast<double>(p + 1));
      t.pop_back();
    }
  }
  size_t used = 0;
  double v = -1;
  try {
    v = std::stod(t, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (t.empty() || used != t.size() || !(v > 0) || !(v * mult >= 1 && v * mult < 0x1p62))
    throw_input_error(where, "expected a size such as 1G, 500M, 64K or a number of bytes, got '{}'", text);
  return static_cast<uint64_t>(v * mult);
}

namespace {

/// One sample planned into a shard.
struct Planned {
  std::string key;
  std::string ext;             ///< without the dot
  std::filesystem::path source;
  bool mirrored = false;
  bool video_frame = false;    ///< source is "<video>#<frame>": decoded and encoded as PNG
  std::string json;            ///< the sample's record
  uint64_t estimate = 0;       ///< tar bytes, estimated
  storage::ExportRecord record;  ///< kept for the mask (only with a matte)
};

uint64_t tar_member_bytes(uint64_t size) { return 512 + (size + 511) / 512 * 512; }

nlohmann::json sample_json(const storage::ExportRecord& rec, const std::string& key, const std::string& split,
                           const std::string& ext, int w, int h) {
  nlohmann::json kp = nlohmann::json::array();
  for (int l = 0; l < kNumLabels; ++l) {
    const bool v = rec.visibility[l] > 0;
    kp.push_back(v ? rec.uv_px[l].x() : 0.0);
    kp.push_back(v ? rec.uv_px[l].y() : 0.0);
    kp.push_back(rec.visibility[l]);
  }
  nlohmann::json j = {{"key", key}, {"split", split}, {"image", ext}, {"width", w}, {"height", h}, {"keypoints", kp}};
  if (rec.has_joints) {
    nlohmann::json c = nlohmann::json::array(), hd = nlohmann::json::array();
    for (int l = 0; l < kNumLabels; ++l)
      for (int i = 0; i < 3; ++i) c.push_back(rec.joints_in_camera_m[l][i]), hd.push_back(rec.joints_in_head_m[l][i]);
    j["keypoints_3d"] = c;
    j["keypoints_3d_head"] = hd;
  } else {
    j["keypoints_3d"] = nullptr;
    j["keypoints_3d_head"] = nullptr;
  }
  j["world_from_rig"] = rec.world_from_rig ? rigid_to_json(*rec.world_from_rig) : nlohmann::json(nullptr);
  j["rig_pose_status"] = rec.rig_pose_status;
  j["camera"] = rec.camera->to_json();
  const auto& r = rec.image.first;
  j["egocap"] = {{"session", r.session},         {"subject", r.subject},     {"sequence", r.sequence},
                 {"frame_index", r.frame_index}, {"timestamp_s", r.timestamp_s}, {"camera", r.camera_name},
                 {"image_camera", r.image_camera_name}, {"mirrored", rec.mirrored}};
  return j;
}

/// Reads a whole file into `buf` (reused between calls: no page faults per sample).
std::string_view read_bytes(const std::filesystem::path& p, std::string& buf) {
  std::FILE* f = std::fopen(p.c_str(), "rb");
  if (!f) throw_input_error(p.string(), "cannot open it: {}", std::strerror(errno));
  size_t n = 0;
  for (;;) {
    if (buf.size() < n + (1 << 20)) buf.resize(std::max(buf.size() * 2, n + (1 << 20)));
    const size_t got = std::fread(buf.data() + n, 1, buf.size() - n, f);
    n += got;
    if (got == 0) break;
  }
  const bool bad = std::ferror(f);
  std::fclose(f);
  if (bad) throw_input_error(p.string(), "cannot read it");
  return std::string_view(buf.data(), n);
}

/// A tar being written through libarchive into "<path>.tmp"; published by close().
class TarWriter {
 public:
  explicit TarWriter(std::filesystem::path path) : path_(std::move(path)), tmp_(path_.string() + ".tmp") {
    a_ = archive_write_new();
    // 1 MiB writes (libarchive's default block is 10 KiB: ten times the system calls).
    if (!a_ || archive_write_set_format_pax_restricted(a_) != ARCHIVE_OK ||
        archive_write_set_bytes_per_block(a_, 1 << 20) != ARCHIVE_OK ||
        archive_write_set_bytes_in_last_block(a_, 1) != ARCHIVE_OK ||
        archive_write_open_filename(a_, tmp_.c_str()) != ARCHIVE_OK)
      fail("cannot create it");
  }
  TarWriter(const TarWriter&) = delete;
  TarWriter& operator=(const TarWriter&) = delete;
  ~TarWriter() {
    if (a_) archive_write_free(a_);
    std::error_code ec;
    if (!published_) std::filesystem::remove(tmp_, ec);
  }
  void add(const std::string& name, std::string_view bytes) {
    archive_entry* e = archive_entry_new();
    archive_entry_set_pathname(e, name.c_str());
    archive_entry_set_size(e, static_cast<la_int64_t>(bytes.size()));
    archive_entry_set_filetype(e, AE_IFREG);
    archive_entry_set_perm(e, 0644);
    archive_entry_set_mtime(e, 0, 0);
    archive_entry_set_uid(e, 0);
    archive_entry_set_gid(e, 0);
    const int s = archive_write_header(a_, e);
    archive_entry_free(e);
    if (s != ARCHIVE_OK) fail("writing failed");
    if (archive_write_data(a_, bytes.data(), bytes.size()) != static_cast<la_ssize_t>(bytes.size())) fail("writing failed");
    bytes_ += tar_member_bytes(bytes.size());
  }
  void close() {
    if (archive_write_close(a_) != ARCHIVE_OK) fail("writing failed");
    archive_write_free(a_);
    a_ = nullptr;
    storage::publish_temporary(tmp_, path_);
    published_ = true;
  }
  uint64_t bytes() const { return bytes_; }

 private:
  [[noreturn]] void fail(const std::string& what) {
    const char* msg = a_ ? archive_error_string(a_) : nullptr;
    const int err = a_ ? archive_errno(a_) : 0;
    throw JobError(fmt::format("{}: {}: {}{}", path_.string(), what, msg ? msg : "libarchive error",
                               err > 0 ? fmt::format(" ({})", std::strerror(err)) : ""));
  }
  std::filesystem::path path_, tmp_;
  archive* a_ = nullptr;
  uint64_t bytes_ = 0;
  bool published_ = false;
};

std::string encode_like(const cv::Mat& image, const std::string& ext, const std::string& where) {
  std::vector<uchar> buf;
  std::vector<int> params;
  if (ext == "png") params = {cv::IMWRITE_PNG_COMPRESSION, 1};
  if (ext == "jpg" || ext == "jpeg") params = {cv::IMWRITE_JPEG_QUALITY, 95};
  if (!cv::imencode("." + ext, image, buf, params)) throw_input_error(where, "cannot encode the flipped image as .{}", ext);
  return std::string(buf.begin(), buf.end());
}

}  // namespace

ShardSummary export_shards(const storage::Store& store, const ShardOptions& options) {
  options.validate("export shards");
  ShardSummary summary;
  create_folder(options.out_dir);
  for (const storage::Split split : {storage::Split::kTrain, storage::Split::kValidation}) {
    const std::string split_name = storage::short_split_name(split);
    storage::Label2dQuery q;
    q.split = split;
    q.session = options.session;
    q.include_mirrored = options.include_mirrored;
    storage::ExportRecordReader reader(store, q);
    std::vector<Planned> shard;
    uint64_t shard_estimate = 0;
    int shard_index = 0;
    const auto flush = [&] {
      if (shard.empty()) return;
      const auto path = options.out_dir / fmt::format("{}-{:06d}.tar", split_name, shard_index++);
      const auto index_path = std::filesystem::path(path.string() + ".json");
      nlohmann::json keys = nlohmann::json::array();
      for (const auto& p : shard) keys.push_back(p.key);
      summary.files.push_back(path);
      summary.samples += static_cast<int64_t>(shard.size());
      std::error_code e2;
      if (std::filesystem::exists(path, e2) && std::filesystem::exists(index_path, e2)) {
        try {
          if (read_json_file(index_path).value("keys", nlohmann::json()) == keys) {
            ++summary.shards_resumed;
            shard.clear();
            shard_estimate = 0;
            return;
          }
        } catch (const InputError&) {
        }
      }
      std::filesystem::remove(index_path, e2);  // the index says "complete": not until the tar is
      const auto t0 = std::chrono::steady_clock::now();
      TarWriter tar(path);
      std::string buf;
      for (const auto& p : shard) {
        if (p.mirrored) {
          cv::Mat flipped;
          cv::flip(read_frame(p.source), flipped, 1);
          tar.add(p.key + "." + p.ext, encode_like(flipped, p.ext, p.source.string()));
        } else if (p.video_frame) {
          tar.add(p.key + "." + p.ext, encode_like(read_frame(p.source), p.ext, p.source.string()));
        } else {
          tar.add(p.key + "." + p.ext, read_bytes(p.source, buf));
        }
        tar.add(p.key + ".json", p.json);
        if (options.matte) {
          const cv::Mat mask = storage::body_mask(p.record, options.matte);
          tar.add(p.key + ".mask.png", encode_like(mask * 255, "png", p.source.string()));
        }
      }
      tar.close();
      summary.write_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      summary.bytes_written += tar.bytes();
      ++summary.shards_written;
      write_text_file_atomic(index_path, nlohmann::json({{"keys", keys}, {"bytes", tar.bytes()}}).dump() + "\n");
      shard.clear();
      shard_estimate = 0;
    };
    storage::ExportRecord rec;
    while (reader.next(rec)) {
      Planned p;
      p.key = record_stem(rec);
      p.source = rec.image_file();
      p.mirrored = rec.mirrored;
      try {
        p.ext = image_extension(rec).substr(1);
        p.video_frame = is_video_frame(rec);
      } catch (const InputError& e) {
        spdlog::warn("export shards: {}; left out", e.what());
        ++summary.skipped_images;
        continue;
      }
      std::error_code e3;
      // A video frame's PNG size is not known before it is encoded: its video file's size stands in for
      // the existence check, and w * h bytes (about a lossless PNG of a camera frame) for the estimate.
      const auto size = std::filesystem::file_size(p.video_frame ? parse_frame_path(p.source).file : p.source, e3);
      if (e3) {
        spdlog::warn("export shards: {}: {}; left out", p.source.string(), e3.message());
        ++summary.skipped_images;
        continue;
      }
      int w = 0, h = 0;
      try {
        std::tie(w, h) = record_image_size(rec);
      } catch (const InputError& e) {
        spdlog::warn("export shards: {}; left out", e.what());
        ++summary.skipped_images;
        continue;
      }
      p.json = sample_json(rec, p.key, split_name, p.ext, w, h).dump();
      p.estimate = tar_member_bytes(p.video_frame ? static_cast<uint64_t>(w) * h : size) +
                   tar_member_bytes(p.json.size()) +
                   (options.matte ? tar_member_bytes(static_cast<uint64_t>(w) * h / 20) : 0);
      if (options.matte) p.record = rec;
      if (!shard.empty() && shard_estimate + p.estimate > options.shard_bytes) flush();
      shard_estimate += p.estimate;
      shard.push_back(std::move(p));
    }
    flush();
    summary.skipped_images += reader.skipped();
  }
  return summary;
}

}  // namespace egocap::exports
