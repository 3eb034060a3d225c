#pragma once
// Streaming shards for large sets (`egocap export shards --shards SIZE`):
// WebDataset-style tar files that a training cluster reads sequentially,
// written through libarchive.
//
// Layout: out_dir/<split>-<NNNNNN>.tar ("train" / "val", numbered from 0),
// each a POSIX (pax) tar of samples, a sample being consecutive members
// sharing one key (WebDataset's convention: the key is the member's name up to
// its first dot; keys are record_files.h stems, which hold no dot):
//   <key>.<ext>       the image's bytes: the session's file as is, or for a
//                     mirrored record the flipped image encoded in the
//                     source's format (PNG at compression 1, JPEG quality 95)
//   <key>.json        the record: {"key", "split", "image": "<ext>", "width",
//                     "height", "keypoints": [x, y, v] × 18 (COCO's, v = 0 as
//                     0 0 0), "keypoints_3d", "keypoints_3d_head" (18 × XYZ
//                     metres or null), "world_from_rig" (or null),
//                     "rig_pose_status", "camera": ExportCamera::to_json() (the
//                     full model; for a mirrored record the mirrored camera),
//                     "egocap": {session, subject, sequence, frame_index,
//                     timestamp_s, camera, image_camera, mirrored}}
//   <key>.mask.png    with a matte: the body mask, 8-bit 0 / 255
// Every record (sample) is in exactly one shard. A shard is closed before a
// sample would take it past `shard_bytes` (a shard holds at least one
// sample), estimated from the source file sizes, so shards are about
// `shard_bytes` each (the last of a split smaller).
// Members: mode 0644, owner 0, mtime 0 (the same store gives the same bytes).
//
// Files and resume: each shard is written as "<name>.tmp" and renamed when
// complete, then its index "<name>.json" ({"keys": [...], "bytes": n}) is
// written (atomically). A rerun plans the same shards and skips each whose
// tar and index exist with the same keys, so an interrupted export resumes
// at the first incomplete shard. A failure (a full disk) throws JobError
// naming the shard and leaves no partial tar under a final name.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "storage/export_records.h"
#include "storage/store.h"

namespace egocap::exports {

struct ShardOptions {
  std::filesystem::path out_dir;
  uint64_t shard_bytes = 1ull << 30;  ///< ~1 GiB per shard (>= 1)
  std::optional<std::string> session;
  bool include_mirrored = true;
  storage::ImageMatte matte;          ///< empty: no masks
  bool quiet = false;
  void validate(const std::string& where) const;
};

struct ShardSummary {
  int64_t samples = 0;
  int64_t shards_written = 0;
  int64_t shards_resumed = 0;   ///< complete from an earlier run, kept
  uint64_t bytes_written = 0;   ///< tar bytes this run wrote
  double write_seconds = 0;     ///< wall time spent writing shards
  int64_t skipped_images = 0;   ///< image status not ok or not decodable
  std::vector<std::filesystem::path> files;
  std::string brief() const;
};

/// "123", "64K", "500M", "1G", "1.5G" (powers of 1024; a trailing "B" or
/// "iB" is allowed) -> bytes. InputError naming `where` otherwise.
uint64_t parse_byte_size(const std::string& text, const std::string& where);

ShardSummary export_shards(const storage::Store& store, const ShardOptions& options);

}  // namespace egocap::exports
