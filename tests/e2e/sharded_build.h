#pragma once
// A dataset build split in shards (storage/shard.h), for the tests that
// compare it with one process: the kill-checkerboard-s1 session (40 walk
// frames, 640x512), its stage options, the single-process reference run, and
// the comparison of two builds (the store's ordered dump, augment's sample
// files and a COCO export of each, byte for byte).
#include <gtest/gtest.h>

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "core/json_io.h"
#include "tests/e2e/store_dump.h"

namespace egocap::test::e2e {

/// Frames of the session, and the chunk every stage is cut in: four chunks.
inline constexpr int kShardFrames = 40;
inline constexpr int kShardChunk = 10;

struct ShardedBuild {
  fs::path session;  ///< the rendered fixture (read only)
  fs::path work;     ///< this test's folder
  fs::path log;
  double mocap_offset_s = 0;  ///< the truth's clock offset: the test's stand-in for register-mocap

  std::vector<std::string> track_args() const { return {"--chunk-frames", std::to_string(kShardChunk)}; }
  std::vector<std::string> annotate_args() const {
    return {"--mapping", "captury", "--units", "mm", "--axes", "zxy", "--mocap-offset",
            fmt::format("{:.9f}", mocap_offset_s), "--chunk-frames", std::to_string(kShardChunk)};
  }
  /// augment writes into `out` (the job's name holds it: both builds use one path, in turn).
  std::vector<std::string> augment_args(const fs::path& out) const {
    return {"--out", out.string(), "--per-frame", "1", "--threads", "2", "--seed", "7", "--chunk-frames",
            std::to_string(kShardChunk)};
  }
  std::vector<std::string> args(const std::string& stage, const fs::path& out) const {
    return stage == "track-rig" ? track_args() : stage == "annotate" ? annotate_args() : augment_args(out);
  }
};

inline ShardedBuild make_sharded_build(const std::string& name) {
  ShardedBuild b;
  b.session = test::fixture_session("kill-checkerboard-s1");
  b.work = fs::path(EGOCAP_TEST_TMP) / fmt::format("{}_{}", name, ::getpid());
  fs::remove_all(b.work);
  fs::create_directories(b.work);
  b.log = b.work / "cli.log";
  b.mocap_offset_s =
      read_json_file(b.session / "truth/mocap.json").at("sequences").at("walk").at("mocap_offset_s").get<double>();
  return b;
}

inline std::vector<std::string> cat(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

/// What a build leaves: the store's dump, the sample files, a COCO export.
struct BuildBytes {
  std::vector<std::string> store;
  std::map<std::string, std::string> samples;
  std::map<std::string, std::string> coco;
};

/// Reads a finished build: `db` and the samples in `samples`, exporting COCO (images copied) into `coco`.
inline BuildBytes read_build(const ShardedBuild& b, const fs::path& db, const fs::path& samples, const fs::path& coco) {
  BuildBytes out;
  // The export records what it decodes in the store: dump it first.
  out.store = dump_store(db);
  out.samples = read_tree(samples);
  EXPECT_EQ(run_cli({"export", "coco", "--db", db.string(), "--out", coco.string(), "--images", "copy"}, b.log), 0)
      << test::read_text(b.log);
  out.coco = read_tree(coco);
  return out;
}

/// ingest into `base`, then track-rig, annotate and augment (samples into
/// `samples`) in one process each, on a copy of it at `db`.
inline void run_single_process(const ShardedBuild& b, const fs::path& base, const fs::path& db, const fs::path& samples) {
  ASSERT_EQ(run_cli({"ingest", b.session.string(), "--db", base.string()}, b.log), 0) << test::read_text(b.log);
  copy_store(base, db);
  for (const std::string stage : {"track-rig", "annotate", "augment"})
    ASSERT_EQ(run_cli(cat({stage, "--db", db.string()}, b.args(stage, samples)), b.log), 0)
        << stage << ": " << test::read_text(b.log);
}

/// The differences of two builds, as a message ("" when byte-identical).
inline std::string compare_builds(const BuildBytes& want, const BuildBytes& got) {
  std::string msg;
  if (want.store != got.store) msg += "store: " + diff_lines(want.store, got.store) + "\n";
  for (const auto* part : {"samples", "coco"}) {
    const auto& a = std::string(part) == "samples" ? want.samples : want.coco;
    const auto& b = std::string(part) == "samples" ? got.samples : got.coco;
    int differ = 0;
    std::string first;
    for (const auto& [name, bytes] : a)
      if (!b.count(name) || b.at(name) != bytes) ++differ, first = first.empty() ? name : first;
    for (const auto& [name, bytes] : b)
      if (!a.count(name)) ++differ, first = first.empty() ? name + " (extra)" : first;
    if (differ) msg += fmt::format("{}: {} of {} files differ, first {}\n", part, differ, a.size(), first);
  }
  return msg;
}

}  // namespace egocap::test::e2e
