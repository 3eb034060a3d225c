#pragma once
// 3D training files (`egocap export hdf5`): one HDF5 file per sequence that
// Python opens in one call (h5py.File(path)), written through Debian's
// libhdf5 C API.
//
// File: out_dir/<session>__<sequence>.h5 (record_files.h's character rule).
// N = the sequence's records (images with labels: every camera's own and the
// mirrored views), in the store's order (frame, camera, image camera).
// Datasets (N along the first axis, chunked by `chunk_records` along it, so
// that a reader streams a 100 000-image set chunk by chunk; deflate level 1):
//   image_path        string [N]        the image, relative to the attribute session_root
//   mirrored          uint8  [N]        1: flip the image horizontally (u' = W - 1 - u) to get the record's pixels
//   frame_index       int64  [N]
//   timestamp_s       float64 [N]
//   camera_index      int32  [N]        0-based index into the attribute cameras_json
//   image_size        int32  [N, 2]     (width, height) pixels
//   keypoints_2d      float64 [N, 18, 2] OpenCV pixels (u, v); NaN where visibility is 0
//   visibility        uint8  [N, 18]    COCO's 0 / 1 / 2
//   has_joints        uint8  [N]        1: the 3D datasets below hold this record's joints
//   joints_3d_camera  float64 [N, 18, 3] metres, the record's camera frame (storage/export_records.h)
//   joints_3d_head    float64 [N, 18, 3] metres, the head (rig) frame
//   world_from_rig    float64 [N, 4, 4]  the frame's rig pose (homogeneous; NaN without one)
// (3D datasets are NaN where has_joints is 0.)
// Attributes of the root group (strings): format ("egocap-hdf5-1"), session,
// sequence, subject, split ("train" / "validation"), session_root,
// label_names (JSON list), flip_idx (JSON list: core's kLabelFlip),
// cameras_json (JSON list of ExportCamera::to_json(), index = camera_index).
//
// Files: each is built in memory (HDF5's core driver) and written under
// "<name>.tmp", then renamed into place (storage/atomic_file.h): a failure (a
// full disk) leaves no file under the final name and throws JobError naming
// it. No timestamps are stored: the same store gives the same bytes. A rerun rewrites every file (labels only: fast).

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "storage/store.h"

namespace egocap::exports {

struct Hdf5ExportOptions {
  std::filesystem::path out_dir;
  std::optional<std::string> session;
  std::optional<std::string> sequence;
  bool include_mirrored = true;
  int chunk_records = 4096;  ///< records per chunk (>= 1)
  int deflate_level = 1;     ///< 0 = no compression, 1..9
  bool quiet = false;
  void validate(const std::string& where) const;
};

struct Hdf5ExportSummary {
  int64_t records = 0;
  int64_t with_joints = 0;
  int64_t skipped_images = 0;  ///< image status not ok
  std::vector<std::filesystem::path> files;
  std::string brief() const;
};

Hdf5ExportSummary export_hdf5(const storage::Store& store, const Hdf5ExportOptions& options);

}  // namespace egocap::exports
