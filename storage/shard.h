#pragma once
// Shards: one per-frame stage (track-rig, annotate, augment) split across
// processes — Slurm array tasks — each working on a deterministic slice of
// the frames in a store of its own, and the merge that puts the slices back
// into the store one process would have written, byte for byte.
//
// The slice. The frames of every sequence, in the order the stages read them
// (sessions by name, sequences by name, frames by index), are cut into chunks
// of `chunk_frames` frames (a sequence's last chunk may be shorter; chunks
// never span two sequences). Of the U chunks, shard I of N (1-based) owns
// chunks [floor(U (I-1) / N), floor(U I / N)): in each sequence its frames are
// one contiguous range, possibly empty. A stage that carries state from frame
// to frame (track-rig's prediction) restarts it at every chunk boundary in
// every run, sharded or not: that is what makes a shard's rows the rows of a
// single process.
//
// The shard store. A copy of the stage's input store (SQLite's backup API,
// made once: a requeued task reopens it and resumes) holding one marker job,
// "shard <stage> I/N", whose params name the stage, the spec and the input
// store. The stage's own jobs in it are "<job> [shard I/N]"; every shard
// creates every job the stage would create (an empty slice's is done at
// once), in the stage's order, and its params are the job's plus "shard":
// {index, count, chunk_frames, first_frame, end_frame, job, end_cursor}, where
// `job` is the unsharded name and `end_cursor` the cursor of the whole job
// when it is done.
//
// The merge. Starting from a copy of the input store it takes, table by
// table, every row a shard changed against the input (SQL EXCEPT over all
// columns): rows of tables with a natural key are written as they are (two
// shards changing one row differently is an error naming the table and the
// shards); of a table keyed by frame (a frame_id column, and frames itself)
// only the rows of the frames the shard owns are compared and taken, so that
// a merge reads each shard's own rows and not the whole store N times. A
// stage running as a shard may write rows of frames it does not own only
// where its run on the merged store writes them again (annotate's girth fit
// records the frames it decoded: every shard fits, and so does that run); rows a stage appends under a new id (samples with their labels,
// qc_results) are appended in shard order, in the order each shard wrote
// them, which is the order of one process (the shards own ascending ranges of
// the order the stage walks). Each unsharded job is then recorded as
// interrupted at its end cursor: running the stage once more on the merged
// store, with the shards' options, finishes it the way one process would
// (track-rig bridges the gaps across the shard boundaries) and writes nothing
// else. The merged file is written beside `out` and renamed over it at the
// end: a failed merge leaves no half store.

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "storage/store.h"

namespace egocap::storage {

/// Which slice: shard `index` of `count` (1 <= index <= count), the frames
/// cut into chunks of `chunk_frames`.
struct ShardSpec {
  int index = 1;
  int count = 1;
  int64_t chunk_frames = 100;

  /// "I/N" (InputError naming `where` for anything else, or I outside 1..N,
  /// or a chunk of fewer than 1 frame).
  static ShardSpec parse(const std::string& text, int64_t chunk_frames, const std::string& where = "--shard");
  std::string text() const;  ///< "I/N"
};

/// Frame indices [begin, end) of one sequence.
struct FrameRange {
  int64_t begin = 0;
  int64_t end = 0;
  bool empty() const { return end <= begin; }
  bool contains(int64_t frame) const { return frame >= begin && frame < end; }
};

/// What a stage running as one shard is given.
struct ShardSlice {
  ShardSpec spec;
  std::map<int64_t, FrameRange> ranges;  ///< sequence id -> the frames this shard owns (every sequence listed)

  /// The frames of `sequence` this shard owns (empty for a sequence it does not know).
  FrameRange range_of(SequenceId sequence) const;
  /// "<job> [shard I/N]".
  std::string job_name(const std::string& job) const;
  /// `params` with "shard": {index, count, chunk_frames, first_frame, end_frame, job, end_cursor}.
  nlohmann::json job_params(nlohmann::json params, const std::string& job, const FrameRange& range,
                            int64_t end_cursor) const;
};

/// A page-for-page copy of the store `from` (its WAL included: SQLite's
/// backup API, safe while another process reads it) into `to`, replaced if
/// present. JobError naming `to` when the copy fails (a full disk).
void backup_store(const std::filesystem::path& from, const std::filesystem::path& to);
/// Removes a store file with its WAL, shared memory and job-lock companions.
void remove_store_files(const std::filesystem::path& store);

/// The frames shard `spec` owns in every sequence of `store` (see the top).
std::map<int64_t, FrameRange> shard_frame_ranges(const Store& store, const ShardSpec& spec);

/// Makes `shard_db` shard `spec` of `input_db` for `stage` and returns its
/// slice. The first call copies the input (to a temporary beside it, renamed
/// when whole) and records the marker job; a later one (a requeued or rerun
/// task) finds the marker and checks that it is this stage, spec and input
/// (InputError otherwise). Either way the slice is computed from the shard store.
ShardSlice prepare_shard_store(const std::filesystem::path& input_db, const std::filesystem::path& shard_db,
                               const std::string& stage, const ShardSpec& spec);

/// Marks the shard complete (its marker job done), after the stage returned.
void finish_shard_store(const std::filesystem::path& shard_db, const std::string& stage);

struct MergeSummary {
  std::string stage;
  int shards = 0;
  std::filesystem::path input;              ///< the store the shards were copied from
  std::vector<std::string> jobs;            ///< the unsharded jobs, left to finish
  std::map<std::string, int64_t> rows;      ///< table -> rows taken from the shards
  double seconds = 0;
};

/// Merges the shards of one stage into `out` (see the top). InputError when a
/// shard is missing, repeated, incomplete, of another stage or spec, copied
/// from another input, or when two shards disagree about a row; the message
/// names the files. `input`, when given, replaces the input path the markers
/// record (the shards were moved). Nothing is left at `out` on failure.
MergeSummary merge_shard_stores(const std::filesystem::path& out, const std::vector<std::filesystem::path>& shards,
                                const std::optional<std::filesystem::path>& input = std::nullopt);

/// A brief report of a merge (one line per table with rows, then what to run).
std::string format_merge_summary(const MergeSummary& summary);

}  // namespace egocap::storage
