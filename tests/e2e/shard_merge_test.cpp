// Shards and their merge (storage/shard.h), without Slurm: track-rig,
// annotate and augment each split in 3 shards (of 4 chunks: 1, 1 and 2),
// run last shard first, merged with the shards given out of order, each
// stage finished on the merged store — against one process per stage, byte
// for byte: the store's ordered dump, augment's sample files and a COCO
// export. Then what a merge must refuse.
#include <gtest/gtest.h>

#include <fmt/ranges.h>

#include "tests/e2e/sharded_build.h"
#include "tests/shell_command.h"

namespace egocap::test::e2e {
namespace {

TEST(ShardMerge, ThreeShardsMergedInAnyOrderGiveTheBytesOfOneProcess) {
  ShardedBuild b = make_sharded_build("shard_merge");
  const fs::path base = b.work / "base.db", single = b.work / "single.db", samples = b.work / "samples";
  ASSERT_NO_FATAL_FAILURE(run_single_process(b, base, single, samples));
  const BuildBytes want = read_build(b, single, samples, b.work / "coco-single");
  ASSERT_EQ(want.samples.size(), 3u * kShardFrames);  // left, right, right mirrored onto left
  fs::remove_all(samples);

  const int n = 3;
  fs::path input = base;
  for (const std::string stage : {"track-rig", "annotate", "augment"}) {
    std::vector<std::string> shards;
    for (int i = n; i >= 1; --i) {  // the last shard first
      const fs::path shard = b.work / fmt::format("{}-{}.db", stage, i);
      ASSERT_EQ(run_cli(cat({stage, "--db", input.string(), "--shard", fmt::format("{}/{}", i, n), "--shard-db",
                             shard.string()},
                            b.args(stage, samples)),
                        b.log),
                0)
          << stage << " shard " << i << ": " << test::read_text(b.log);
      shards.push_back(shard.string());
    }
    std::swap(shards[0], shards[1]);  // given as 2, 3, 1
    const fs::path merged = b.work / (stage + ".db");
    ASSERT_EQ(run_cli(cat({"db", "merge", "--out", merged.string()}, shards), b.log), 0) << test::read_text(b.log);
    ASSERT_EQ(run_cli(cat({stage, "--db", merged.string()}, b.args(stage, samples)), b.log), 0)
        << stage << " on the merged store: " << test::read_text(b.log);
    input = merged;
  }
  const BuildBytes got = read_build(b, input, samples, b.work / "coco-sharded");
  EXPECT_EQ(got.store.size(), want.store.size());
  EXPECT_EQ(compare_builds(want, got), "");
}

TEST(ShardMerge, RefusesMissingRepeatedMixedAndUnfinishedShards) {
  ShardedBuild b = make_sharded_build("shard_merge_refuse");
  const fs::path base = b.work / "base.db";
  ASSERT_EQ(run_cli({"ingest", b.session.string(), "--db", base.string()}, b.log), 0) << test::read_text(b.log);
  const auto shard = [&](const std::string& stage, int i, int n, const fs::path& input) {
    const fs::path p = b.work / fmt::format("{}-{}-of-{}.db", stage, i, n);
    EXPECT_EQ(run_cli(cat({stage, "--db", input.string(), "--shard", fmt::format("{}/{}", i, n), "--shard-db",
                           p.string()},
                          b.args(stage, b.work / "samples")),
                      b.log),
              0)
        << test::read_text(b.log);
    return p.string();
  };
  // Shard 3/4 owns frames 20-29 only: track-rig on 10 frames is quick.
  const std::string t1 = shard("track-rig", 3, 4, base), t2 = shard("track-rig", 1, 4, base);
  const auto merge = [&](const std::vector<std::string>& shards) {
    return run_shell(fmt::format("'{}' -q db merge --out '{}' {}", EGOCAP_CLI, (b.work / "merged.db").string(),
                                 fmt::format("'{}'", fmt::join(shards, "' '"))));
  };
  {
    const auto r = merge({t1, t2});
    EXPECT_EQ(r.exit_code, 2) << r.output;
    EXPECT_NE(r.output.find("shard(s) 2, 4 of 4 not given"), std::string::npos) << r.output;
  }
  {
    const auto r = merge({t1, t1});
    EXPECT_EQ(r.exit_code, 2) << r.output;
    EXPECT_NE(r.output.find("shard 3/4 is also given as"), std::string::npos) << r.output;
  }
  {  // a shard of another split
    const std::string other = shard("track-rig", 2, 2, base);
    const auto r = merge({t1, other});
    EXPECT_EQ(r.exit_code, 2) << r.output;
    EXPECT_NE(r.output.find("shards of one job only"), std::string::npos) << r.output;
  }
  {  // a shard whose task has not finished: its marker job still running
    const fs::path unfinished = b.work / "unfinished.db";
    copy_store(t2, unfinished);
    {
      Db d(unfinished, SQLITE_OPEN_READWRITE);
      ASSERT_TRUE(d.h);
      ASSERT_EQ(sqlite3_exec(d.h, "UPDATE jobs SET status = 'running' WHERE name LIKE 'shard %'", nullptr, nullptr,
                             nullptr),
                SQLITE_OK);
    }
    const auto r = merge({t1, unfinished.string()});
    EXPECT_EQ(r.exit_code, 2) << r.output;
    EXPECT_NE(r.output.find("has not finished: run its task again"), std::string::npos) << r.output;
  }
  {  // the stage's own store given as a shard
    const auto r = merge({base.string()});
    EXPECT_EQ(r.exit_code, 2) << r.output;
    EXPECT_NE(r.output.find("not a shard store"), std::string::npos) << r.output;
  }
  {  // the chunk track-rig restarts at must be the shards' chunk: a rerun with another is another shard
    const auto r = run_egocap(fmt::format("track-rig --db '{}' --shard 3/4 --shard-db '{}' --chunk-frames 5",
                                          base.string(), t1));
    EXPECT_EQ(r.exit_code, 2) << r.output;
    EXPECT_NE(r.output.find("not shard 3 of 4"), std::string::npos) << r.output;
  }
  EXPECT_FALSE(fs::exists(b.work / "merged.db"));  // no refused merge leaves a store
  EXPECT_FALSE(fs::exists(b.work / "merged.db.merging"));
}

}  // namespace
}  // namespace egocap::test::e2e
