#pragma once
// YOLO-pose export (`egocap export yolo-pose`): the folder layout and label
// format Ultralytics' pose models train on.
//
// Output, in `out_dir`:
//   images/{train,val}/<stem>.<ext>   the image: a symbolic link to the
//                                     session's file (nothing copied), or for
//                                     a mirrored record the flipped image
//   labels/{train,val}/<stem>.txt     one line per person (one per image here):
//       0 cx cy w h  x_1 y_1 v_1 ... x_18 y_18 v_18
//     class 0 = person; the box's centre and size and the keypoints are
//     normalised by the image's width (x) and height (y) with the image's
//     left/top edge at 0 and right/bottom edge at 1, i.e. x = (u + 0.5) / W
//     for OpenCV pixel u (centre of the top-left pixel at (0, 0)); v is
//     COCO's 0 (not labelled, written "0 0 0"), 1 (occluded), 2 (visible);
//     numbers with 6 decimals, separated by one space.
//   data.yaml  path (absolute out_dir), train: images/train, val: images/val,
//              kpt_shape: [18, 3], flip_idx: core's kLabelFlip (the map
//              annotate's mirroring uses), names: {0: person}, and the
//              keypoint names as a comment.
// Splits by the subject's split, as COCO ("validation" -> val).
// <stem>: exports/record_files.h record_stem().
//
// Box: from the body mask where there is one (a matte given: the mask's
// pixels, alpha >= 0.5, as pixel squares), grown to hold every labelled
// keypoint; else the labelled keypoints' extent grown on each side by
// `box_margin` × its larger side, at least `min_margin_px`; always clipped to
// the image. Every box contains its labelled keypoints (v > 0). An image
// with no labelled keypoint and no mask pixel has no person line and is left
// out (counted): an empty label file would teach "no person here".
//
// Files: every label file, link and image is written under a temporary name
// and renamed into place; data.yaml is written last, so a folder without it
// is an unfinished export. A rerun redoes the labels and keeps the images
// already placed (resumable).

#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "storage/export_records.h"
#include "storage/store.h"

namespace egocap::exports {

struct YoloPoseOptions {
  std::filesystem::path out_dir;
  std::optional<std::string> session;
  bool include_mirrored = true;
  storage::ImageMatte matte;     ///< empty: boxes from the keypoints
  double box_margin = 0.1;       ///< fraction of the keypoint box's larger side, each side
  double min_margin_px = 4.0;    ///< at least this margin, pixels
  bool quiet = false;
  /// Throws InputError "<where>: <field> ..." when a setting is out of range.
  void validate(const std::string& where) const;
};

struct YoloPoseSummary {
  int64_t images = 0;            ///< images with a label file
  int64_t train = 0, val = 0;
  int64_t images_written = 0;    ///< links and flipped images made by this run
  int64_t boxes_from_mask = 0;
  int64_t skipped_images = 0;    ///< image status not ok, or not decodable for a mirror or mask
  int64_t skipped_unlabelled = 0;
  std::filesystem::path data_yaml;
  std::string brief() const;
};

/// The person line of one record: "0 cx cy w h" + 18 × " x y v" (see above).
/// `box_edges_px` = (x0, y0, x1, y1) in edge coordinates: 0 at the image's
/// left/top edge, W / H at its right/bottom edge (OpenCV pixel u is u + 0.5).
std::string yolo_pose_line(const storage::ExportRecord& record, int width_px, int height_px,
                           const std::array<double, 4>& box_edges_px);

YoloPoseSummary export_yolo_pose(const storage::Store& store, const YoloPoseOptions& options);

}  // namespace egocap::exports
