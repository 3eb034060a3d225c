// Kill and resume (DESIGN.md: "A resumed job gives the bytes an uninterrupted
// one gives"): `egocap track-rig`, `annotate`, `augment` and `export coco`, each killed with
// SIGKILL at several points of its job and run again until it completes, must
// leave the store (every table, row by row) and augment's sample files exactly
// as one uninterrupted run leaves them.
//
// Session: `egocap synth`, checkerboard rig board, 8 static cameras, 640x512,
// 40 frames of the walk, no calibration sequences (tests/capture/synth_util.h's
// cache, rendered once per renderer build). The checkerboard is the board where
// track-rig carries state from frame to frame: its search regions, its
// prediction-guided corners and the constant-velocity extrapolation all start
// from the previous frames' poses, so a resume that forgets them tracks the
// first frames after it differently. A few frames are spoilt in a linked
// copy of the session (spoilt_session): a lost board just before a kill
// point, an unreadable and a missing image, so the resumes also cross a gap
// that is bridged at the job's end and the image statuses track-rig records.
//
// Each stage starts from the store the uninterrupted pipeline had before it
// (a copy), so a fault in one stage does not show up as a fault of the next.
// Kills: the child runs in slices (4 ms; 0.2 ms for annotate, whose batches
// of 5 frames take ~2 ms) and is stopped (SIGSTOP) in between; while it is
// stopped the test reads the job's cursor from the store, and once the cursor
// has reached the kill point the child is killed where it stands, somewhere
// inside the next batch. Every kill point is reached whatever the machine's
// speed; the child is never killed before it, and at most a slice after it.
// After every kill: PRAGMA integrity_check = ok and the job not done. A
// kill waits for the child to hold the job's lock as well (it has passed
// begin_or_resume_job), so that a kill at a cursor the job already has lands
// in its work after the resume, not in its start-up.
//
// Kill points: CI runs the three hand-chosen ones per command below (the
// test's wall time is CI's budget). EGOCAP_KILL_POINTS=N runs N per command,
// spread over every cursor the job commits and, at each, over the first
// slices of the batch after it (~20 per command: EGOCAP_KILL_POINTS=20, about
// 4 minutes on 2 cores).
//
// export coco has no job: it writes every file again, each atomically
// (temporary + rename). It is killed once its output folder holds a number
// of files; after each kill every file under its final name is whole (the
// uninterrupted run's bytes) and the rerun gives the uninterrupted folder,
// with no temporary left behind.
//
// The store dump leaves out only the columns that hold wall-clock times:
// schema_migrations.applied_at, sessions.created_at, jobs.started_at and
// jobs.updated_at (SQLite's strftime('now') when the row was written). Row ids
// stay in: a resumed job must not leave rows behind that renumber the others.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fcntl.h>
#include <spawn.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>

#include "core/json_io.h"
#include "tests/capture/synth_util.h"
#include "tests/e2e/store_dump.h"
#include "tests/test_paths.h"

namespace {

namespace fs = std::filesystem;
namespace test = egocap::test;
using namespace egocap::test::e2e;
using egocap::read_json_file;
using egocap::write_json_file;

constexpr int kFrames = 40;

/// For the report: how the rig poses of two track-rig dumps differ (frames,
/// largest translation and rotation change, status or view-count changes).
std::string rig_pose_changes(const std::vector<std::string>& a, const std::vector<std::string>& b) {
  const auto rows = [](const std::vector<std::string>& dump) {
    std::map<std::string, std::vector<std::string>> out;
    for (const auto& line : dump) {
      if (line.rfind("rig_poses ", 0) != 0) continue;
      std::vector<std::string> f;
      std::istringstream in(line);
      for (std::string w; in >> w;) f.push_back(w);
      out[f.at(1)] = f;
    }
    return out;
  };
  const auto ra = rows(a), rb = rows(b);
  int frames = 0;
  double max_mm = 0, max_deg = 0;
  std::string changes;
  for (const auto& [frame, x] : ra) {
    if (!rb.count(frame) || rb.at(frame) == x) continue;
    const auto& y = rb.at(frame);
    ++frames;
    if (x.at(9) != y.at(9) || x.at(10) != y.at(10))
      changes += fmt::format(" frame id {}: {} {} views -> {} {} views;", frame, x.at(9), x.at(10), y.at(9), y.at(10));
    if (x.at(2) == "NULL" || y.at(2) == "NULL") continue;
    const auto num = [](const std::string& v) { return std::strtod(v.c_str(), nullptr); };
    double dt2 = 0, dot = 0;
    for (int k = 6; k < 9; ++k) dt2 += (num(x.at(k)) - num(y.at(k))) * (num(x.at(k)) - num(y.at(k)));
    for (int k = 2; k < 6; ++k) dot += num(x.at(k)) * num(y.at(k));
    max_mm = std::max(max_mm, 1e3 * std::sqrt(dt2));
    max_deg = std::max(max_deg, 2 * std::acos(std::min(1.0, std::abs(dot))) * 180 / 3.14159265358979);
  }
  return fmt::format("{} rig poses differ, up to {:.3f} mm and {:.4f} deg;{}", frames, max_mm, max_deg, changes);
}

/// `root` with a few frames spoilt, so that track-rig also resumes across a
/// lost board, an unreadable and a missing image (everything but the static
/// views linked; session.json points the static views at linked copies):
///   - frame 19, every static view plain grey: the board is lost; frame 20,
///     the first of the batch after a kill at cursor 20, is predicted from
///     frame 18, and frame 19 is bridged (interpolated) at the job's end;
///   - frame 22, cam03: a file that does not decode (recorded unreadable);
///   - frame 25, cam05: no file (recorded missing at ingest).
fs::path spoilt_session(const fs::path& root, const fs::path& dir) {
  fs::remove_all(dir);
  fs::create_directories(dir);
  for (const auto& e : fs::directory_iterator(root))
    if (e.path().filename() != "session.json") fs::create_symlink(fs::absolute(e.path()), dir / e.path().filename());
  nlohmann::json manifest = read_json_file(root / "session.json");
  for (auto& q : manifest.at("sequences")) {
    if (q.at("name") != "walk") continue;
    for (auto& [cam, view] : q.at("static_views").items()) {
      const std::string pattern = view.at("images").get<std::string>();  // sequences/walk/static/<cam>/%06d.png
      const fs::path from = root / fs::path(pattern).parent_path(), to = dir / "static_spoilt" / cam;
      fs::create_directories(to);
      for (int i = 0; i < kFrames; ++i) {
        const std::string name = fmt::format("{:06d}.png", i);
        if (i == 19) {
          const cv::Mat image = cv::imread((from / name).string(), cv::IMREAD_UNCHANGED);
          cv::imwrite((to / name).string(), cv::Mat(image.size(), image.type(), cv::Scalar::all(128)));
        } else if (i == 22 && cam == "cam03") {
          std::ofstream(to / name) << "not a PNG";
        } else if (!(i == 25 && cam == "cam05")) {
          fs::create_symlink(from / name, to / name);
        }
      }
      view["images"] = fmt::format("static_spoilt/{}/%06d.png", cam);
    }
  }
  write_json_file(dir / "session.json", manifest);
  return dir;
}

// --- the kill/resume loop -----------------------------------------------------

/// Where to kill: once the job's cursor has reached `cursor` and the child
/// holds the job's lock (it has passed begin_or_resume_job: it is working,
/// not starting up), after `extra_slices` more slices.
struct KillPoint {
  int64_t cursor = 0;
  int extra_slices = 0;
};

/// Whether some process holds a lock on the store's job-lock file
/// (storage/store.h: a running job holds one byte of "<store>-jobs.lock").
bool job_lock_held(const fs::path& db) {
  const int fd = ::open((db.string() + "-jobs.lock").c_str(), O_RDWR | O_CLOEXEC);
  if (fd < 0) return false;
  struct flock fl {};
  fl.l_type = F_WRLCK;
  fl.l_whence = SEEK_SET;
  fl.l_start = 0;
  fl.l_len = 0;  // the whole file
  const bool held = ::fcntl(fd, F_OFD_GETLK, &fl) == 0 && fl.l_type != F_UNLCK;
  ::close(fd);
  return held;
}

/// The kill points of a command whose cursor moves in steps of `step` up to
/// `job_end`: the hand-chosen `ci` ones (the default, what CI runs), or with
/// EGOCAP_KILL_POINTS=N, N points spread over every cursor the job commits
/// (0, step, 2 step, ...) and, at each cursor, over the first
/// `spread_slices` slices of the batch after it (the next batch's work, its
/// commit, the resume after a kill at the same cursor).
std::vector<KillPoint> kill_points(const std::vector<int64_t>& ci, int64_t step, int64_t job_end, int spread_slices) {
  std::vector<KillPoint> out;
  const char* env = std::getenv("EGOCAP_KILL_POINTS");
  const int n = env ? std::atoi(env) : 0;
  if (n <= 0) {
    for (const int64_t c : ci) out.push_back({c, 0});
    return out;
  }
  std::vector<int64_t> cursors;
  for (int64_t c = 0; c < job_end; c += step) cursors.push_back(c);
  const int per = (n + static_cast<int>(cursors.size()) - 1) / static_cast<int>(cursors.size());
  for (int k = 0; k < n; ++k) {
    const size_t c = static_cast<size_t>(k) / static_cast<size_t>(per);
    const int j = k % per;
    out.push_back({cursors.at(std::min(c, cursors.size() - 1)), j * spread_slices / per});
  }
  return out;
}

struct KillRecord {
  int64_t target = 0;
  int extra_slices = 0;
  int64_t seen = -1;    ///< the cursor read while the child was stopped
  int64_t cursor = -1;  ///< the cursor after the kill: where the rerun resumes
};

/// Runs `args` on `db` (its job's name starts with `job_prefix`), killing it
/// with SIGKILL once the job's cursor has reached each of `kill_at` in turn,
/// then runs it to its end. The child runs in slices of `slice_us` between
/// stops: shorter than one of its batches. Returns the kills; checks the store
/// after each.
std::vector<KillRecord> kill_and_resume(const std::vector<std::string>& args, const fs::path& db,
                                        const std::string& job_prefix, const std::vector<KillPoint>& kill_at,
                                        int64_t job_end, int slice_us, const fs::path& log) {
  std::vector<KillRecord> kills;
  for (const auto& [target, extra_slices] : kill_at) {
    SCOPED_TRACE(fmt::format("kill at cursor {} + {} slices", target, extra_slices));
    const pid_t pid = spawn_cli(args, log);
    if (pid < 0) {
      ADD_FAILURE() << "cannot start " << EGOCAP_CLI;
      return kills;
    }
    KillRecord k{target, extra_slices, -1, -1};
    int status = 0;
    bool ended = false;
    int reached = -1;  // slices since the kill condition first held
    Db reader(db, SQLITE_OPEN_READONLY);  // each query reads the last commit the WAL index shows
    for (;;) {
      std::this_thread::sleep_for(std::chrono::microseconds(slice_us));
      if (kill(pid, SIGSTOP) != 0) break;
      if (waitpid(pid, &status, WUNTRACED) != pid || !WIFSTOPPED(status)) {
        ended = true;  // it exited during the slice
        break;
      }
      const auto st = job_state(reader.h, job_prefix);
      if (reached < 0 && st && st->cursor >= target && job_lock_held(db)) reached = 0;
      if (reached >= 0 && reached++ >= extra_slices) {
        kill(pid, SIGKILL);
        waitpid(pid, &status, 0);
        k.seen = st ? st->cursor : -1;
        break;
      }
      kill(pid, SIGCONT);
    }
    sqlite3_close(reader.h);
    reader.h = nullptr;
    if (ended || k.seen < 0) {
      ADD_FAILURE() << "the job ended before its cursor reached " << target << "\n" << test::read_text(log);
      return kills;
    }
    EXPECT_EQ(integrity_check(db), "ok");
    // The cursor may be one commit past the one seen: a child stopped inside
    // a commit has written the WAL's commit frame but not yet published it in
    // the WAL index; the next open recovers it, and the job resumes after it.
    const auto after = job_state(db, job_prefix);
    EXPECT_TRUE(after && after->status == "running" && after->cursor >= k.seen && after->cursor <= job_end)
        << "after the kill: cursor " << (after ? after->cursor : -1) << " (seen " << k.seen << "), status "
        << (after ? after->status : "none");
    k.cursor = after ? after->cursor : -1;
    kills.push_back(k);
  }
  EXPECT_EQ(run_cli(args, log), 0) << test::read_text(log);
  EXPECT_EQ(integrity_check(db), "ok");
  const auto done = job_state(db, job_prefix);
  EXPECT_TRUE(done && done->status == "done") << "the resumed job did not finish";
  return kills;
}

std::string kills_text(const std::vector<KillRecord>& kills) {
  std::string s = fmt::format(" {} points:", kills.size());
  for (const auto& k : kills)
    s += k.extra_slices ? fmt::format(" {} (target {}+{}, seen {})", k.cursor, k.target, k.extra_slices, k.seen)
                        : fmt::format(" {} (target {}, seen {})", k.cursor, k.target, k.seen);
  return s;
}

/// Regular files under `dir`, temporaries included.
int count_files(const fs::path& dir) {
  int n = 0;
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(dir, ec); !ec && it != fs::recursive_directory_iterator();
       it.increment(ec))
    n += it->is_regular_file(ec) ? 1 : 0;
  return n;
}

TEST(KillResume, TrackRigAnnotateAugmentGiveTheBytesOfAnUninterruptedRun) {
  const auto t0 = std::chrono::steady_clock::now();
  const fs::path rendered = test::fixture_session("kill-checkerboard-s1");
  ASSERT_TRUE(fs::exists(rendered / "session.json"));
  const fs::path work = fs::path(EGOCAP_TEST_TMP) / fmt::format("kill_resume_{}", ::getpid());
  fs::remove_all(work);
  fs::create_directories(work);
  const fs::path session = spoilt_session(rendered, work / "session");
  const fs::path log = work / "cli.log";
  // Every run uses these paths (the store keeps the session's and augment's
  // output folder's absolute paths); the references are copies.
  const fs::path db = work / "labels.db", out = work / "samples";
  const std::string dbs = db.string();
  const double mocap_offset_s =
      read_json_file(session / "truth/mocap.json").at("sequences").at("walk").at("mocap_offset_s").get<double>();
  const std::vector<std::string> track = {"track-rig", "--db", dbs};
  // Batches of 5 frames: annotate's default (200) is one batch here.
  const std::vector<std::string> annotate = {"annotate",     "--db",           dbs,
                                             "--mapping",    "captury",        "--units",
                                             "mm",           "--axes",         "zxy",
                                             "--mocap-offset", fmt::format("{:.9f}", mocap_offset_s),
                                             "--batch-frames", "5"};
  const std::vector<std::string> augment = {"augment", "--db",      dbs,   "--out",   out.string(), "--per-frame",
                                            "1",       "--threads", "2",   "--seed",  "7"};

  // The uninterrupted pipeline.
  ASSERT_EQ(run_cli({"ingest", session.string(), "--db", dbs}, log), 0) << test::read_text(log);
  copy_store(db, work / "ingested.db");
  auto t = std::chrono::steady_clock::now();
  ASSERT_EQ(run_cli(track, log), 0) << test::read_text(log);
  const double track_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
  const auto ref_track = dump_store(db);
  copy_store(db, work / "tracked.db");
  {  // what the spoilt frames must give (else the resume across them is not tested)
    Db d(db, SQLITE_OPEN_READONLY);
    const auto status = query(d.h, "SELECT f.frame_index, p.status FROM rig_poses p JOIN frames f ON f.id = p.frame_id "
                                   "WHERE f.frame_index BETWEEN 18 AND 20 ORDER BY 1");
    ASSERT_EQ(status.size(), 3u);
    EXPECT_EQ(status[1].at(1), "'interpolated'");
    EXPECT_NE(status[2].at(1), "'missing'");
    EXPECT_EQ(query(d.h, "SELECT status FROM frame_images WHERE status <> 'ok' ORDER BY status").size(), 2u);
  }
  t = std::chrono::steady_clock::now();
  ASSERT_EQ(run_cli(annotate, log), 0) << test::read_text(log);
  const double annotate_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
  const auto ref_annotate = dump_store(db);
  copy_store(db, work / "annotated.db");
  t = std::chrono::steady_clock::now();
  ASSERT_EQ(run_cli(augment, log), 0) << test::read_text(log);
  const double augment_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
  const auto ref_augment = dump_store(db);
  const auto ref_files = read_tree(out);
  // 40 frames x (left, right, right mirrored onto left) labelled images, one sample each.
  ASSERT_EQ(ref_files.size(), 3u * kFrames);
  std::printf("uninterrupted: track-rig %.1f s, annotate %.1f s, augment %.1f s\n", track_s, annotate_s, augment_s);

  {  // track-rig: batches of 10 frames, cursor = next frame.
    SCOPED_TRACE("track-rig");
    copy_store(work / "ingested.db", db);
    const auto kills = kill_and_resume(track, db, "track-rig:", kill_points({10, 20, 30}, 10, kFrames, 50), kFrames, 4000, log);
    const auto got = dump_store(db);
    EXPECT_TRUE(got == ref_track) << "track-rig killed at" << kills_text(kills) << ": " << diff_lines(ref_track, got);
    std::printf("track-rig killed at cursor%s: store %s (%s)\n", kills_text(kills).c_str(),
                got == ref_track ? "identical" : "differs", rig_pose_changes(ref_track, got).c_str());
  }
  {  // annotate: batches of 5 frames, cursor = next frame.
    SCOPED_TRACE("annotate");
    copy_store(work / "tracked.db", db);
    const auto kills = kill_and_resume(annotate, db, "annotate:", kill_points({5, 20, 35}, 5, kFrames, 10), kFrames, 200, log);
    const auto got = dump_store(db);
    EXPECT_TRUE(got == ref_annotate) << "annotate killed at" << kills_text(kills) << ": "
                                     << diff_lines(ref_annotate, got);
    std::printf("annotate killed at cursor%s: store %s\n", kills_text(kills).c_str(),
                got == ref_annotate ? "identical" : "differs");
  }
  {  // augment: chunks of 32 images, cursor = images done.
    SCOPED_TRACE("augment");
    copy_store(work / "annotated.db", db);
    fs::remove_all(out);
    const auto kills = kill_and_resume(augment, db, "augment", kill_points({0, 32, 96}, 32, 3 * kFrames, 50), 3 * kFrames,
                                       4000, log);
    const auto got = dump_store(db);
    EXPECT_TRUE(got == ref_augment) << "augment killed at" << kills_text(kills) << ": " << diff_lines(ref_augment, got);
    const auto files = read_tree(out);
    std::vector<std::string> differ;
    for (const auto& [name, bytes] : ref_files)
      if (!files.count(name) || files.at(name) != bytes) differ.push_back(name);
    for (const auto& [name, bytes] : files)
      if (!ref_files.count(name)) differ.push_back(name + " (not in the uninterrupted run)");
    EXPECT_TRUE(differ.empty()) << differ.size() << " of " << ref_files.size() << " files differ, first "
                                << differ.front();
    std::printf("augment killed at cursor%s: store %s, %zu of %zu files differ\n", kills_text(kills).c_str(),
                got == ref_augment ? "identical" : "differs", differ.size(), ref_files.size());
  }
  {  // export coco (no job: it writes every file again, each atomically):
     // killed once the output folder holds a number of files, then run again.
    SCOPED_TRACE("export coco");
    const fs::path coco = work / "coco";
    const std::vector<std::string> exporter = {"export", "coco", "--db", dbs, "--out", coco.string(), "--images", "copy"};
    copy_store(work / "annotated.db", db);
    fs::remove_all(coco);
    t = std::chrono::steady_clock::now();
    ASSERT_EQ(run_cli(exporter, log), 0) << test::read_text(log);
    const double export_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
    const auto ref_coco = read_tree(coco);
    ASSERT_EQ(ref_coco.size(), 2u + 3u * kFrames);  // train.json, validation.json, the images
    const auto ref_export_store = dump_store(db);     // it records what it decoded (frame_images)
    fs::remove_all(coco);
    copy_store(work / "annotated.db", db);
    std::vector<int> targets = {1, 40, 100};
    if (const char* env = std::getenv("EGOCAP_KILL_POINTS"); env && std::atoi(env) > 0) {
      targets.clear();
      const int n = std::atoi(env);
      for (int k = 0; k < n; ++k) targets.push_back(k * static_cast<int>(ref_coco.size()) / n);
    }
    std::string points;
    for (const int target : targets) {
      const pid_t pid = spawn_cli(exporter, log);
      ASSERT_GT(pid, 0);
      int status = 0, seen = -1;
      for (;;) {
        std::this_thread::sleep_for(std::chrono::microseconds(2000));
        if (kill(pid, SIGSTOP) != 0) break;
        if (waitpid(pid, &status, WUNTRACED) != pid || !WIFSTOPPED(status)) break;  // it ended
        if (const int n = count_files(coco); n >= target) {
          kill(pid, SIGKILL);
          waitpid(pid, &status, 0);
          seen = n;
          break;
        }
        kill(pid, SIGCONT);
      }
      ASSERT_GE(seen, 0) << "export coco ended before the folder held " << target << " files";
      points += fmt::format(" {}", seen);
      // What is there under a final name is whole: the uninterrupted run's bytes.
      for (const auto& [name, bytes] : read_tree(coco)) {
        if (name.find(".tmp") != std::string::npos) continue;
        ASSERT_TRUE(ref_coco.count(name)) << name;
        EXPECT_TRUE(bytes == ref_coco.at(name)) << name << ": a partial file after a kill at " << seen << " files";
      }
      EXPECT_EQ(integrity_check(db), "ok");
    }
    EXPECT_EQ(run_cli(exporter, log), 0) << test::read_text(log);
    const auto got = read_tree(coco);
    EXPECT_TRUE(got == ref_coco) << got.size() << " files after the rerun, " << ref_coco.size() << " expected";
    const auto got_store = dump_store(db);
    EXPECT_TRUE(got_store == ref_export_store) << "the store after the killed exports: "
                                               << diff_lines(ref_export_store, got_store);
    std::printf("export coco (%.1f s uninterrupted) killed at %zu points, files present:%s; rerun %s\n", export_s,
                targets.size(), points.c_str(), got == ref_coco ? "identical" : "differs");
  }
  std::printf("kill/resume test: %.1f s\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  if (!HasFailure()) fs::remove_all(work);
}

}  // namespace
