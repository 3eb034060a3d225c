#pragma once
// --shard I/N, --shard-db FILE and --chunk-frames K, shared by the stages
// that shard (track-rig, annotate, augment): wiring around storage/shard.h.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>

#include <CLI/CLI.hpp>

#include "storage/shard.h"

namespace egocap::cli {

struct ShardArgs {
  std::string shard;            ///< "I/N"; empty: not sharded
  std::string shard_db;         ///< the shard's store; empty: "<db>.<stage>-shard-I-of-N.db"
  int64_t chunk_frames = 100;   ///< storage::ShardSpec::chunk_frames
};

/// Adds the three options to `cmd`; `chunk_help` says what the chunk means to the stage.
void add_shard_options(CLI::App* cmd, ShardArgs& args, const std::string& chunk_help);

/// Runs `stage_fn(db, slice)`: on `db` itself with a null slice, or with
/// --shard on the shard's store (made from `db` on the first run) with its
/// slice, marking the shard complete when stage_fn returns.
void run_maybe_sharded(const std::string& stage, const std::filesystem::path& db, const ShardArgs& args,
                       const std::function<void(const std::filesystem::path& db, const storage::ShardSlice* slice)>&
                           stage_fn);

}  // namespace egocap::cli
