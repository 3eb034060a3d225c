#pragma once
// Batch augmentation over the label store, and bit-exact re-rendering of one
// stored sample.
//
// run_batch: for every labelled fisheye image in the store (labels_2d joined
// with its frame image — annotate's output; mirrored camera views included,
// their source image is flipped first) it renders `per_frame` samples, writes
// them as image files under `out_dir` and as `samples` rows whose `params` is
// the full SampleDocument (schemas/augment-params.schema.json).
//   - All cores: a pool of worker threads, each with its own reusable buffers;
//     OpenCV's own threading is switched off meanwhile (no oversubscription).
//   - Transactions: rows of `chunk_images` images are written in one
//     transaction together with the job cursor (the number of images done, in
//     the reader's fixed order). An interrupted job resumes at the cursor;
//     images of an unfinished chunk are rendered again (same bytes).
//   - A bad image (missing, unreadable) is skipped with a warning and counted,
//     never a crash. Whether a source image decodes is recorded in the store
//     with the chunk (Store::record_image_checks): an image found unreadable
//     is skipped by every later stage (export coco too) without reading it.
//   - A failed write (a full disk) fails the job: each sample file is written
//     under a temporary name and renamed into place; the images before the
//     failed one commit with the cursor, the sample files of unfinished images
//     are removed, the job is marked failed (with the reason) and run_batch
//     throws JobError. Running the same job again resumes at the failed image
//     and writes what an uninterrupted run writes.
// Sample identity: key "<session>/<sequence>/<frame>/<camera>/<image camera>/<k>",
// sample_index = k + per_frame · m (m = 0 for the camera's own image, 1 for a
// mirrored view); every random choice comes from (seed, key).

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "augment/render.h"
#include "storage/shard.h"
#include "storage/store.h"

namespace egocap::augment {

struct BatchOptions {
  std::filesystem::path db;
  std::filesystem::path out_dir;
  int per_frame = 4;                                  ///< samples per labelled image, ≥ 1
  std::optional<std::filesystem::path> backgrounds;  ///< folder of images; empty = procedural set
  int procedural_per_kind = 8;                       ///< size of the default set: 5 kinds × this
  uint64_t seed = 1;                                  ///< job seed, < 2^53
  std::string format = "png";                         ///< "png" (core/png_codec.h: Sub filter, libdeflate level 1) or "jpg" (quality 95)
  int threads = 0;                                    ///< 0 = all hardware threads
  int chunk_images = 32;                              ///< images per transaction
  /// Recolour by synth's garment masks (<session>/truth/<seq>/garment_<cam>/%06d.png,
  /// when present) instead of the garments keyed from the image: for comparing
  /// the keyer with the truth only. Off by default: truth only compares, and a
  /// real session has none (on a wearer rendered by an independent ray-caster
  /// the keyed matte reached IoU >= 0.99 with that body's mask).
  bool use_truth_masks = false;
  std::vector<int> truth_skin_ids = {1};  ///< skin id in those masks (synth: tracker::Garment::kSkin = 1)
  int64_t max_images = -1;       ///< stop after this many images this run (-1 = all); the job stays resumable
  std::string job_name;          ///< empty: "augment seed=<seed> out=<absolute out_dir>"
  /// This process's shard of the frames (storage/shard.h); null: all. A shard
  /// renders the labelled images of its frames into the same out_dir (the
  /// file names say the frame: shards never write one file twice) under its
  /// own job name.
  const storage::ShardSlice* shard = nullptr;
  storage::Label2dQuery query;   ///< which labels (session, split, camera, sequence)
  AugmentSettings settings;
  DrawOptions draw;
  bool quiet = false;
  void validate() const;  ///< InputError naming the option
};

struct BatchSummary {
  int64_t images_total = 0;      ///< labelled images the query yields
  int64_t images_before = 0;     ///< already done by an earlier run of the job
  int64_t images_rendered = 0;   ///< rendered in this run
  int64_t images_skipped = 0;    ///< missing / unreadable sources
  int64_t samples_written = 0;
  bool resumed = false;
  bool finished = false;         ///< the job is done
  double wall_s = 0;
  // CPU-seconds summed over workers
  double decode_s = 0, prepare_s = 0, render_s = 0, encode_s = 0;
  double db_s = 0;               ///< wall seconds in store writes
  std::string brief() const;
};

BatchSummary run_batch(const BatchOptions& options);

/// Process-wide glibc malloc setting for a long multi-threaded batch (call it
/// once from the executable, before the workers start; the CLI's `augment`
/// and bench_augment do): buffers up to 64 MiB come from the heap
/// (M_MMAP_THRESHOLD) and up to 256 MiB of freed memory is kept
/// (M_TRIM_THRESHOLD). Otherwise the multi-MB temporaries of every frame
/// (OpenCV's internal buffers, decoded images) are mmapped and unmapped each
/// time, and in a multi-threaded process every munmap costs a TLB shoot-down
/// on the other cores: ~20 % of the CPU per sample on the 2-core VM
/// (bench/augment.sh, which runs the python baseline with the same settings
/// through GLIBC_TUNABLES). No effect with other C libraries.
void tune_allocator_for_batch();

/// Renders a stored document (as `run_batch` does, uncached): the image and its labels.
void render_document(const SampleDocument& doc, cv::Mat& image, Keypoints& labels);

/// The body mask of a stored sample, in the sample's own image: the keyer's
/// matte of its source exactly as render_sample keys it (source flipped for a
/// mirrored view, resized to the output size, chroma-keyed), alpha >= 0.5,
/// then moved by the sample's scale and mirror (apply_jitter on the 0/255
/// mask, bilinear, kept where >= 128). CV_8U, 1 on the body, 0 elsewhere.
/// InputError if the source is gone.
cv::Mat sample_body_mask(const SampleDocument& doc);

/// Re-renders sample `id` of `db` into `out` (format from the extension).
/// InputError if the sample does not exist or its source is gone.
void rerender_sample(const std::filesystem::path& db, storage::SampleId id, const std::filesystem::path& out);

}  // namespace egocap::augment
