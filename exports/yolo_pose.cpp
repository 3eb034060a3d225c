#include "exports/yolo_pose.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <opencv2/core.hpp>

#include "core/error.h"
#include "core/log.h"
#include "core/progress.h"
#include "core/skeleton.h"
#include "exports/record_files.h"
#include "storage/atomic_file.h"
#include "storage/coco_rle.h"

namespace egocap::exports {

void YoloPoseOptions::validate(const std::string& where) const {
  if (out_dir.empty()) throw_input_error(where, "out_dir: empty");
  if (!(box_margin >= 0 && box_margin <= 1)) throw_input_error(where, "box_margin: expected 0..1, got {}", box_margin);
  if (!(min_margin_px >= 0 && std::isfinite(min_margin_px)))
    throw_input_error(where, "min_margin_px: expected a number >= 0, got {}", min_margin_px);
}

std::string YoloPoseSummary::brief() const {
  return fmt::format(
      "export yolo-pose: {} images ({} train, {} val; {} boxes from body masks), {} image files placed, {} skipped "
      "(not ok or not decodable), {} without any labelled keypoint left out",
      images, train, val, boxes_from_mask, images_written, skipped_images, skipped_unlabelled);
}

std::string yolo_pose_line(const storage::ExportRecord& record, int width_px, int height_px,
                           const std::array<double, 4>& box) {
  const double w = width_px, h = height_px;
  std::string line = fmt::format("0 {:.6f} {:.6f} {:.6f} {:.6f}", (box[0] + box[2]) / 2 / w, (box[1] + box[3]) / 2 / h,
                                 (box[2] - box[0]) / w, (box[3] - box[1]) / h);
  for (int l = 0; l < kNumLabels; ++l) {
    if (record.visibility[l] == 0)
      line += " 0 0 0";
    else
      line += fmt::format(" {:.6f} {:.6f} {}", (record.uv_px[l].x() + 0.5) / w, (record.uv_px[l].y() + 0.5) / h,
                          record.visibility[l]);
  }
  return line + "\n";
}

namespace {

std::string data_yaml(const std::filesystem::path& out_dir) {
  std::string flip, names;
  for (int l = 0; l < kNumLabels; ++l) {
    flip += fmt::format("{}{}", l ? ", " : "", kLabelFlip[l]);
    names += fmt::format("{}{}", l ? ", " : "", kLabelNames[l]);
  }
  return fmt::format(
      "# EgoCap Workbench YOLO-pose export (egocap export yolo-pose); labels split by subject.\n"
      "# Keypoints (this order): {}\n"
      "path: {}\n"
      "train: images/train\n"
      "val: images/val\n"
      "kpt_shape: [{}, 3]\n"
      "flip_idx: [{}]\n"
      "names:\n"
      "  0: person\n",
      names, std::filesystem::absolute(out_dir).string(), kNumLabels, flip);
}

}  // namespace

YoloPoseSummary export_yolo_pose(const storage::Store& store, const YoloPoseOptions& options) {
  options.validate("export yolo-pose");
  YoloPoseSummary summary;
  storage::RecentFrameReader frames;  // one open reader per video, across the records; the last images kept
  ImageWriterPool writer;     // the images to encode, written on every core
  create_folder(options.out_dir);
  std::error_code ec;
  // A previous data.yaml goes first: until this run ends, the folder is unfinished.
  std::filesystem::remove(options.out_dir / "data.yaml", ec);
  for (const storage::Split split : {storage::Split::kTrain, storage::Split::kValidation}) {
    const std::string name = storage::short_split_name(split);
    const std::filesystem::path images = options.out_dir / "images" / name, labels = options.out_dir / "labels" / name;
    for (const auto& dir : {images, labels}) create_folder(dir);
    storage::Label2dQuery q;
    q.split = split;
    q.session = options.session;
    q.include_mirrored = options.include_mirrored;
    storage::ExportRecordReader reader(store, q);
    storage::ExportRecord rec;
    while (reader.next(rec)) {
      const std::string stem = record_stem(rec);
      try {
        const auto [w, h] = record_image_size(rec);
        double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
        int labelled = 0;
        for (int l = 0; l < kNumLabels; ++l) {
          if (rec.visibility[l] == 0) continue;
          ++labelled;
          // Pixel centres at u; the keypoint as a point at edge coordinate u + 0.5.
          x0 = std::min(x0, rec.uv_px[l].x() + 0.5), x1 = std::max(x1, rec.uv_px[l].x() + 0.5);
          y0 = std::min(y0, rec.uv_px[l].y() + 0.5), y1 = std::max(y1, rec.uv_px[l].y() + 0.5);
        }
        bool from_mask = false;
        if (options.matte) {
          const cv::Rect b = storage::mask_box(storage::body_mask(rec, options.matte));
          if (b.area() > 0) {
            from_mask = true;
            x0 = std::min<double>(x0, b.x), y0 = std::min<double>(y0, b.y);
            x1 = std::max<double>(x1, b.x + b.width), y1 = std::max<double>(y1, b.y + b.height);
          }
        }
        if (!from_mask) {
          if (labelled == 0) {
            ++summary.skipped_unlabelled;
            continue;
          }
          const double m = std::max(options.min_margin_px, options.box_margin * std::max(x1 - x0, y1 - y0));
          x0 -= m, y0 -= m, x1 += m, y1 += m;
        }
        x0 = std::max(0.0, x0), y0 = std::max(0.0, y0);
        x1 = std::min<double>(w, x1), y1 = std::min<double>(h, y1);
        storage::AtomicFile f(labels / (stem + ".txt"));
        f.put(yolo_pose_line(rec, w, h, {x0, y0, x1, y1}));
        f.close();
        if (place_image(rec, images / (stem + image_extension(rec)), frames, &writer)) ++summary.images_written;
        summary.boxes_from_mask += from_mask;
        ++summary.images;
        ++(split == storage::Split::kTrain ? summary.train : summary.val);
      } catch (const InputError& e) {
        spdlog::warn("export yolo-pose: {}: {}; left out", stem, e.what());
        std::filesystem::remove(labels / (stem + ".txt"), ec);
        ++summary.skipped_images;
      }
    }
    summary.skipped_images += reader.skipped();
  }
  writer.finish();  // every image written before data.yaml says the set is whole
  summary.data_yaml = options.out_dir / "data.yaml";
  storage::AtomicFile yaml(summary.data_yaml);
  yaml.put(data_yaml(options.out_dir));
  yaml.close();
  return summary;
}

}  // namespace egocap::exports
