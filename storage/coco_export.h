#pragma once
// COCO keypoints export of the 2D labels (`egocap export coco`): an exporter,
// so it lives in storage/ (DESIGN.md) and reads only through the store's
// public streaming reader.
//
// Output, in `out_dir`: one file per split, `<split>.json` ("train",
// "validation", by the subject's split in the manifest), each
//   {"info": {...}, "licenses": [],
//    "images": [{"id", "file_name", "width", "height", "camera_id",
//                ["mask_file"], "egocap": {session, subject, sequence,
//                frame_index, timestamp_s, camera, image_camera, mirrored}}],
//    "annotations": [{"id", "image_id", "category_id": 1, "keypoints": [x, y, v] × 18,
//                     "num_keypoints": count of v > 0, "bbox": [x, y, w, h] of the
//                     labelled keypoints, "area": w·h, "iscrowd": 0,
//                     "egocap_flags": label_flags bits OR-ed over the image,
//                     "keypoints_3d": 18 × (X, Y, Z) in the image's camera frame, metres,
//                     "keypoints_3d_head": the same in the head (rig) frame,
//                     "world_from_rig": the frame's rig pose, "rig_pose_status",
//                     ["segmentation": COCO RLE of the body mask, with "area" its pixels]}],
//    "categories": [{"id": 1, "name": "person", "supercategory": "person",
//                    "keypoints": the 18 label names (core order),
//                    "skeleton": core kLabelBones as 1-based pairs,
//                    "oks_sigmas": 18 per-keypoint OKS sigmas}],
//    "cameras": [ExportCamera::to_json(): id, name, camera, image_camera,
//                mirrored, model (the full model; for mirrored records the
//                mirrored camera), rig_from_camera]}
// The 3D fields and the cameras are storage/export_records.h's (frames,
// mirrored cameras, when a record has no joints: null). Projecting
// keypoints_3d through the image's camera gives the labelled keypoints.
// v = 0 entries are written as (0, 0, 0) (COCO's convention). Ids start at 1 (pycocotools
// treats 0 as unmatched): image ids and annotation ids are equal, one person per image.
// Validates against schemas/coco-keypoints.schema.json.
//
// Streaming: images and annotations are written while walking the store's
// ordered label reader (one image in memory), in one pass: the annotations go
// to a side file appended after the images, so that each image is decoded
// once (for a flip or a mask) and the file is never built in memory.
//
// Images (`encoded_format` below picks PNG or JPEG for the ones the export
// encodes): `link` writes file_name as the path of the original image relative to
// `out_dir` (nothing copied); `copy` copies each original into
// out_dir/images/<session>/<sequence>/<camera>/<frame>.<ext>; `none` writes the
// path relative to the session root. Mirrored records need a flipped image: it is
// always written (cv::flip of the source) into out_dir/images/... except with
// `none`. So is a frame of a video (stored as "<video>#<frame>", core/frame_source.h:
// no file to link or copy): decoded and written as .png, except with `none`, which
// writes the stored "<video>#<frame>" path. Images whose status is not ok are
// skipped and counted.
//
// Every listed image decodes: an image that no stage has decoded yet (no size in
// its frame_images row) is decoded by the export, and one that does not decode is
// left out, warned about and recorded in the store as unreadable (missing when
// the file is gone), so that every later stage skips it too; the ones that do
// decode get their size recorded. An image entry's width and height are those
// of its file (the image camera's image for a mirrored entry, which may differ
// from the camera the labels are for).
//
// Files: each JSON file and image is written under a temporary name and renamed
// into place, so a failed write (a full disk: JobError naming the file) leaves
// no partial file; run the export again to complete it.

#include <cstdint>
#include <functional>
#include <filesystem>
#include <optional>
#include <string>

#include "storage/export_records.h"
#include "storage/store.h"

namespace egocap::storage {

enum class CocoImageMode { kLink, kCopy, kNone };

struct CocoExportOptions {
  std::filesystem::path out_dir;
  CocoImageMode images = CocoImageMode::kLink;
  /// The file type of the images the export encodes itself (video frames,
  /// mirrored views): "png" (lossless, core/png_codec.h) or "jpg" (quality 95:
  /// ~3.5× faster to write and ~4× smaller for a 1280x1024 fisheye frame).
  /// Empty: PNG for a video frame, a mirrored still's own type. Stills that are
  /// linked or copied keep theirs.
  std::string encoded_format;
  bool include_mirrored = true;
  std::optional<std::string> session;
  bool validate = true;  ///< validate each written file against the schema (reads it back)
  uint64_t validate_max_bytes = 256ull << 20;  ///< larger files are not read back
  /// Decode the images no stage has decoded yet (see above). false: trust the
  /// store's status and take unknown sizes from the image camera's model (for
  /// benchmarks of the JSON writing without image files).
  bool check_images = true;
  bool quiet = false;
  /// Body masks: with a matte (the CLI wires augment's chroma keyer), each
  /// annotation gets `segmentation` (COCO RLE of alpha >= 0.5, flipped for a
  /// mirrored record), `area` = the mask's pixel count and `bbox` = the union
  /// of the mask's box and the labelled keypoints. Empty: no masks.
  ImageMatte matte;
  /// With a matte: also write each mask as an 8-bit PNG (0 / 255) under
  /// out_dir/masks/<session>/<sequence>/<camera>/<frame>.png, named by the
  /// image entry's `mask_file`.
  bool mask_png = false;
  /// export_coco_augmented with masks: the body mask of a sample (CV_8U, 1 on
  /// the body, at the sample's size) from its stored parameters document
  /// (SampleRow::params; the CLI wires augment's sample_body_mask). Each
  /// augmented annotation then gets `segmentation` and `area` as above.
  std::function<cv::Mat(const nlohmann::json& sample_params)> sample_mask;
};

struct CocoExportSummary {
  int64_t images = 0;
  int64_t annotations = 0;
  int64_t skipped_images = 0;  ///< image status not ok (recorded before, or found now)
  int64_t unreadable_found = 0;  ///< images this export found not to decode (recorded in the store)
  int64_t images_written = 0;  ///< files copied or flipped
  int64_t masks = 0;           ///< annotations with a segmentation
  int64_t masks_written = 0;   ///< mask PNG files written
  std::vector<std::filesystem::path> files;  ///< the JSON files written
  std::string brief() const;
};

/// The OKS sigmas shipped for the 18 labels (core order): COCO's values for the
/// joints COCO has (shoulders .079, elbows .072, wrists .062, hips .107, knees .087,
/// ankles .089), hands as wrists, feet as ankles, head and neck as shoulders.
const std::array<double, 18>& oks_sigmas();

/// Writes the files; records its image checks in `store` (the only writes).
CocoExportSummary export_coco(Store& store, const CocoExportOptions& options);

/// COCO export of the augmented samples (augment's `samples` rows). One file per split,
/// `<split>_augmented.json` in `out_dir`, same layout and schema as above, one
/// image + one annotation per sample:
///   file_name: the sample image (its job's `out_dir` / `image_path`) relative
///              to `out_dir` (no copy; `images` is ignored),
///   width/height: the sample's size (640×512 by default),
///   keypoints: the sample's labels — already moved through resize, scale and
///              mirror (with the left/right swap) by augment; labels that left
///              the image are v = 0, written (0, 0, 0),
///   egocap: the source image's session, subject, sequence, frame_index,
///           camera, image_camera, mirrored (source was a mirrored view) plus
///           "sample": {id, job_seed, sample_index, key, scale, mirror}.
/// Split and session filter as for export_coco; `include_mirrored = false`
/// leaves out the samples rendered from mirrored views. Samples whose source
/// image has no labels row are not reachable (there are none: augment renders
/// labelled images only).
CocoExportSummary export_coco_augmented(const Store& store, const CocoExportOptions& options);

}  // namespace egocap::storage
