// Issue 22: a store has one writer per job, and a full disk under the store
// loses nothing.
//   - Two `egocap annotate` on one store: the second, started while the
//     first is inside its job (stopped there with SIGSTOP, so the overlap is
//     certain), refuses at once with a message that says another process
//     runs the job, writes nothing and exits 1; the first then completes, and
//     the store is row for row the one an uninterrupted run gives (no
//     duplicated or renumbered rows); integrity_check ok. Once the first is
//     done, the same command again finds the job done and changes nothing.
//   - `egocap annotate` with its store on a full disk (a 16 MiB tmpfs,
//     mounted by the test as root, filled part way): exit 1 with SQLite's
//     "database or disk is full", the store intact (integrity_check ok,
//     the job not done, every committed batch whole), and once the space is
//     back the same command resumes it to the uninterrupted run's rows.
//     Where mounting is refused the test skips, except under CI=true.
//
// Session: the kill/resume test's (kill-checkerboard-s1, 40 frames), rig
// poses from the session's truth (so that the test does not run track-rig:
// tests/e2e/kill_resume_test.cpp covers it), annotate in batches of 5 frames.
#include <gtest/gtest.h>

#include <gmock/gmock.h>

#include <chrono>
#include <csignal>
#include <cstdlib>
#include <thread>

#include <sys/statvfs.h>

#include "core/json_io.h"
#include "storage/store.h"
#include "tests/e2e/store_dump.h"

namespace egocap {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using namespace egocap::test::e2e;

/// The session, a store with its rig poses (truth) and the uninterrupted
/// annotate run's dump.
struct Annotated {
  fs::path work, session, base_db, log;
  std::vector<std::string> annotate_args;  ///< without --db
  std::vector<std::string> reference;      ///< dump after an uninterrupted annotate
};

std::vector<std::string> with_db(std::vector<std::string> args, const fs::path& db) {
  args.insert(args.begin() + 1, {"--db", db.string()});
  return args;
}

Annotated prepare(const std::string& name) {
  Annotated a;
  a.session = test::fixture_session("kill-checkerboard-s1");
  a.work = fs::path(EGOCAP_TEST_TMP) / fmt::format("{}_{}", name, ::getpid());
  fs::remove_all(a.work);
  fs::create_directories(a.work);
  a.log = a.work / "cli.log";
  a.base_db = a.work / "base.db";
  EXPECT_EQ(run_cli({"ingest", a.session.string(), "--db", a.base_db.string()}, a.log), 0) << test::read_text(a.log);
  {
    storage::Store store = storage::Store::open(a.base_db);
    const auto session = store.sessions().at(0);
    const auto seq = store.find_sequence(session.id, "walk");
    const auto frames = store.frames(*seq);
    const nlohmann::json truth = read_json_file(a.session / "truth/walk/rig_poses.json");
    std::vector<storage::RigPoseRow> rows;
    for (const auto& f : truth.at("frames")) {
      const auto& t = f.at("world_from_rig");
      const auto& q = t.at("rotation_wxyz");
      const auto& p = t.at("translation_m");
      storage::RigPoseRow r;
      r.frame = frames.at(f.at("frame").get<size_t>()).id;
      r.world_from_rig = Rigid3(Eigen::Quaterniond(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(),
                                                   q[3].get<double>()),
                                Vec3(p[0].get<double>(), p[1].get<double>(), p[2].get<double>()));
      r.num_views = 8;
      rows.push_back(r);
    }
    store.upsert_rig_poses(rows);
  }
  const double mocap_offset_s =
      read_json_file(a.session / "truth/mocap.json").at("sequences").at("walk").at("mocap_offset_s").get<double>();
  a.annotate_args = {"annotate", "--mapping", "captury", "--units", "mm", "--axes", "zxy",
                     "--mocap-offset", fmt::format("{:.9f}", mocap_offset_s), "--batch-frames", "5"};
  const fs::path ref = a.work / "reference.db";
  copy_store(a.base_db, ref);
  EXPECT_EQ(run_cli(with_db(a.annotate_args, ref), a.log), 0) << test::read_text(a.log);
  a.reference = dump_store(ref);
  return a;
}

/// Runs the child in slices of `slice_us` until the job's cursor reaches
/// `target`, and leaves it stopped (SIGSTOP) there: inside its job, between
/// or inside a batch. False when it ended first.
bool stop_inside_job(pid_t pid, const fs::path& db, const std::string& prefix, int64_t target, int slice_us) {
  Db reader(db, SQLITE_OPEN_READONLY);
  for (;;) {
    std::this_thread::sleep_for(std::chrono::microseconds(slice_us));
    int status = 0;
    if (kill(pid, SIGSTOP) != 0) return false;
    if (waitpid(pid, &status, WUNTRACED) != pid || !WIFSTOPPED(status)) return false;
    const auto st = job_state(reader.h, prefix);
    if (st && st->cursor >= target && st->status == "running") return true;
    kill(pid, SIGCONT);
  }
}

int wait_exit(pid_t pid) {
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

void second_annotate_refuses(const Annotated& a) {
  const fs::path db = a.work / "labels.db";
  copy_store(a.base_db, db);
  const auto args = with_db(a.annotate_args, db);

  const pid_t first = spawn_cli(args, a.log);
  ASSERT_GT(first, 0);
  struct Reap {  // a failed assertion below must not leave the stopped child behind
    pid_t pid;
    ~Reap() {
      if (pid > 0) {
        kill(pid, SIGKILL);
        waitpid(pid, nullptr, 0);
      }
    }
  } reap{first};
  ASSERT_TRUE(stop_inside_job(first, db, "annotate", 10, 300)) << "annotate ended before its cursor reached 10\n"
                                                               << test::read_text(a.log);
  const auto before = job_state(db, "annotate");
  const fs::path second_log = a.work / "second.log";
  const auto t0 = std::chrono::steady_clock::now();
  const int second = run_cli(args, second_log);
  const double second_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const std::string second_out = test::read_text(second_log);
  std::printf("second annotate (the first stopped at cursor %lld): exit %d after %.2f s\n%s",
              static_cast<long long>(before ? before->cursor : -1), second, second_s, second_out.c_str());
  EXPECT_EQ(second, 1) << second_out;
  EXPECT_THAT(second_out, HasSubstr("is being run by another process")) << second_out;
  EXPECT_LT(second_s, 5.0) << "the second writer must refuse, not wait for SQLite's lock";
  const auto after = job_state(db, "annotate");
  ASSERT_TRUE(before && after);
  EXPECT_EQ(after->cursor, before->cursor) << "the refused writer moved the job";
  EXPECT_EQ(after->status, "running");

  kill(first, SIGCONT);
  reap.pid = -1;
  EXPECT_EQ(wait_exit(first), 0) << test::read_text(a.log);
  EXPECT_EQ(integrity_check(db), "ok");
  const auto got = dump_store(db);
  EXPECT_TRUE(got == a.reference) << "the store differs from an uninterrupted run's";

  // The job done, the same command finds nothing to do and changes nothing.
  EXPECT_EQ(run_cli(args, a.log), 0) << test::read_text(a.log);
  EXPECT_TRUE(dump_store(db) == a.reference);
}

int shell(const std::string& cmd) { return std::system((cmd + " > /dev/null 2>&1").c_str()); }

uint64_t available_bytes(const fs::path& dir) {
  struct statvfs s {};
  if (::statvfs(dir.c_str(), &s) != 0) return 0;
  return static_cast<uint64_t>(s.f_bavail) * s.f_frsize;
}

void annotate_on_a_full_disk(const Annotated& a) {
  const fs::path mount = a.work / "small_disk";
  fs::create_directories(mount);
  if (shell(fmt::format("mount -t tmpfs -o size=16m tmpfs '{}'", mount.string())) != 0) {
    if (test::under_ci()) FAIL() << "CI=true but mounting a tmpfs failed (uid " << ::getuid() << ")";
    GTEST_SKIP() << "no small filesystem (mounting a tmpfs needs root): the full-disk part is skipped";
  }
  struct Unmount {
    fs::path dir;
    ~Unmount() {
      if (shell(fmt::format("umount '{}' || umount -l '{}'", dir.string(), dir.string())) != 0)
        ADD_FAILURE() << "cannot unmount " << dir;
    }
  } unmount{mount};
  const fs::path db = mount / "labels.db";
  copy_store(a.base_db, db);
  const uint64_t store_bytes = fs::file_size(db);
  // 400 KiB free: a batch of 5 frames adds 60-100 KiB of WAL (16 KiB pages),
  // so a few batches commit before the disk is full (cursor 10-25 of 40 here).
  const uint64_t leave = 400 << 10;
  {
    std::FILE* f = std::fopen((mount / "filler.bin").c_str(), "wb");
    ASSERT_NE(f, nullptr);
    static const std::string chunk(1 << 16, 'x');
    while (available_bytes(mount) > leave + chunk.size() && std::fwrite(chunk.data(), 1, chunk.size(), f) == chunk.size())
      std::fflush(f);
    std::fclose(f);
  }
  const auto args = with_db(a.annotate_args, db);
  const fs::path full_log = a.work / "full.log";
  const int full = run_cli(args, full_log);
  const std::string out = test::read_text(full_log);
  const auto st = job_state(db, "annotate");
  std::printf("annotate onto the full disk (store %llu bytes, %llu free): exit %d, cursor %lld of 40\n%s",
              static_cast<unsigned long long>(store_bytes), static_cast<unsigned long long>(available_bytes(mount)), full,
              static_cast<long long>(st ? st->cursor : -1), out.c_str());
  EXPECT_EQ(full, 1) << out;
  EXPECT_THAT(out, HasSubstr("disk is full")) << out;
  EXPECT_THAT(out, HasSubstr("run the same command again")) << out;
  EXPECT_EQ(integrity_check(db), "ok");
  ASSERT_TRUE(st.has_value()) << "no annotate job in the store";
  EXPECT_NE(st->status, "done");
  EXPECT_GT(st->cursor, 0) << "no batch committed: the test fills too much";
  EXPECT_LT(st->cursor, 40);
  // Whatever committed is whole: the labels of frames before the cursor only.
  {
    Db d(db, SQLITE_OPEN_READONLY);
    const auto rows = query(d.h, "SELECT ifnull(max(f.frame_index), -1) FROM labels_2d l JOIN frames f ON f.id = l.frame_id");
    ASSERT_EQ(rows.size(), 1u);
    EXPECT_LT(std::stoll(rows[0][0]), st->cursor) << "labels past the committed cursor";
  }
  // Still full: fails again, still resumable.
  EXPECT_EQ(run_cli(args, full_log), 1) << test::read_text(full_log);
  EXPECT_EQ(integrity_check(db), "ok");

  fs::remove(mount / "filler.bin");
  EXPECT_EQ(run_cli(args, a.log), 0) << test::read_text(a.log);
  EXPECT_EQ(integrity_check(db), "ok");
  const auto got = dump_store(db);
  EXPECT_TRUE(got == a.reference) << "the resumed store differs from an uninterrupted run's";
  std::error_code ec;
  fs::remove(db, ec);
}

// One test for both (one ingest and one uninterrupted annotate: CI's time).
TEST(StoreWriters, ASecondAnnotateIsRefusedAndAFullDiskUnderTheStoreLosesNothing) {
  const Annotated a = prepare("store_writers");
  ASSERT_FALSE(a.reference.empty());
  {
    SCOPED_TRACE("two annotates on one store");
    second_annotate_refuses(a);
  }
  {
    SCOPED_TRACE("annotate with its store on a full disk");
    annotate_on_a_full_disk(a);
  }
  if (!HasFailure()) fs::remove_all(a.work);
}

}  // namespace
}  // namespace egocap
