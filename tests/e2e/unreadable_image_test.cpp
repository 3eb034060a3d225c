// Issue 15 item 3 end to end through the `egocap` binary: a truncated fisheye
// PNG in a 2-frame 320x256 synth session. annotate, the first stage that reads
// the fisheye images (for the girth fit), records it as unreadable in the
// store; export coco then leaves it out without decoding it again (before the
// fix: "0 images skipped", the image listed in train.json), and augment skips
// it by its recorded status. The session's rig poses are its true ones
// (truth/, which tests may read), so no board tracking is needed.

#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/json_io.h"
#include "storage/store.h"
#include "tests/shell_command.h"
#include "tests/test_paths.h"

namespace egocap {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;

using Result = test::ShellResult;

TEST(UnreadableImage, TheFirstStageToReadItRecordsItAndEveryLaterStageSkipsIt) {
  const fs::path dir = fs::path(EGOCAP_TEST_TMP) / fmt::format("e2e_unreadable_{}", ::getpid());
  fs::remove_all(dir);
  const fs::path session = dir / "session", db = dir / "labels.sqlite";
  Result r = test::run_egocap(fmt::format("synth --out '{}' --frames 2 --calib-frames 0 --cameras 2 --resolution 320x256 "
                                 "--seed 5 --threads 2",
                                 session.string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const fs::path bad = session / "sequences/walk/fisheye/fisheye_right/000001.png";
  ASSERT_TRUE(fs::exists(bad));
  fs::resize_file(bad, fs::file_size(bad) / 2);  // the header reads, the pixels do not
  r = test::run_egocap(fmt::format("ingest '{}' --db '{}'", session.string(), db.string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;  // ingest records what exists: the file does

  storage::FrameId frame1;
  storage::CameraId left, right;
  {
    storage::Store store = storage::Store::open(db);
    const auto sid = store.sessions().at(0).id;
    left = *store.find_camera(sid, "fisheye_left");
    right = *store.find_camera(sid, "fisheye_right");
    const auto seq = *store.find_sequence(sid, "walk");
    frame1 = *store.find_frame(seq, 1);
    ASSERT_EQ(store.image_check(frame1, right)->status, storage::ImageStatus::kOk);
    // The true rig poses in place of track-rig's.
    const nlohmann::json truth = read_json_file(session / "truth/walk/rig_poses.json");
    std::vector<storage::RigPoseRow> poses;
    for (const auto& f : truth["frames"]) {
      storage::RigPoseRow p;
      p.frame = *store.find_frame(seq, f["frame"].get<int64_t>());
      const auto& q = f["world_from_rig"]["rotation_wxyz"];
      const auto& t = f["world_from_rig"]["translation_m"];
      p.world_from_rig = Rigid3(Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized(), Vec3(t[0], t[1], t[2]));
      p.num_views = 2;
      p.num_corners = 48;
      poses.push_back(p);
    }
    store.upsert_rig_poses(poses);
  }

  // annotate reads the fisheye images for its girth fit (synth writes Captury-like
  // mocap: millimetres, axes zxy). On three 320x256 silhouettes the fit is poor
  // and annotate falls back to the model's girth with a warning; it still runs.
  r = test::run_egocap(fmt::format("annotate --db '{}' --mapping captury --units mm --axes zxy --mocap-offset 0.137",
                          db.string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  {
    storage::Store store = storage::Store::open(db);
    const auto check = store.image_check(frame1, right);
    ASSERT_TRUE(check);
    EXPECT_EQ(check->status, storage::ImageStatus::kUnreadable);
    EXPECT_THAT(check->message, HasSubstr("annotate: " + bad.string()));
    const auto good = store.image_check(frame1, left);
    EXPECT_EQ(good->status, storage::ImageStatus::kOk);
    EXPECT_EQ(good->width_px, 320);  // what decodes is recorded with its size
    EXPECT_EQ(good->height_px, 256);
  }

  // export coco honours the record: the right image of frame 1 and its mirrored
  // view are left out, and nothing new is found.
  r = test::run_egocap(fmt::format("export coco --db '{}' --out '{}'", db.string(), (dir / "coco").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("export coco: 4 images, 4 annotations (2 images skipped")) << r.output;
  EXPECT_THAT(r.output, Not(HasSubstr("found not to decode now"))) << r.output;
  const nlohmann::json train = read_json_file(dir / "coco/train.json");
  ASSERT_EQ(train["images"].size(), 4u);
  for (const auto& im : train["images"])
    EXPECT_FALSE(im["egocap"]["frame_index"] == 1 && im["egocap"]["image_camera"] == "fisheye_right") << im.dump();

  // augment skips it by its status (it does not read it to find out).
  r = test::run_egocap(fmt::format("augment --db '{}' --out '{}' --per-frame 1 --threads 2", db.string(),
                          (dir / "augment").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr(bad.string() + ": frame 1 of walk / fisheye_right: no usable image (status "
                                  "unreadable)"))
      << r.output;
  {
    storage::Store store = storage::Store::open(db);
    const auto job = store.find_job(fmt::format("augment seed=1 out={}", fs::absolute(dir / "augment").string()));
    ASSERT_TRUE(job);
    EXPECT_EQ(store.get_job(*job).status, storage::JobStatus::kDone);
    EXPECT_EQ(store.samples(*job).size(), 4u);  // 6 labelled images, 2 of them from the unreadable file
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace egocap
