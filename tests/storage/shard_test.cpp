// storage/shard.h: the shard spec and the slices — every frame of every
// sequence in exactly one shard, in chunk-aligned contiguous ranges, in the
// order the stages read (sessions, then sequences, by name).
#include <gtest/gtest.h>

#include <map>
#include <set>

#include "core/error.h"
#include "storage/shard.h"
#include "tests/storage/fixture.h"

namespace egocap::storage {
namespace {

TEST(ShardSpec, ParsesIOfNAndRefusesAnythingElse) {
  const ShardSpec s = ShardSpec::parse("3/8", 50);
  EXPECT_EQ(s.index, 3);
  EXPECT_EQ(s.count, 8);
  EXPECT_EQ(s.chunk_frames, 50);
  EXPECT_EQ(s.text(), "3/8");
  for (const char* bad : {"", "3", "0/4", "5/4", "-1/4", "1/0", "1/4x", "a/b", "1/ 4 "})
    EXPECT_THROW(ShardSpec::parse(bad, 10), InputError) << bad;
  EXPECT_THROW(ShardSpec::parse("1/2", 0), InputError);
}

TEST(ShardSlices, CoverEveryFrameOnceInChunkAlignedRangesForAnyShardCount) {
  Store store = Store::open(testing::fresh_dir() / "s.db");
  const testing::SmallSession s = testing::make_small_session(store, 23);  // walk and jump, 23 frames each
  // Sequences in the stages' order: "jump" before "walk" (by name).
  for (const int chunk : {1, 5, 10, 23, 100})
    for (const int n : {1, 2, 3, 4, 7, 12, 50}) {
      SCOPED_TRACE(fmt::format("chunk {} of {} shards", chunk, n));
      std::map<int64_t, std::vector<int>> owner;  // sequence -> shard of each frame
      owner[s.walk.value].assign(23, 0);
      owner[s.jump.value].assign(23, 0);
      int last_shard_seen = 0;
      for (int i = 1; i <= n; ++i) {
        const auto ranges = shard_frame_ranges(store, ShardSpec::parse(fmt::format("{}/{}", i, n), chunk));
        ASSERT_EQ(ranges.size(), 2u);
        for (const auto& [seq, r] : ranges) {
          if (r.empty()) continue;
          EXPECT_EQ(r.begin % chunk, 0) << "a range starts at a chunk boundary";
          EXPECT_TRUE(r.end % chunk == 0 || r.end == 23) << "and ends at one, or at the sequence's end";
          for (int64_t f = r.begin; f < r.end; ++f) {
            EXPECT_EQ(owner[seq][f], 0) << "frame " << f << " in two shards";
            owner[seq][f] = i;
          }
        }
        // In the stages' order (jump, then walk) the shards come in ascending order.
        for (const SequenceId q : {s.jump, s.walk}) {
          const FrameRange r = ranges.at(q.value);
          if (r.empty()) continue;
          EXPECT_GE(i, last_shard_seen);
          last_shard_seen = i;
        }
      }
      for (const auto& [seq, v] : owner)
        for (size_t f = 0; f < v.size(); ++f) EXPECT_NE(v[f], 0) << "frame " << f << " in no shard";
      // With no more shards than chunks, none is empty.
      const int chunks = 2 * ((23 + chunk - 1) / chunk);
      if (n <= chunks) {
        std::set<int> used;
        for (const auto& [seq, v] : owner) used.insert(v.begin(), v.end());
        EXPECT_EQ(static_cast<int>(used.size()), n);
      }
    }
}

TEST(ShardSlices, NameAndParamsCarryTheSpecAndTheWholeJob) {
  ShardSlice slice;
  slice.spec = ShardSpec::parse("2/5", 100);
  EXPECT_EQ(slice.job_name("track-rig:s:walk"), "track-rig:s:walk [shard 2/5]");
  const auto p = slice.job_params({{"session", "s"}}, "track-rig:s:walk", {100, 200}, 300);
  EXPECT_EQ(p.at("session"), "s");
  EXPECT_EQ(p.at("shard").at("job"), "track-rig:s:walk");
  EXPECT_EQ(p.at("shard").at("end_cursor"), 300);
  EXPECT_EQ(p.at("shard").at("first_frame"), 100);
  EXPECT_EQ(p.at("shard").at("index"), 2);
  EXPECT_TRUE(slice.range_of(SequenceId{999}).empty());
}

}  // namespace
}  // namespace egocap::storage
