#include "cli/shard_options.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "core/error.h"

namespace egocap::cli {

void add_shard_options(CLI::App* cmd, ShardArgs& args, const std::string& chunk_help) {
  cmd->add_option("--shard", args.shard,
                  "run as shard I of N (1-based): only its slice of the frames, into its own store (--shard-db); "
                  "`egocap db merge` puts the shards together");
  cmd->add_option("--shard-db", args.shard_db,
                  "the shard's store, copied from --db on the first run and resumed after (default "
                  "<db>.<stage>-shard-I-of-N.db)");
  cmd->add_option("--chunk-frames", args.chunk_frames, chunk_help)->capture_default_str();
}

void run_maybe_sharded(const std::string& stage, const std::filesystem::path& db, const ShardArgs& args,
                       const std::function<void(const std::filesystem::path&, const storage::ShardSlice*)>& stage_fn) {
  if (args.shard.empty()) {
    if (!args.shard_db.empty()) throw InputError("--shard-db: only with --shard I/N");
    stage_fn(db, nullptr);
    return;
  }
  const storage::ShardSpec spec = storage::ShardSpec::parse(args.shard, args.chunk_frames);
  const std::filesystem::path shard_db =
      args.shard_db.empty() ? std::filesystem::path(fmt::format("{}.{}-shard-{}-of-{}.db", db.string(), stage,
                                                                spec.index, spec.count))
                            : std::filesystem::path(args.shard_db);
  const storage::ShardSlice slice = storage::prepare_shard_store(db, shard_db, stage, spec);
  int64_t frames = 0;
  for (const auto& [seq, r] : slice.ranges) frames += r.empty() ? 0 : r.end - r.begin;
  spdlog::info("{}: shard {} ({} frames) into {}", stage, spec.text(), frames, shard_db.string());
  stage_fn(shard_db, &slice);
  storage::finish_shard_store(shard_db, stage);
}

}  // namespace egocap::cli
