#include "storage/coco_export.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <set>

#include <fmt/format.h>
#include <opencv2/core.hpp>

#include "core/camera_io.h"
#include "core/error.h"
#include "core/frame_source.h"
#include "core/image_io.h"
#include "core/image_writer_pool.h"
#include "core/json_io.h"
#include "core/png_codec.h"
#include "core/progress.h"
#include "core/skeleton.h"
#include "core/log.h"
#include "storage/atomic_file.h"
#include "storage/coco_rle.h"
#include "storage/export_records.h"
#include "storage/recent_frames.h"

namespace egocap::storage {

const std::array<double, 18>& oks_sigmas() {
  static const std::array<double, 18> s = {0.079, 0.079,                        // head, neck
                                           0.079, 0.072, 0.062, 0.062,          // right arm
                                           0.079, 0.072, 0.062, 0.062,          // left arm
                                           0.107, 0.087, 0.089, 0.089,          // right leg
                                           0.107, 0.087, 0.089, 0.089};         // left leg
  return s;
}

std::string CocoExportSummary::brief() const {
  return fmt::format(
      "export coco: {} images, {} annotations ({} images skipped: not ok{}; {} image files written)", images,
      annotations, skipped_images,
      unreadable_found ? fmt::format(", {} of them found not to decode now and recorded in the store", unreadable_found)
                       : "",
      images_written);
}

namespace {

nlohmann::json category() {
  nlohmann::json names = nlohmann::json::array(), skel = nlohmann::json::array(), sig = nlohmann::json::array();
  for (auto n : kLabelNames) names.push_back(std::string(n));
  for (auto [a, b] : kLabelBones) skel.push_back({a + 1, b + 1});
  for (double s : oks_sigmas()) sig.push_back(s);
  return {{"id", 1},           {"name", "person"}, {"supercategory", "person"},
          {"keypoints", names}, {"skeleton", skel}, {"oks_sigmas", sig}};
}

struct Context {
  std::filesystem::path root;  ///< session root
  int width = 0, height = 0;
};

/// Copies `from` to `to` through core's write_file_atomic, so that a failed
/// copy leaves no partial file and names the system's reason
/// (std::filesystem::copy_file reports a full disk as an I/O error).
void copy_file_atomic(const std::filesystem::path& from, const std::filesystem::path& to) {
  std::ifstream in(from, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (!in.good() && !in.eof()) throw JobError(fmt::format("{}: cannot read it to copy it", from.string()));
  write_file_atomic(to, bytes.data(), bytes.size());
}

std::string relative_or_absolute(const std::filesystem::path& p, const std::filesystem::path& base) {
  std::error_code ec;
  auto r = std::filesystem::relative(std::filesystem::absolute(p), std::filesystem::absolute(base), ec);
  return ec || r.empty() ? std::filesystem::absolute(p).string() : r.generic_string();
}

/// The COCO annotation of one person: 18 keypoint triplets (v = 0 written as
/// (0, 0, 0)), num_keypoints, and the bbox/area of the labelled keypoints.
/// Labels out of range or with a non-finite position count as not labelled.
template <typename LabelT>
nlohmann::json annotation_json(int64_t id, const std::vector<LabelT>& labels) {
  std::array<double, 3 * kNumLabels> kp{};
  int num = 0;
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  for (const auto& l : labels) {
    const int k = static_cast<int>(l.label);
    const int v = static_cast<int>(l.visibility);
    if (k < 0 || k >= kNumLabels || v == 0 || !std::isfinite(l.uv_px.x()) || !std::isfinite(l.uv_px.y())) continue;
    kp[3 * k] = l.uv_px.x();
    kp[3 * k + 1] = l.uv_px.y();
    kp[3 * k + 2] = v;
    ++num;
    x0 = std::min(x0, l.uv_px.x());
    y0 = std::min(y0, l.uv_px.y());
    x1 = std::max(x1, l.uv_px.x());
    y1 = std::max(y1, l.uv_px.y());
  }
  nlohmann::json kps = nlohmann::json::array();
  for (int k = 0; k < kNumLabels; ++k) {
    kps.push_back(kp[3 * k]);
    kps.push_back(kp[3 * k + 1]);
    kps.push_back(static_cast<int>(kp[3 * k + 2]));
  }
  const double bw = num ? x1 - x0 : 0, bh = num ? y1 - y0 : 0;
  return {{"id", id},
          {"image_id", id},
          {"category_id", 1},
          {"keypoints", kps},
          {"num_keypoints", num},
          {"bbox", {num ? x0 : 0.0, num ? y0 : 0.0, bw, bh}},
          {"area", bw * bh},
          {"iscrowd", 0}};
}

/// The "egocap" provenance block of a COCO image: where the frame comes from
/// (session, subject, sequence, frame, time, the labels' camera and the camera
/// whose image it is) and whether it is a mirrored copy.
nlohmann::json image_provenance_json(const Label2dRecord& r, const std::string& image_camera, bool mirrored) {
  return {{"session", r.session},     {"subject", r.subject},   {"sequence", r.sequence},
          {"frame_index", r.frame_index}, {"timestamp_s", r.timestamp_s}, {"camera", r.camera_name},
          {"image_camera", image_camera}, {"mirrored", mirrored}};
}

/// Writes one COCO file in one pass: info (description, version, split),
/// licenses and categories, then "images", "annotations" and "cameras".
/// `pass(emit)` calls emit(image, annotation) once per record: the image
/// goes straight into the file, the annotation into a side file appended
/// after the images (both temporaries until the end), so that each image is
/// decoded once and nothing is held in memory. `cameras()` gives the cameras
/// list once the records are written. Then reads the file back against the
/// schema when asked (only files a loader can hold anyway). Returns `path`.
template <typename Pass, typename Cameras>
std::filesystem::path write_coco_file(const std::filesystem::path& path, const std::string& description,
                                      const std::string& split_name, const CocoExportOptions& options, Pass&& pass,
                                      Cameras&& cameras) {
  AtomicFile w(path);
  {
    AtomicFile side(path.string() + ".annotations");  // only its temporary is ever written
    w.put("{\"info\": ");
    w.put(nlohmann::json({{"description", description}, {"version", "1"}, {"split", split_name}}).dump());
    w.put(",\n\"licenses\": [],\n\"categories\": [" + category().dump() + "],\n");
    w.put("\"images\": [");
    bool first = true;
    pass([&](const nlohmann::json& image, const nlohmann::json& annotation) {
      w.put(first ? "\n" : ",\n");
      side.put(first ? "\n" : ",\n");
      first = false;
      w.put(image.dump());
      side.put(annotation.dump());
    });
    w.put("],\n\"annotations\": [");
    // Read back from the side file's temporary, which goes when `side` does (never published).
    side.flush();
    std::FILE* f = std::fopen(side.temporary().c_str(), "rb");
    if (!f) throw JobError(fmt::format("{}: cannot read it back: {}", side.temporary().string(), std::strerror(errno)));
    std::string buf(1 << 20, '\0');
    size_t n = 0;
    try {
      while ((n = std::fread(buf.data(), 1, buf.size(), f)) > 0) w.put(std::string_view(buf.data(), n));
    } catch (...) {
      std::fclose(f);
      throw;
    }
    std::fclose(f);
    w.put("]");
    const nlohmann::json cams = cameras();
    if (!cams.empty()) w.put(",\n\"cameras\": " + cams.dump());
    w.put("}\n");
  }
  w.close();
  if (options.validate && std::filesystem::file_size(path) <= options.validate_max_bytes)
    validate_json(read_json_file(path), "coco-keypoints", path.string());
  return path;
}

}  // namespace

namespace {

/// Whether each listed frame image decodes, decided once per image: the size a
/// stage recorded (FrameImageRow), or else the image decoded now. What is
/// found now is kept in `found` and recorded in the store by the export, so
/// the next stage and the next export do not decode it again.
class ImageChecks {
 public:
  ImageChecks(const CocoExportOptions& options, const std::map<int64_t, std::pair<int, int>>& model_sizes)
      : options_(options), model_sizes_(model_sizes) {}

  /// The check of record `r`'s image `file`; with `pixels`, the decoded image
  /// too (for mirroring). A status other than kOk means: leave the image out.
  ImageCheckRow check(const Label2dRecord& r, const std::filesystem::path& file, cv::Mat* pixels) {
    const std::pair<int64_t, int64_t> key{r.frame.value, r.image_camera.value};
    const auto it = found_.find(key);
    if (it != found_.end() && (it->second.status != ImageStatus::kOk || !pixels)) return it->second;
    if (r.image_width_px > 0 && !pixels)
      return {r.frame, r.image_camera, ImageStatus::kOk, r.image_width_px, r.image_height_px, {}};
    if (!options_.check_images && !pixels) {
      const auto m = model_sizes_.find(r.image_camera.value);
      return {r.frame, r.image_camera, ImageStatus::kOk, m == model_sizes_.end() ? 0 : m->second.first,
              m == model_sizes_.end() ? 0 : m->second.second, {}};
    }
    ImageCheckRow c{r.frame, r.image_camera, ImageStatus::kOk, 0, 0, {}};
    try {
      cv::Mat im = frames_.read(file);  // a still, or "<video>#<frame>" (one open reader per video, the last images kept)
      c.width_px = im.cols;
      c.height_px = im.rows;
      if (pixels) *pixels = std::move(im);
    } catch (const InputError& e) {
      c.status = frame_file_exists(file) ? ImageStatus::kUnreadable : ImageStatus::kMissing;
      c.message = fmt::format("export coco: {}", e.what());
      spdlog::warn("{}; left out of the export and recorded as {} in the store", c.message, to_string(c.status));
    }
    if (c.status != ImageStatus::kOk || r.image_width_px == 0) found_[key] = c;
    return c;
  }

  /// The findings to record (images decoded for the first time, images that do not decode).
  std::vector<ImageCheckRow> found() const {
    std::vector<ImageCheckRow> out;
    for (const auto& [key, c] : found_) out.push_back(c);
    return out;
  }
  int64_t failures() const {
    int64_t n = 0;
    for (const auto& [key, c] : found_) n += c.status != ImageStatus::kOk;
    return n;
  }

 private:
  const CocoExportOptions& options_;
  const std::map<int64_t, std::pair<int, int>>& model_sizes_;
  std::map<std::pair<int64_t, int64_t>, ImageCheckRow> found_;
  RecentFrameReader frames_;  // a mirrored record reads its image camera's frame again
};

/// The 3D part of a COCO annotation (issue 26): keypoints_3d (camera frame)
/// and keypoints_3d_head (head frame), 18 × (X, Y, Z) metres, or null without
/// joints; the frame's rig pose and its status.
void add_3d(nlohmann::json& a, const ExportRecord& rec) {
  if (rec.has_joints) {
    nlohmann::json cam = nlohmann::json::array(), head = nlohmann::json::array();
    for (int l = 0; l < kNumLabels; ++l)
      for (int i = 0; i < 3; ++i) {
        cam.push_back(rec.joints_in_camera_m[l][i]);
        head.push_back(rec.joints_in_head_m[l][i]);
      }
    a["keypoints_3d"] = std::move(cam);
    a["keypoints_3d_head"] = std::move(head);
  } else {
    a["keypoints_3d"] = nullptr;
    a["keypoints_3d_head"] = nullptr;
  }
  a["world_from_rig"] = rec.world_from_rig ? rigid_to_json(*rec.world_from_rig) : nlohmann::json(nullptr);
  a["rig_pose_status"] = rec.rig_pose_status;
}

/// Replaces the keypoints' bbox by the union of the mask's box and the
/// labelled keypoints, the area by the mask's, and adds the RLE segmentation.
void add_mask(nlohmann::json& a, const cv::Mat& mask) {
  const std::vector<uint32_t> runs = rle_runs(mask);
  a["segmentation"] = {{"size", {mask.rows, mask.cols}}, {"counts", rle_counts_string(runs)}};
  a["area"] = static_cast<double>(rle_area(runs));
  const cv::Rect box = mask_box(mask);
  if (box.area() == 0) return;
  double x0 = box.x, y0 = box.y, x1 = box.x + box.width - 1, y1 = box.y + box.height - 1;  // pixel centres
  const auto& kp = a["keypoints"];
  for (int l = 0; l < kNumLabels; ++l) {
    if (kp[3 * l + 2].get<int>() == 0) continue;
    const double x = kp[3 * l].get<double>(), y = kp[3 * l + 1].get<double>();
    x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y);
  }
  a["bbox"] = {x0, y0, x1 - x0, y1 - y0};
}

/// Creates `dir`; JobError naming it and the system's reason.
void make_folder(const std::filesystem::path& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw JobError(fmt::format("{}: cannot create the folder: {}", dir.string(), ec.message()));
}

}  // namespace

CocoExportSummary export_coco(storage::Store& store, const CocoExportOptions& options) {
  if (!options.encoded_format.empty() && options.encoded_format != "png" && options.encoded_format != "jpg")
    throw_input_error("export coco", "encoded image format: expected png or jpg, got '{}'", options.encoded_format);
  CocoExportSummary summary;
  make_folder(options.out_dir);
  // The sizes the camera models state (a small table).
  std::map<int64_t, std::pair<int, int>> model_sizes;
  for (const auto& s : store.sessions())
    for (const auto& c : store.cameras(s.id)) {
      const auto& m = c.row.model;
      model_sizes[c.id.value] = {m.value("width", 0), m.value("height", 0)};
    }
  ImageChecks checks(options, model_sizes);
  // What this export found is recorded even when a write fails part way.
  const auto record_findings = [&] {
    const std::vector<ImageCheckRow> found = checks.found();
    if (!found.empty()) store.record_image_checks(found);
    summary.unreadable_found = checks.failures();
  };
  try {
    for (const storage::Split split : {storage::Split::kTrain, storage::Split::kValidation}) {
      const std::string split_name = storage::to_string(split);
      const auto path = options.out_dir / (split_name + ".json");
      storage::Label2dQuery q;
      q.split = split;
      q.session = options.session;
      q.include_mirrored = options.include_mirrored;
      ExportRecordReader reader(store, q);
      summary.files.push_back(write_coco_file(
          path, "EgoCap Workbench automatic annotation (mocap projected into fisheye)", split_name, options,
          [&](const auto& emit) {
            ExportRecord rec;
            int64_t id = 0;
            // The images this export encodes (video frames, mirrored views) are
            // written on every core while the next records decode; all are
            // written before the JSON that names them is published.
            ImageWriterPool writer;
            while (reader.next(rec)) {
              const auto& r = rec.image.first;
              const bool mirrored = rec.mirrored;
              const std::filesystem::path src = rec.image_file();
              // A mirrored image is written flipped (not with `none`), a video frame
              // ("<video>#<frame>") decoded as a PNG (no file to link or copy), and a mask
              // keys the image: decode it for those, through the checks (a file that does
              // not decode is left out).
              const bool flip_now = mirrored && options.images != CocoImageMode::kNone;
              bool video_frame = false;
              try {
                video_frame = parse_frame_path(src).video_frame.has_value();
              } catch (const InputError& e) {
                spdlog::warn("export coco: {}; left out", e.what());
                ++summary.skipped_images;
                continue;
              }
              const bool decode_now = video_frame && options.images != CocoImageMode::kNone;
              cv::Mat pixels;
              const ImageCheckRow check =
                  checks.check(r, src, flip_now || decode_now || options.matte ? &pixels : nullptr);
              if (check.status != storage::ImageStatus::kOk) {
                ++summary.skipped_images;
                continue;
              }
              ++id;
              std::string file_name;
              std::string ext = video_frame ? ".png" : std::filesystem::path(r.image_path).extension().string();
              if (!options.encoded_format.empty() && (video_frame || mirrored)) ext = "." + options.encoded_format;
              const std::filesystem::path rel_stem = std::filesystem::path(r.session) / r.sequence /
                                                     (r.camera_name + (mirrored ? "_from_" + r.image_camera_name : "")) /
                                                     fmt::format("{:06d}", r.frame_index);
              const std::filesystem::path rel_out =
                  std::filesystem::path("images") / (rel_stem.string() + (ext.empty() ? ".png" : ext));
              if (options.images == CocoImageMode::kNone) {
                file_name = mirrored ? rel_out.generic_string() : r.image_path;
              } else if (mirrored) {
                cv::Mat flipped;
                cv::flip(pixels, flipped, 1);
                make_folder((options.out_dir / rel_out).parent_path());
                writer.put(options.out_dir / rel_out, std::move(flipped));
                ++summary.images_written;
                file_name = rel_out.generic_string();
              } else if (video_frame) {
                make_folder((options.out_dir / rel_out).parent_path());
                writer.put(options.out_dir / rel_out, pixels);
                ++summary.images_written;
                file_name = rel_out.generic_string();
              } else if (options.images == CocoImageMode::kCopy) {
                make_folder((options.out_dir / rel_out).parent_path());
                copy_file_atomic(src, options.out_dir / rel_out);
                ++summary.images_written;
                file_name = rel_out.generic_string();
              } else {
                file_name = relative_or_absolute(src, options.out_dir);
              }
              // The size of the image file the entry names (the source's: a flip keeps it),
              // which is the image camera's, not the camera the labels are for.
              nlohmann::json image = {{"id", id},
                                      {"file_name", file_name},
                                      {"width", check.width_px},
                                      {"height", check.height_px},
                                      {"camera_id", rec.camera->index + 1},
                                      {"egocap", image_provenance_json(r, r.image_camera_name, mirrored)}};
              uint32_t flags = 0;
              for (const auto& l : rec.image.labels) flags |= l.flags;
              nlohmann::json annotation = annotation_json(id, rec.image.labels);
              annotation["egocap_flags"] = flags;
              add_3d(annotation, rec);
              if (options.matte) {
                const cv::Mat mask = body_mask(pixels, mirrored, options.matte, src.string());
                add_mask(annotation, mask);
                if (options.mask_png) {
                  const std::filesystem::path rel_mask = std::filesystem::path("masks") / (rel_stem.string() + ".png");
                  make_folder((options.out_dir / rel_mask).parent_path());
                  write_image(options.out_dir / rel_mask, mask * 255);
                  image["mask_file"] = rel_mask.generic_string();
                  ++summary.masks_written;
                }
                ++summary.masks;
              }
              ++summary.images;
              ++summary.annotations;
              emit(image, annotation);
            }
            writer.finish();
            summary.skipped_images += reader.skipped();
          },
          [&] {
            nlohmann::json cams = nlohmann::json::array();
            for (const auto& c : reader.cameras()) cams.push_back(c->to_json());
            return cams;
          }));
    }
  } catch (...) {
    try {
      record_findings();
    } catch (const std::exception& e) {
      spdlog::warn("export coco: could not record the image checks: {}", e.what());
    }
    throw;
  }
  record_findings();
  return summary;
}


CocoExportSummary export_coco_augmented(const storage::Store& store, const CocoExportOptions& options) {
  CocoExportSummary summary;
  make_folder(options.out_dir);
  std::map<int64_t, std::filesystem::path> job_dirs;  // job id -> its out_dir
  auto job_dir = [&](const storage::SampleRow& row) -> std::filesystem::path {
    if (!row.job) return {};
    auto it = job_dirs.find(row.job->value);
    if (it == job_dirs.end()) {
      const storage::JobRow job = store.get_job(*row.job);
      std::filesystem::path dir;
      if (job.params.is_object() && job.params.contains("out_dir") && job.params["out_dir"].is_string())
        dir = job.params["out_dir"].get<std::string>();
      it = job_dirs.emplace(row.job->value, dir).first;
    }
    return it->second;
  };
  for (const storage::Split split : {storage::Split::kTrain, storage::Split::kValidation}) {
    const std::string split_name = storage::to_string(split);
    const auto path = options.out_dir / (split_name + "_augmented.json");
    storage::Label2dQuery q;
    q.split = split;
    q.session = options.session;
    q.include_mirrored = true;  // samples of a (frame, camera) are fetched once, mirrored ones included
    summary.files.push_back(write_coco_file(
        path, "EgoCap Workbench augmented training samples (egocap augment)", split_name, options,
        [&](const auto& emit) {
          storage::Label2dReader reader = store.read_labels_2d(q);
          storage::LabeledImage img;
          std::set<std::pair<int64_t, int64_t>> seen;  // (frame, camera) already exported
          int64_t id = 0;
          while (reader.next_image(img)) {
            const auto& r = img.first;
            if (!seen.insert({r.frame.value, r.camera.value}).second) continue;
            for (const auto& s : store.samples(r.frame, r.camera)) {
              const storage::SampleRow& row = s.row;
              const nlohmann::json& src = row.params.value("source", nlohmann::json::object());
              const bool mirrored = src.value("flip", false);
              if (mirrored && !options.include_mirrored) continue;
              ++id;
              const std::filesystem::path dir = job_dir(row);
              const std::filesystem::path image = dir.empty() ? std::filesystem::path(row.image_path) : dir / row.image_path;
              const nlohmann::json& geo = row.params.value("geometry", nlohmann::json::object());
              nlohmann::json j = {{"id", id},
                                  {"file_name", relative_or_absolute(image, options.out_dir)},
                                  {"width", row.width_px},
                                  {"height", row.height_px},
                                  {"egocap", image_provenance_json(r, src.value("image_camera", r.camera_name), mirrored)}};
              j["egocap"]["sample"] = {{"id", s.id.value},
                                       {"job_seed", row.job_seed},
                                       {"sample_index", row.sample_index},
                                       {"key", row.params.value("sample_key", std::string())},
                                       {"scale", geo.value("scale", 1.0)},
                                       {"mirror", geo.value("mirror", false)}};
              nlohmann::json annotation = annotation_json(id, row.labels);
              if (options.sample_mask) {
                const cv::Mat mask = options.sample_mask(row.params);
                if (mask.rows != row.height_px || mask.cols != row.width_px || mask.type() != CV_8U)
                  throw JobError(fmt::format("samples row {}: its mask is {}x{}, the sample {}x{}", s.id.value, mask.cols,
                                             mask.rows, row.width_px, row.height_px));
                add_mask(annotation, mask);
                ++summary.masks;
              }
              ++summary.images;
              ++summary.annotations;
              emit(j, annotation);
            }
          }
        },
        [] { return nlohmann::json::array(); }));
  }
  return summary;
}

}  // namespace egocap::storage
