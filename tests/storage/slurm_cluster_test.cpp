// The build on Slurm (storage/slurm_plan.h): a one-node cluster started here
// from Debian's slurm-wlm and munge (scripts/slurm_one_node.sh: the test's own
// slurm.conf, munge key and state folder), `egocap slurm plan` of track-rig,
// annotate and augment in shards, submitted with its submit.sh and waited
// for; the merged store, the sample files and a COCO export against one
// process per stage, byte for byte. Then the same with one shard task
// cancelled mid-way (scancel, once half its frames are committed) and another
// requeued (scontrol requeue), and
// submit.sh run again: it submits what is missing, and the bytes are the same.
// Needs root (slurmd), as CI runs; elsewhere it fails rather than skips.
#include <gtest/gtest.h>

#include <chrono>
#include <thread>

#include "tests/e2e/sharded_build.h"
#include "tests/shell_command.h"

namespace egocap::test::e2e {
namespace {

namespace fs = std::filesystem;

class SlurmCluster : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    state_ = fs::path(EGOCAP_TEST_TMP) / fmt::format("slurm_{}", ::getpid());
    fs::remove_all(state_);
    const auto r = run_shell(fmt::format("'{}/scripts/slurm_one_node.sh' start '{}'", EGOCAP_SOURCE_DIR, state_.string()));
    started_ = r.exit_code == 0;
    start_output_ = r.output;
    if (started_) ::setenv("SLURM_CONF", (state_ / "slurm.conf").c_str(), 1);
  }
  static void TearDownTestSuite() {
    run_shell(fmt::format("'{}/scripts/slurm_one_node.sh' stop '{}'", EGOCAP_SOURCE_DIR, state_.string()));
  }
  void SetUp() override { ASSERT_TRUE(started_) << "the one-node cluster did not start:\n" << start_output_; }

  /// Waits until the queue (this test's own cluster's) is empty, at most `limit_s`.
  static bool wait_queue_empty(int limit_s) {
    const auto t0 = std::chrono::steady_clock::now();
    while (std::chrono::steady_clock::now() - t0 < std::chrono::seconds(limit_s)) {
      const auto q = run_shell("squeue -h -o %i");
      if (q.exit_code == 0 && q.output.find_first_not_of(" \n") == std::string::npos) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(500));
    }
    return false;
  }
  /// The queue's job ids of the array task `name`_`task` once it runs (empty after `limit_s`).
  static std::string wait_running(const std::string& job_name, int task, int limit_s) {
    const auto t0 = std::chrono::steady_clock::now();
    while (std::chrono::steady_clock::now() - t0 < std::chrono::seconds(limit_s)) {
      const auto q = run_shell(fmt::format("squeue -h -t RUNNING -n '{}' -o '%i'", job_name));
      for (size_t a = 0; a < q.output.size();) {
        const size_t e = std::min(q.output.find('\n', a), q.output.size());
        const std::string id = q.output.substr(a, e - a);
        if (id.size() > 2 && id.substr(id.size() - 1 - std::to_string(task).size()) == "_" + std::to_string(task))
          return id;
        a = e + 1;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return {};
  }
  /// Waits until the job named `prefix`... in the shard store `db` runs with
  /// its cursor at `cursor` or beyond (at most `limit_s`; read without waiting on the writer).
  static bool wait_for_job(const fs::path& db, const std::string& prefix, int64_t cursor, int limit_s) {
    const auto t0 = std::chrono::steady_clock::now();
    while (std::chrono::steady_clock::now() - t0 < std::chrono::seconds(limit_s)) {
      const auto st = job_state(db, prefix);
      if (st && st->status == "running" && st->cursor >= cursor) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }
  /// Plans the build of `base` into `plan` in `n` shards.
  static ShellResult plan(const ShardedBuild& b, const fs::path& base, const fs::path& plan_dir, int n,
                          const fs::path& samples) {
    const auto words = [](const std::vector<std::string>& v) {
      std::string s;
      for (size_t i = 0; i + 2 < v.size(); ++i) s += (i ? " " : "") + v[i];  // less the trailing --chunk-frames K
      return s;
    };
    return run_egocap(fmt::format(
        "slurm plan --db '{}' --shards {} --out '{}' --chunk-frames {} --cpus-per-task 1 --args 'annotate={}' "
        "--args 'augment={}'",
        base.string(), n, plan_dir.string(), kShardChunk, words(b.annotate_args()),
        words(b.augment_args(samples))));
  }

  static inline fs::path state_;
  static inline bool started_ = false;
  static inline std::string start_output_;
};

TEST_F(SlurmCluster, PlannedFourShardBuildGivesTheBytesOfOneProcessAndResubmitsOnlyWhatIsMissing) {
  ShardedBuild b = make_sharded_build("slurm_build");
  const fs::path base = b.work / "base.db", single = b.work / "single.db", samples = b.work / "samples";
  ASSERT_NO_FATAL_FAILURE(run_single_process(b, base, single, samples));
  const BuildBytes want = read_build(b, single, samples, b.work / "coco-single");
  ASSERT_EQ(want.samples.size(), 3u * kShardFrames);

  {  // the planned build, N = 4
    SCOPED_TRACE("4 shards");
    fs::remove_all(samples);
    const fs::path plan_dir = b.work / "plan4";
    const auto p = plan(b, base, plan_dir, 4, samples);
    ASSERT_EQ(p.exit_code, 0) << p.output;
    const auto t0 = std::chrono::steady_clock::now();
    const auto s = run_shell(fmt::format("'{}'", (plan_dir / "submit.sh").string()));
    ASSERT_EQ(s.exit_code, 0) << s.output;
    ASSERT_TRUE(wait_queue_empty(600)) << "the build did not end in 10 minutes";
    std::printf("4 shards on the one-node cluster: %.1f s from submit to the last merge\n",
                std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    ASSERT_TRUE(fs::exists(plan_dir / "augment.done")) << test::read_text(plan_dir / "logs/03-augment-merge.log");
    const BuildBytes got = read_build(b, plan_dir / "augment.db", samples, b.work / "coco-4");
    EXPECT_EQ(compare_builds(want, got), "");
    // Everything done: submit.sh submits nothing.
    const auto again = run_shell(fmt::format("'{}'", (plan_dir / "submit.sh").string()));
    EXPECT_EQ(again.exit_code, 0) << again.output;
    EXPECT_NE(again.output.find("every stage of this plan is done"), std::string::npos) << again.output;
  }
  {  // N = 2: track-rig's shard 2 cancelled while it runs, augment's shard 1 requeued while it runs
    SCOPED_TRACE("2 shards, one cancelled, one requeued");
    fs::remove_all(samples);
    const fs::path plan_dir = b.work / "plan2";
    const auto p = plan(b, base, plan_dir, 2, samples);
    ASSERT_EQ(p.exit_code, 0) << p.output;
    const auto s = run_shell(fmt::format("'{}'", (plan_dir / "submit.sh").string()));
    ASSERT_EQ(s.exit_code, 0) << s.output;
    const std::string victim = wait_running("egocap-01-track-rig", 2, 300);
    ASSERT_FALSE(victim.empty()) << "track-rig's shard 2 never ran";
    // Mid-way: once its first batch of 10 frames (20-29) is committed, 10 to go.
    ASSERT_TRUE(wait_for_job(plan_dir / "shards/track-rig-2.db", "track-rig:", 30, 120))
        << "track-rig's shard 2 never reached frame 30 while running";
    ASSERT_EQ(run_shell("scancel '" + victim + "'").exit_code, 0);
    // What waited on it is cancelled (--kill-on-invalid-dep): the queue empties.
    ASSERT_TRUE(wait_queue_empty(300));
    EXPECT_FALSE(fs::exists(plan_dir / "shards/track-rig-2.done"));
    EXPECT_TRUE(fs::exists(plan_dir / "shards/track-rig-2.db"));  // what it did is kept, to resume
    EXPECT_FALSE(fs::exists(plan_dir / "track-rig.done"));

    const auto s2 = run_shell(fmt::format("'{}'", (plan_dir / "submit.sh").string()));
    ASSERT_EQ(s2.exit_code, 0) << s2.output;
    const std::string requeued = wait_running("egocap-03-augment", 1, 300);
    ASSERT_FALSE(requeued.empty()) << "augment's shard 1 never ran";
    // While it runs: once its job is in its shard store (60 images to render, ~2 s of work).
    ASSERT_TRUE(wait_for_job(plan_dir / "shards/augment-1.db", "augment", 0, 120))
        << "augment's shard 1 never began its job";
    EXPECT_EQ(run_shell("scontrol requeue '" + requeued + "'").exit_code, 0);
    // Slurm holds a requeued job back (its begin time moves ~2 minutes on): once it is pending
    // again, let it start, but not within the second it was requeued in. slurmd revokes the
    // previous run's job credential at the requeue, to the second, and a start within that
    // second is refused as revoked: "Killing non-startable batch JobId=30: Job credential
    // revoked", the task fails and the merge after it is cancelled (slurmctld.log of a run
    // that started it 0.6 s after the requeue).
    for (int i = 0; i < 200; ++i) {
      const auto st = run_shell("squeue -h -j '" + requeued + "' -o %t");
      if (st.output.rfind("PD", 0) == 0) {
        std::this_thread::sleep_for(std::chrono::seconds(2));
        EXPECT_EQ(run_shell("scontrol update JobId='" + requeued + "' StartTime=now").exit_code, 0);
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    ASSERT_TRUE(wait_queue_empty(600));
    ASSERT_TRUE(fs::exists(plan_dir / "augment.done")) << test::read_text(plan_dir / "logs/03-augment-merge.log");
    // Resubmitted: track-rig's shard 1 ran once (its log has one run), shard 2 twice.
    EXPECT_NE(test::read_text(plan_dir / "logs/01-track-rig-2.log").find("resuming"), std::string::npos)
        << test::read_text(plan_dir / "logs/01-track-rig-2.log");
    const BuildBytes got = read_build(b, plan_dir / "augment.db", samples, b.work / "coco-2");
    EXPECT_EQ(compare_builds(want, got), "");
  }
}

}  // namespace
}  // namespace egocap::test::e2e
