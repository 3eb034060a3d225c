// Issue 15 item 14's Must show: a full disk is a job failure, never silently
// lost output. Every stage that writes files runs through the `egocap`
// binary onto a small filesystem (a 12 MiB tmpfs, mounted by the test: CI and
// the development machines run as root; unmounted in the teardown) that fills
// part way; the command must exit non-zero, leave nothing half-written (no
// temporary, no partial file, no row without its file) and, for a resumable
// job, stay resumable; after the space is freed, the same command must
// complete and give the files of an uninterrupted run on a roomy disk, byte
// for byte:
//   - augment (--per-frame 4) and export coco (--images copy, mirrored
//     images flipped) on a 2-frame 320x256 synth session (labels: the
//     session's true 2D labels, mirrored as annotate mirrors them, so the test
//     does not depend on the annotate stage), ~7 MiB of samples;
//   - augment onto a read-only folder: refused before its job starts;
//   - synth itself (it publishes its session folder by rename);
//   - calibrate fisheye --out/--json and calibrate studio --out on Debian's
//     opencv-doc photos left01..07 (skipped where opencv-doc is not installed).
// Where mounting fails the test skips, except under CI=true, where it fails.

#include <sys/statvfs.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <string>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/image_io.h"
#include "core/json_io.h"
#include "core/skeleton.h"
#include "storage/store.h"
#include "tests/shell_command.h"
#include "tests/test_paths.h"

namespace egocap {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

using Result = test::ShellResult;

/// Every regular file under `dir`: relative path -> bytes.
std::map<std::string, std::string> files_under(const fs::path& dir) {
  std::map<std::string, std::string> out;
  if (!fs::exists(dir)) return out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (!e.is_regular_file()) continue;
    std::ifstream f(e.path(), std::ios::binary);
    out[e.path().lexically_relative(dir).generic_string()] =
        std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  }
  return out;
}

uint64_t bytes_of(const std::map<std::string, std::string>& files) {
  uint64_t n = 0;
  for (const auto& [name, bytes] : files) n += bytes.size();
  return n;
}

/// Names of leftovers a failed write must not leave: temporaries.
std::vector<std::string> temporaries_under(const fs::path& dir) {
  std::vector<std::string> out;
  if (!fs::exists(dir)) return out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (name.find(".tmp") != std::string::npos || name.find("synth-tmp") != std::string::npos)
      out.push_back(e.path().string());
  }
  return out;
}

/// What the disk listing shows side by side with the reference (names and sizes).
std::string listing(const std::map<std::string, std::string>& files) {
  std::string s;
  for (const auto& [name, bytes] : files) s += fmt::format("  {} {}\n", name, bytes.size());
  return s;
}

/// A size-limited tmpfs mounted at `dir` for the life of the object, and a
/// filler file to take its space away and give it back.
class SmallDisk {
 public:
  explicit SmallDisk(fs::path dir, const std::string& size = "12m") : dir_(std::move(dir)) {
    fs::create_directories(dir_);
    const std::string cmd = fmt::format("mount -t tmpfs -o size={} tmpfs '{}' 2>&1", size, dir_.string());
    FILE* p = popen(cmd.c_str(), "r");
    std::array<char, 512> buf{};
    size_t n = 0;
    while (p && (n = fread(buf.data(), 1, buf.size(), p)) > 0) error_.append(buf.data(), n);
    mounted_ = p && pclose(p) == 0;
    if (!mounted_) error_ = fmt::format("`{}` failed (uid {}): {}", cmd, ::getuid(), error_);
  }
  ~SmallDisk() {
    if (mounted_ && std::system(fmt::format("umount '{}' || umount -l '{}'", dir_.string(), dir_.string()).c_str()) != 0)
      ADD_FAILURE() << "cannot unmount " << dir_;
    std::error_code ec;
    fs::remove(dir_, ec);
  }
  bool mounted() const { return mounted_; }
  const std::string& error() const { return error_; }
  const fs::path& dir() const { return dir_; }

  uint64_t available() const {
    struct statvfs s {};
    if (::statvfs(dir_.c_str(), &s) != 0) return 0;
    return static_cast<uint64_t>(s.f_bavail) * s.f_frsize;
  }
  /// Writes a filler file so that about `leave_bytes` stay free (0: none at all).
  void fill_leaving(uint64_t leave_bytes) {
    const uint64_t avail = available();
    uint64_t want = avail > leave_bytes ? avail - leave_bytes : 0;
    std::FILE* f = std::fopen(filler().c_str(), "ab");
    ASSERT_NE(f, nullptr);
    static const std::string chunk(1 << 16, 'x');
    while (want > 0) {
      const size_t n = static_cast<size_t>(std::min<uint64_t>(want, chunk.size()));
      if (std::fwrite(chunk.data(), 1, n, f) != n) break;  // full
      want -= n;
    }
    std::fclose(f);
  }
  void free_filler() { fs::remove(filler()); }
  /// Remounts the filesystem read-only.
  bool read_only() {
    return std::system(fmt::format("mount -o remount,ro '{}' > /dev/null 2>&1", dir_.string()).c_str()) == 0;
  }

 private:
  fs::path filler() const { return dir_ / "filler.bin"; }
  fs::path dir_;
  bool mounted_ = false;
  std::string error_;
};

#define REQUIRE_SMALL_DISK(disk)                                                                        \
  do {                                                                                                  \
    if (!(disk).mounted()) {                                                                            \
      if (test::under_ci()) FAIL() << "CI=true but no small filesystem: " << (disk).error();                  \
      GTEST_SKIP() << "no small filesystem (mounting a tmpfs needs root): " << (disk).error();          \
    }                                                                                                   \
  } while (0)

fs::path work_dir() { return fs::path(EGOCAP_TEST_TMP) / fmt::format("e2e_disk_full_{}", ::getpid()); }

const std::string kSynthArgs = "--frames 2 --calib-frames 0 --cameras 2 --resolution 320x256 --seed 5 --threads 2";

/// The synth session and a store with its labels, made once for the suite.
class DiskFull : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    fs::remove_all(work_dir());
    fs::create_directories(work_dir());
    session_ = work_dir() / "session";
    db_ = work_dir() / "labels.sqlite";
    const Result synth = test::run_egocap(fmt::format("synth --out '{}' {}", session_.string(), kSynthArgs));
    ASSERT_EQ(synth.exit_code, 0) << synth.output;
    const Result ingest = test::run_egocap(fmt::format("ingest '{}' --db '{}'", session_.string(), db_.string()));
    ASSERT_EQ(ingest.exit_code, 0) << ingest.output;
    write_true_labels();
  }
  static void TearDownTestSuite() {
    std::error_code ec;
    fs::remove_all(work_dir(), ec);
  }

  /// The session's true labels as annotate would write them: every fisheye
  /// camera's own, and the right image mirrored onto the left camera
  /// (u' = width - 1 - u, left/right labels swapped).
  static void write_true_labels() {
    storage::Store store = storage::Store::open(db_);
    const auto session = store.sessions().at(0);
    std::map<std::string, storage::Stored<storage::CameraId, storage::CameraRow>> fisheyes;
    for (const auto& c : store.cameras(session.id))
      if (c.row.kind == storage::CameraKind::kFisheye) fisheyes.emplace(c.row.name, c);
    ASSERT_EQ(fisheyes.size(), 2u);
    const auto& left = fisheyes.at("fisheye_left");
    const auto& right = fisheyes.at("fisheye_right");
    std::vector<storage::Label2dRow> rows;
    for (const auto& q : store.sequences(session.id)) {
      if (q.row.kind != storage::SequenceKind::kCapture) continue;
      const auto frames = store.frames(q.id);
      for (const auto* cam : {&left, &right}) {
        const nlohmann::json truth =
            read_json_file(session_ / "truth" / q.row.name / ("labels2d_" + cam->row.name + ".json"));
        for (const auto& f : truth["frames"]) {
          const storage::FrameId fid = frames.at(f["frame"].get<size_t>()).id;
          const int width = cam->row.model["width"].get<int>();
          for (int l = 0; l < kNumLabels; ++l) {
            const auto& kp = f["keypoints"][l];
            const auto vis = static_cast<Visibility>(kp[2].get<int>());
            const Vec2 uv(kp[0].get<double>(), kp[1].get<double>());
            rows.push_back({fid, cam->id, std::nullopt, static_cast<Label>(l), uv, vis, 0});
            if (cam == &right)
              rows.push_back({fid, left.id, right.id, static_cast<Label>(kLabelFlip[l]), Vec2(width - 1 - uv.x(), uv.y()),
                              vis, storage::label_flags::kMirrored});
          }
        }
      }
    }
    store.upsert_labels_2d(rows);
  }

  static fs::path session_, db_;
};

fs::path DiskFull::session_, DiskFull::db_;

/// The samples a job wrote, in id order, without ids: what a resumed job
/// must reproduce.
std::vector<std::string> sample_rows(const fs::path& db, const fs::path& out) {
  storage::Store store = storage::Store::open(db);
  const auto job = store.find_job(fmt::format("augment seed=1 out={}", fs::absolute(out).string()));
  std::vector<std::string> rows;
  if (!job) return rows;
  for (const auto& s : store.samples(*job)) {
    nlohmann::json labels = nlohmann::json::array();
    for (const auto& l : s.row.labels)
      labels.push_back({static_cast<int>(l.label), l.uv_px.x(), l.uv_px.y(), static_cast<int>(l.visibility)});
    rows.push_back(nlohmann::json({{"path", s.row.image_path},
                                   {"frame", s.row.source_frame.value},
                                   {"camera", s.row.source_camera.value},
                                   {"index", s.row.sample_index},
                                   {"size", {s.row.width_px, s.row.height_px}},
                                   {"params", s.row.params},
                                   {"labels", labels}})
                       .dump());
  }
  return rows;
}

storage::JobRow augment_job(const fs::path& db, const fs::path& out) {
  storage::Store store = storage::Store::open(db);
  const auto job = store.find_job(fmt::format("augment seed=1 out={}", fs::absolute(out).string()));
  if (!job) {
    ADD_FAILURE() << "no augment job for " << out;
    return {};
  }
  return store.get_job(*job);
}

TEST_F(DiskFull, AugmentAndExportFailResumeAndCompleteWithTheUninterruptedBytes) {
  // The uninterrupted runs, on the roomy disk.
  const fs::path ref_aug = work_dir() / "ref_augment", ref_coco = work_dir() / "ref_coco";
  const std::string augment_args = "augment --db '{}' --out '{}' --per-frame 4 --threads 2";
  const std::string export_args = "export coco --db '{}' --out '{}' --images copy";
  Result r = test::run_egocap(fmt::format(fmt::runtime(augment_args), db_.string(), ref_aug.string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = test::run_egocap(fmt::format(fmt::runtime(export_args), db_.string(), ref_coco.string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto want_aug = files_under(ref_aug), want_coco = files_under(ref_coco);
  // 2 frames × 3 images (left, right, right mirrored onto left) × 4 samples.
  ASSERT_EQ(want_aug.size(), 24u);
  ASSERT_EQ(want_coco.size(), 2u + 6u);  // train.json, validation.json, 6 images (2 of them flipped)
  const std::vector<std::string> want_rows = sample_rows(db_, ref_aug);
  ASSERT_EQ(want_rows.size(), 24u);

  SmallDisk disk(work_dir() / "small_disk");
  REQUIRE_SMALL_DISK(disk);
  // The samples must fit once the space is freed, and fill it part way before.
  ASSERT_LT(bytes_of(want_aug) + (1u << 20), disk.available()) << listing(want_aug);
  const fs::path aug = disk.dir() / "augment", coco = disk.dir() / "coco";

  // --- augment: about half of the samples fit.
  disk.fill_leaving(bytes_of(want_aug) / 2);
  r = test::run_egocap(fmt::format(fmt::runtime(augment_args), db_.string(), aug.string()));
  std::printf("augment onto the full disk: exit %d\n%s", r.exit_code, r.output.c_str());
  EXPECT_EQ(r.exit_code, 1) << r.output;  // before the fix: 0, "... images skipped", job done
  EXPECT_THAT(r.output, HasSubstr("No space left on device")) << r.output;
  EXPECT_THAT(r.output, HasSubstr("run the same command again")) << r.output;
  storage::JobRow job = augment_job(db_, aug);
  EXPECT_EQ(job.status, storage::JobStatus::kFailed);
  EXPECT_GT(job.cursor, 0);
  EXPECT_LT(job.cursor, 6);
  EXPECT_THAT(job.message, HasSubstr("No space left on device"));
  // Nothing half-written: no temporary, and the files are those of the committed rows, whole.
  EXPECT_THAT(temporaries_under(aug), ::testing::IsEmpty());
  {
    const auto got = files_under(aug);
    std::vector<std::string> rows = sample_rows(db_, aug);
    EXPECT_EQ(rows.size(), got.size()) << listing(got);
    EXPECT_EQ(static_cast<int64_t>(rows.size()), 4 * job.cursor);
    for (const auto& [name, bytes] : got) {
      ASSERT_TRUE(want_aug.count(name)) << name;
      EXPECT_TRUE(bytes == want_aug.at(name)) << name << ": differs from the uninterrupted run's";
    }
    // The committed rows are the uninterrupted run's first rows.
    for (size_t i = 0; i < rows.size(); ++i) EXPECT_EQ(rows[i], want_rows[i]) << "row " << i;
  }
  // Still full: fails again, still resumable (not marked done).
  r = test::run_egocap(fmt::format(fmt::runtime(augment_args), db_.string(), aug.string()));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_EQ(augment_job(db_, aug).status, storage::JobStatus::kFailed);

  // Space freed: the same command completes the job.
  disk.free_filler();
  r = test::run_egocap(fmt::format(fmt::runtime(augment_args), db_.string(), aug.string()));
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(augment_job(db_, aug).status, storage::JobStatus::kDone);
  {
    const auto got = files_under(aug);
    EXPECT_EQ(got.size(), want_aug.size()) << listing(got);
    EXPECT_TRUE(got == want_aug) << "the resumed run's files differ from the uninterrupted run's";
    EXPECT_EQ(sample_rows(db_, aug), want_rows);
  }
  // The sample files stay: the export needs room beside them.
  fs::remove_all(aug);

  // --- export coco: about half of the copies fit.
  disk.fill_leaving(bytes_of(want_coco) / 2);
  r = test::run_egocap(fmt::format(fmt::runtime(export_args), db_.string(), coco.string()));
  std::printf("export coco onto the full disk: exit %d\n%s", r.exit_code, r.output.c_str());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("No space left on device")) << r.output;
  EXPECT_THAT(temporaries_under(coco), ::testing::IsEmpty());
  for (const auto& [name, bytes] : files_under(coco)) {  // what is there is whole
    ASSERT_TRUE(want_coco.count(name)) << name;
    EXPECT_TRUE(bytes == want_coco.at(name)) << name;
  }
  disk.free_filler();
  r = test::run_egocap(fmt::format(fmt::runtime(export_args), db_.string(), coco.string()));
  EXPECT_EQ(r.exit_code, 0) << r.output;
  const auto got_coco = files_under(coco);
  EXPECT_EQ(got_coco.size(), want_coco.size()) << listing(got_coco);
  EXPECT_TRUE(got_coco == want_coco) << "the rerun's export differs from the uninterrupted one";

  // --- augment onto a read-only folder (the folder itself, or its parent
  // when it does not exist yet): refused before its job starts, naming the
  // folder and the system's reason; no job row.
  ASSERT_TRUE(disk.read_only());
  for (const fs::path& out : {coco, disk.dir() / "augment_ro"}) {
    const auto t0 = std::chrono::steady_clock::now();
    r = test::run_egocap(fmt::format(fmt::runtime(augment_args), db_.string(), out.string()));
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("augment onto a read-only %s: exit %d after %.2f s\n%s", out.string().c_str(), r.exit_code, s,
                r.output.c_str());
    EXPECT_EQ(r.exit_code, 1) << r.output;
    EXPECT_THAT(r.output, HasSubstr("Read-only file system")) << r.output;
    EXPECT_THAT(r.output, HasSubstr(out.string())) << r.output;
    storage::Store store = storage::Store::open(db_);
    EXPECT_FALSE(store.find_job(fmt::format("augment seed=1 out={}", fs::absolute(out).string())))
        << "the refused run left a job behind";
  }
}

TEST_F(DiskFull, SynthFailsWithoutLeavingAFolderAndTheRerunWritesTheSameSession) {
  const auto want = files_under(session_);
  SmallDisk disk(work_dir() / "small_disk_synth");
  REQUIRE_SMALL_DISK(disk);
  ASSERT_LT(bytes_of(want) + (1u << 20), disk.available()) << listing(want);
  const fs::path out = disk.dir() / "session";
  disk.fill_leaving(bytes_of(want) / 2);
  Result r = test::run_egocap(fmt::format("synth --out '{}' {}", out.string(), kSynthArgs));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("No space left on device")) << r.output;
  EXPECT_FALSE(fs::exists(out));
  EXPECT_THAT(temporaries_under(disk.dir()), ::testing::IsEmpty());
  disk.free_filler();
  r = test::run_egocap(fmt::format("synth --out '{}' {}", out.string(), kSynthArgs));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto got = files_under(out);
  EXPECT_EQ(got.size(), want.size()) << listing(got);
  for (const auto& [name, bytes] : want) {
    ASSERT_TRUE(got.count(name)) << name;
    EXPECT_TRUE(got.at(name) == bytes) << name << " differs from the first render's";
  }
}

TEST(DiskFullCalibrate, CalibrateFailsCleanlyAndTheRerunWritesTheSameFiles) {
  const fs::path photos = "/usr/share/doc/opencv-doc/examples/data";
  if (!fs::exists(photos / "left01.jpg")) GTEST_SKIP() << "opencv-doc not installed";
  const fs::path dir = work_dir() / "calibrate";
  fs::create_directories(dir / "images");
  for (int i = 1; i <= 7; ++i) {  // 7 of the 13 photos: enough for both calibrations, half the time
    const fs::path p = photos / fmt::format("left{:02d}.jpg", i);
    if (fs::exists(p)) fs::copy_file(p, dir / "images" / p.filename(), fs::copy_options::overwrite_existing);
  }
  std::ofstream(dir / "board.json", std::ios::trunc)
      << R"({"type":"checkerboard","inner_cols":9,"inner_rows":6,"square_size_m":0.025})";
  // One thread: with two, the calibration's last digits differ from run to run.
  const std::string fisheye =
      "calibrate fisheye --threads 1 --images '{}' --board '{}' --out '{}/calib_results.txt' --json '{}/model.json'";
  const std::string studio = "calibrate studio --fix-aspect-ratio --board '{}' --out '{}/left.yml' {}";
  std::string images;
  for (const auto& e : fs::directory_iterator(dir / "images")) images += " '" + e.path().string() + "'";
  const auto run_both = [&](const fs::path& out) {
    fs::create_directories(out);
    return std::pair{
        test::run_egocap(fmt::format(fmt::runtime(fisheye), (dir / "images").string(), (dir / "board.json").string(),
                            out.string(), out.string())),
        test::run_egocap(fmt::format(fmt::runtime(studio), (dir / "board.json").string(), out.string(), images))};
  };
  const auto [ref_fisheye, ref_studio] = run_both(dir / "ref");
  ASSERT_EQ(ref_fisheye.exit_code, 0) << ref_fisheye.output;
  ASSERT_EQ(ref_studio.exit_code, 0) << ref_studio.output;
  const auto want = files_under(dir / "ref");
  ASSERT_EQ(want.size(), 3u) << listing(want);

  SmallDisk disk(work_dir() / "small_disk_calibrate");
  REQUIRE_SMALL_DISK(disk);
  const fs::path out = disk.dir() / "out";
  fs::create_directories(out);
  disk.fill_leaving(0);
  const auto [full_fisheye, full_studio] = run_both(out);
  EXPECT_EQ(full_fisheye.exit_code, 1) << full_fisheye.output;
  EXPECT_THAT(full_fisheye.output, HasSubstr("calib_results.txt")) << full_fisheye.output;
  EXPECT_THAT(full_fisheye.output, HasSubstr("No space left on device")) << full_fisheye.output;
  EXPECT_EQ(full_studio.exit_code, 1) << full_studio.output;
  EXPECT_THAT(full_studio.output, HasSubstr("left.yml")) << full_studio.output;
  EXPECT_THAT(files_under(out), ::testing::IsEmpty()) << listing(files_under(out));
  EXPECT_THAT(temporaries_under(disk.dir()), ::testing::IsEmpty());
  disk.free_filler();
  const auto [again_fisheye, again_studio] = run_both(out);
  EXPECT_EQ(again_fisheye.exit_code, 0) << again_fisheye.output;
  EXPECT_EQ(again_studio.exit_code, 0) << again_studio.output;
  EXPECT_TRUE(files_under(out) == want) << listing(files_under(out));
  std::error_code ec;
  fs::remove_all(dir, ec);
}

}  // namespace
}  // namespace egocap
