// Issue 26's Must show, end to end through the `egocap` binary on the
// walk-aprilgrid-s1 fixture (3 frames, 1280x1024, 8 static cameras): ingest,
// track-rig and annotate once for the suite (about 5 s), then each export and
// scripts/check_exports.py (/usr/bin/python3), whose checks are written from
// the formats' published descriptions (OCamCalib's world2cam, COCO's RLE,
// Ultralytics' label format, WebDataset's key rule; h5py against sqlite3):
//   - COCO with masks: every labelled keypoint of every record, mirrored ones
//     included, is the projection of its keypoints_3d through its camera
//     (measured: 1.6e-13 px); masks decode to the mask PNGs, areas equal; each
//     augmented sample's mask is its source's moved by the sample's geometry;
//   - YOLO-pose: the format, flip_idx an involution equal to the names'
//     left/right map and to what the mirrored records show, keypoints in boxes;
//   - HDF5: the arrays equal the store's rows (and 3D joints recomputed from
//     the store's mocap, rig poses and hand-eye);
//   - shards: every sample once, each decodes, a resumed run keeps the
//     complete shards and gives the bytes of an uninterrupted one;
//   - a full or read-only folder: exit 1, the system's reason, no temporary
//     and no file under a final name that differs from the uninterrupted run's.
// The small filesystems are tmpfs mounts (the tests run as root, as CI does);
// where mounting fails the test fails under CI=true and skips otherwise.

#include <sys/statvfs.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <string>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "core/json_io.h"
#include "tests/shell_command.h"
#include "tests/test_paths.h"

namespace egocap {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

using Result = test::ShellResult;

Result run(const std::string& cmd) {
  return test::run_shell(cmd);
}

Result cli(const std::string& args) { return run(fmt::format("'{}' -q {}", EGOCAP_CLI, args)); }

/// scripts/check_exports.py's figures (an empty object when it fails: the test then fails on the output).
nlohmann::json check(const std::string& args, std::string* output = nullptr) {
  const Result r = run(fmt::format("/usr/bin/python3 '{}/scripts/check_exports.py' {}", EGOCAP_SOURCE_DIR, args));
  if (output) *output = r.output;
  if (r.exit_code != 0) {
    ADD_FAILURE() << "check_exports.py " << args << ": exit " << r.exit_code << "\n" << r.output;
    return nlohmann::json::object();
  }
  std::printf("check_exports.py %s\n  %s", args.c_str(), r.output.c_str());
  return nlohmann::json::parse(r.output.substr(r.output.find('{')));
}

fs::path work_dir() { return fs::path(EGOCAP_TEST_TMP) / fmt::format("exports_e2e_{}", ::getpid()); }

/// Every file under `dir` (links followed): relative path -> bytes.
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

std::vector<std::string> temporaries_under(const fs::path& dir) {
  std::vector<std::string> out;
  if (!fs::exists(dir)) return out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.path().filename().string().find(".tmp") != std::string::npos) out.push_back(e.path().string());
  return out;
}

/// A tmpfs of `size` at `dir` for the life of the object; `read_only()` remounts it so.
class SmallDisk {
 public:
  SmallDisk(fs::path dir, const std::string& size) : dir_(std::move(dir)) {
    fs::create_directories(dir_);
    const Result r = run(fmt::format("mount -t tmpfs -o size={} tmpfs '{}'", size, dir_.string()));
    mounted_ = r.exit_code == 0;
    if (!mounted_) error_ = fmt::format("mount failed (uid {}): {}", ::getuid(), r.output);
  }
  ~SmallDisk() {
    if (mounted_ && run(fmt::format("umount '{}' || umount -l '{}'", dir_.string(), dir_.string())).exit_code != 0)
      ADD_FAILURE() << "cannot unmount " << dir_;
    std::error_code ec;
    fs::remove(dir_, ec);
  }
  bool mounted() const { return mounted_; }
  const std::string& error() const { return error_; }
  const fs::path& dir() const { return dir_; }
  bool read_only() { return run(fmt::format("mount -o remount,ro '{}'", dir_.string())).exit_code == 0; }
  uint64_t available() const {
    struct statvfs s {};
    if (::statvfs(dir_.c_str(), &s) != 0) return 0;
    return static_cast<uint64_t>(s.f_bavail) * s.f_frsize;
  }
  /// Takes the space away but about `leave_bytes`.
  void fill_leaving(uint64_t leave_bytes) {
    const uint64_t avail = available();
    uint64_t want = avail > leave_bytes ? avail - leave_bytes : 0;
    std::FILE* f = std::fopen((dir_ / "filler.bin").c_str(), "ab");
    ASSERT_NE(f, nullptr);
    static const std::string chunk(1 << 16, 'x');
    while (want > 0) {
      const size_t n = static_cast<size_t>(std::min<uint64_t>(want, chunk.size()));
      if (std::fwrite(chunk.data(), 1, n, f) != n) break;
      want -= n;
    }
    std::fclose(f);
  }
  void free_filler() { fs::remove(dir_ / "filler.bin"); }

 private:
  fs::path dir_;
  bool mounted_ = false;
  std::string error_;
};

#define REQUIRE_SMALL_DISK(disk)                                                               \
  do {                                                                                         \
    if (!(disk).mounted()) {                                                                   \
      if (test::under_ci()) FAIL() << "CI=true but no small filesystem: " << (disk).error();         \
      GTEST_SKIP() << "no small filesystem (mounting a tmpfs needs root): " << (disk).error(); \
    }                                                                                          \
  } while (0)

class Exports : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    session_ = fs::path(test_paths::kFixtureDir) / "walk-aprilgrid-s1";
    ASSERT_TRUE(fs::exists(session_ / "session.json"))
        << "synth fixture walk-aprilgrid-s1 is not rendered: run through ctest (`ctest -R fixture.walk-aprilgrid-s1`)";
    fs::remove_all(work_dir());
    fs::create_directories(work_dir());
    db_ = work_dir() / "labels.db";
    // ctest runs each test in its own process: the annotated store is made once
    // per fixture session and egocap build (its key), published by renaming its
    // folder, and copied by every process (the COCO export writes to it).
    const auto cli_file = fs::path(EGOCAP_CLI);
    const std::string key = fmt::format(
        "{:016x}", std::hash<std::string>{}(fmt::format("{}|{}|{}", fs::canonical(session_).string(), fs::file_size(cli_file),
                                                        fs::last_write_time(cli_file).time_since_epoch().count())));
    const fs::path shared = fs::path(EGOCAP_TEST_TMP) / "exports_e2e_store" / key;
    if (!fs::exists(shared / "labels.db")) {
      const fs::path tmp = fs::path(EGOCAP_TEST_TMP) / "exports_e2e_store" / fmt::format("tmp-{}", ::getpid());
      fs::remove_all(tmp);
      fs::create_directories(tmp);
      const std::string db = (tmp / "labels.db").string();
      const double offset =
          read_json_file(session_ / "truth/mocap.json").at("sequences").at("walk").at("mocap_offset_s").get<double>();
      Result r = cli(fmt::format("ingest '{}' --db '{}'", session_.string(), db));
      ASSERT_EQ(r.exit_code, 0) << r.output;
      r = cli(fmt::format("track-rig --db '{}'", db));
      ASSERT_EQ(r.exit_code, 0) << r.output;
      r = cli(fmt::format("annotate --db '{}' --mapping captury --units mm --axes zxy --mocap-offset {:.9f}", db, offset));
      ASSERT_EQ(r.exit_code, 0) << r.output;
      std::error_code ec;
      fs::rename(tmp, shared, ec);  // another process may have published first: then use its store
      fs::remove_all(tmp, ec);
    }
    ASSERT_TRUE(fs::exists(shared / "labels.db"));
    fs::copy_file(shared / "labels.db", db_);
    if (fs::exists(shared / "labels.db-wal")) fs::copy_file(shared / "labels.db-wal", work_dir() / "labels.db-wal");
  }
  static void TearDownTestSuite() {
    std::error_code ec;
    fs::remove_all(work_dir(), ec);
  }
  static fs::path session_, db_;
};

fs::path Exports::session_, Exports::db_;

// 3 frames x (left, right, right mirrored onto left) = 9 records, all of the train subject.
constexpr int kRecords = 9, kMirrored = 3;

TEST_F(Exports, CocoRoundTripsThroughThePublishedOcamFormulasAndItsMasksMatchTheMatte) {
  const fs::path out = work_dir() / "coco";
  // One augmented sample per record: --augmented --masks gives each sample its moved mask.
  Result r = cli(fmt::format("augment --db '{}' --out '{}' --per-frame 1 --threads 2", db_.string(),
                             (work_dir() / "samples").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = cli(fmt::format("export coco --db '{}' --out '{}' --masks --mask-png --augmented", db_.string(), out.string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("9 images"));
  const nlohmann::json f = check(fmt::format("coco '{}' --truth '{}'", out.string(), (session_ / "truth").string()));
  EXPECT_EQ(f.value("records", 0), 2 * kRecords);  // the records and their samples
  EXPECT_EQ(f.value("records_with_3d", 0), kRecords);
  EXPECT_EQ(f.value("mirrored_records_with_3d", 0), kMirrored);
  EXPECT_EQ(f.value("points", 0), kRecords * 18);  // annotate labelled every joint (68 visible + 40 occluded + mirrored)
  EXPECT_LT(f.value("max_reprojection_px", 1.0), 1e-9);  // measured 1.6e-13 px; the issue asks 1e-3
  EXPECT_LT(f.value("max_head_frame_m", 1.0), 1e-12);
  EXPECT_EQ(f.value("masks", 0), 2 * kRecords);
  EXPECT_EQ(f.value("masks_checked_against_png", 0), kRecords);
  // Each sample's mask against its source record's moved by the sample's
  // documented resize, scale and mirror in the checker: measured IoU >= 0.986.
  EXPECT_EQ(f.value("augmented_masks_vs_source", 0), kRecords);
  EXPECT_GT(f.value("min_augmented_mask_iou_vs_source", 0.0), 0.97);
  EXPECT_EQ(f.value("max_mask_area_diff_px", -1), 0);
  // The keyer's matte against synth's true alpha (>= 0.5): measured 0.754 .. 0.795
  // (the keyer keeps the Gaussian body's soft fall-off beyond alpha 0.5).
  EXPECT_GT(f.value("min_mask_iou_vs_truth", 0.0), 0.72);

  // The checker fails on a record whose 3D joints do not project onto its
  // keypoints: move one joint of a mirrored record by 1 mm.
  nlohmann::json train = read_json_file(out / "train.json");
  bool moved = false;
  for (auto& a : train["annotations"]) {
    const auto& im = train["images"][a["image_id"].get<int>() - 1];
    if (!im["egocap"]["mirrored"].get<bool>()) continue;
    a["keypoints_3d"][3] = a["keypoints_3d"][3].get<double>() + 0.001;
    moved = true;
    break;
  }
  ASSERT_TRUE(moved);
  const fs::path spoilt = work_dir() / "coco_spoilt";
  fs::create_directories(spoilt);
  fs::copy(out / "masks", spoilt / "masks", fs::copy_options::recursive);
  write_json_file(spoilt / "train.json", train);
  const Result bad = run(fmt::format("/usr/bin/python3 '{}/scripts/check_exports.py' coco '{}'", EGOCAP_SOURCE_DIR,
                                     spoilt.string()));
  ASSERT_EQ(bad.exit_code, 0) << bad.output;
  const nlohmann::json g = nlohmann::json::parse(bad.output);
  EXPECT_GT(g.value("max_reprojection_px", 0.0), 0.1) << bad.output;
}

TEST_F(Exports, YoloPoseFollowsTheLabelFormatAndItsFlipMapIsTheMirroring) {
  for (const bool masks : {false, true}) {
    const fs::path out = work_dir() / (masks ? "yolo_masks" : "yolo");
    const Result r = cli(fmt::format("export yolo-pose --db '{}' --out '{}'{}", db_.string(), out.string(),
                                     masks ? " --masks" : ""));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_THAT(r.output, HasSubstr(fmt::format("{} boxes from body masks", masks ? kRecords : 0)));
    const nlohmann::json f = check(fmt::format("yolo '{}'", out.string()));
    EXPECT_EQ(f.value("label_files", 0), kRecords);
    EXPECT_EQ(f.value("train", 0), kRecords);
    EXPECT_EQ(f.value("val", -1), 0);
    EXPECT_EQ(f.value("keypoints_in_boxes", 0), kRecords * 18);
    EXPECT_EQ(f.value("mirror_pairs", 0), kMirrored);
    EXPECT_LT(f.value("max_mirror_diff", 1.0), 2e-6);  // 6 printed decimals
    // Originals are links to the session's files, not copies.
    for (const auto& e : fs::directory_iterator(out / "images" / "train")) {
      if (e.path().filename().string().find("_from_") == std::string::npos) {
        EXPECT_TRUE(fs::is_symlink(e.symlink_status())) << e.path();
      }
    }
  }
}

TEST_F(Exports, Hdf5OpensInH5pyAndItsArraysEqualTheStore) {
  const fs::path out = work_dir() / "h5";
  const Result r = cli(fmt::format("export hdf5 --db '{}' --out '{}' --chunk 4", db_.string(), out.string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json f = check(fmt::format("hdf5 '{}' --db '{}'", out.string(), db_.string()));
  EXPECT_EQ(f.value("files", 0), 1);
  EXPECT_EQ(f.value("records", 0), kRecords);
  EXPECT_EQ(f.value("records_with_3d", 0), kRecords);
  EXPECT_EQ(f.value("chunk_records", 0), 4);  // several chunks: the file is read chunk by chunk
  EXPECT_EQ(f.value("max_2d_diff_px", 1.0), 0.0);
  EXPECT_LT(f.value("max_3d_diff_m", 1.0), 1e-12);
  // The file's matrix is Eigen's of the stored quaternion, the checker's its
  // own formula's: ulps apart (measured 0 and 4.4e-16, depending on the pose).
  EXPECT_LT(f.value("max_pose_diff", 1.0), 1e-12);
}

TEST_F(Exports, ShardsHoldEverySampleOnceAndAResumedRunGivesTheSameBytes) {
  const fs::path coco = work_dir() / "coco_for_shards", out = work_dir() / "shards";
  Result r = cli(fmt::format("export coco --db '{}' --out '{}'", db_.string(), coco.string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string args = fmt::format("export shards --db '{}' --out '{}' --shards 4M", db_.string(), out.string());
  r = cli(args);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json f = check(fmt::format("shards '{}' --coco '{}'", out.string(), coco.string()));
  EXPECT_EQ(f.value("samples", 0), kRecords);
  EXPECT_EQ(f.value("coco_images_matched", 0), kRecords);
  EXPECT_EQ(f.value("mirrored_samples", 0), kMirrored);
  EXPECT_EQ(f.value("members", 0), 2 * kRecords);
  EXPECT_GE(f.value("shards", 0), 3);  // ~1.6 MB per sample, 4 MiB shards
  EXPECT_LT(f.value("max_reprojection_px", 1.0), 1e-9);
  const auto want = files_under(out);

  // An interrupted run: the last shard and its index gone, another shard's index gone.
  const int shards = f.value("shards", 0);
  fs::remove(out / fmt::format("train-{:06d}.tar", shards - 1));
  fs::remove(out / fmt::format("train-{:06d}.tar.json", shards - 1));
  fs::remove(out / "train-000000.tar.json");
  r = cli(args);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr(fmt::format("2 shards written")));
  EXPECT_THAT(r.output, HasSubstr(fmt::format("{} kept from an earlier run", shards - 2)));
  EXPECT_TRUE(files_under(out) == want) << "the resumed shards differ from the uninterrupted run's";
}

TEST_F(Exports, BadInputIsOneLineNamingTheFieldOrFile) {
  const fs::path out = work_dir() / "bad";
  Result r = cli(fmt::format("export shards --db '{}' --out '{}' --shards 12Q", db_.string(), out.string()));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("--shards: expected a size such as 1G")) << r.output;
  const fs::path missing = work_dir() / "no-such.db";
  for (const char* kind : {"yolo-pose", "hdf5", "shards"}) {
    r = cli(fmt::format("export {} --db '{}' --out '{}'", kind, missing.string(), out.string()));
    EXPECT_EQ(r.exit_code, 2) << kind << ": " << r.output;
    EXPECT_THAT(r.output, HasSubstr(missing.string())) << kind;
  }
  EXPECT_FALSE(fs::exists(out)) << "a refused export wrote its folder";
  r = cli(fmt::format("export coco --db '{}' --out '{}' --mask-png", db_.string(), out.string()));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("--mask-png: needs --masks"));
}

/// Each export onto a full folder and a read-only one: exit 1 with the
/// system's reason and the file, nothing half-written; the rerun with room
/// gives the uninterrupted run's files.
TEST_F(Exports, AFullOrReadOnlyFolderFailsCleanly) {
  struct Case {
    std::string name, args;
  };
  const std::vector<Case> cases = {
      {"coco", "export coco --db '{}' --out '{}'"},
      {"yolo", "export yolo-pose --db '{}' --out '{}'"},
      {"hdf5", "export hdf5 --db '{}' --out '{}'"},
      {"shards", "export shards --db '{}' --out '{}' --shards 4M"},
  };
  SmallDisk disk(work_dir() / "small_disk", "24m");
  REQUIRE_SMALL_DISK(disk);
  for (const auto& c : cases) {
    // The uninterrupted run, at the same path (the files name their folder).
    const fs::path out = disk.dir() / c.name;
    Result r = cli(fmt::format(fmt::runtime(c.args), db_.string(), out.string()));
    ASSERT_EQ(r.exit_code, 0) << c.name << ": " << r.output;
    const auto want = files_under(out);
    ASSERT_FALSE(want.empty()) << c.name;
    fs::remove_all(out);
    // Half of what it writes fits (yolo-pose's links take no data blocks and its
    // listing counts their targets: a nearly full disk).
    disk.fill_leaving(c.name == "yolo" ? 8192 : bytes_of(want) / 2);
    r = cli(fmt::format(fmt::runtime(c.args), db_.string(), out.string()));
    std::printf("%s onto the full disk: exit %d\n%s", c.name.c_str(), r.exit_code, r.output.c_str());
    EXPECT_EQ(r.exit_code, 1) << c.name << ": " << r.output;
    EXPECT_THAT(r.output, HasSubstr("No space left on device")) << c.name;
    EXPECT_THAT(r.output, HasSubstr(out.string())) << c.name << ": the message names the file";
    EXPECT_THAT(temporaries_under(out), ::testing::IsEmpty()) << c.name;
    for (const auto& [name, bytes] : files_under(out)) {  // what is there is whole
      ASSERT_TRUE(want.count(name)) << c.name << ": " << name;
      EXPECT_TRUE(bytes == want.at(name)) << c.name << ": " << name << " is not the uninterrupted run's";
    }
    disk.free_filler();
    r = cli(fmt::format(fmt::runtime(c.args), db_.string(), out.string()));
    EXPECT_EQ(r.exit_code, 0) << c.name << ": " << r.output;
    EXPECT_TRUE(files_under(out) == want) << c.name << ": the rerun differs from the uninterrupted run";
    fs::remove_all(out);
  }
  ASSERT_TRUE(disk.read_only());
  for (const auto& c : cases) {
    const fs::path out = disk.dir();  // the read-only root itself
    const Result r = cli(fmt::format(fmt::runtime(c.args), db_.string(), (out / c.name).string()));
    EXPECT_EQ(r.exit_code, 1) << c.name << ": " << r.output;
    EXPECT_THAT(r.output, HasSubstr("Read-only file system")) << c.name << ": " << r.output;
    EXPECT_THAT(r.output, HasSubstr(out.string())) << c.name;
  }
}

}  // namespace
}  // namespace egocap
