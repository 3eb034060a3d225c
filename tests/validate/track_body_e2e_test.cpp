// egocap track-body end to end on a synth session (issue 18's product):
// ingest, track-rig (rig poses estimated from the static views), annotate
// (the session's noisy BVH, σ 1.5 cm per joint), then track-body from the
// fisheye images — the head frame and bone lengths from the mocap, frame 0
// started from the mocap's pose, every later frame from the previous result,
// no detections. The tracker's 3D joints are compared with the truth
// (truth/<seq>/labels3d.json, read by the test only), as is annotate's mocap.
// Then: a rerun resumes (nothing re-solved, the rows unchanged), and bad input
// (a detection file with 17 labels per view, a store whose fisheye images are
// gone) exits 2 with nothing stored.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include <fmt/format.h>
#include <unistd.h>

#include "core/geometry.h"
#include "core/json_io.h"
#include "core/skeleton.h"
#include "storage/store.h"
#include "tests/capture/synth_util.h"
#include "tests/e2e/store_dump.h"
#include "tests/test_paths.h"

using namespace egocap;
namespace fs = std::filesystem;

namespace {

int run_cli(const std::string& args, const fs::path& log) {
  const std::string cmd = fmt::format("'{}' --quiet {} >> '{}' 2>&1", EGOCAP_CLI, args, log.string());
  return WEXITSTATUS(std::system(cmd.c_str()));
}

std::string read_all(const fs::path& p) {
  std::ifstream in(p);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

/// Mean over frames of the mean distance of the 17 labels (head excluded) of
/// `source` (a prefix) from the truth, metres.
double mean_joint_error(const fs::path& db, const fs::path& session, const std::string& seq, const std::string& source,
                        int* frames_out) {
  const auto truth = read_json_file(session / "truth" / seq / "labels3d.json");
  storage::Store store = storage::Store::open(db);
  const auto sq = store.find_sequence(store.sessions().at(0).id, seq);
  double sum = 0;
  int frames = 0;
  for (const auto& f : store.frames(*sq)) {
    double fsum = 0;
    int n = 0;
    for (const auto& j : store.mocap_joints(f.id)) {
      if (j.source.rfind(source, 0) != 0 || j.label == Label::kHead) continue;
      const auto& t = truth.at("frames").at(static_cast<std::size_t>(f.row.index)).at("points_m").at(static_cast<std::size_t>(j.label));
      fsum += (j.position_in_world_m - Vec3(t[0].get<double>(), t[1].get<double>(), t[2].get<double>())).norm();
      ++n;
    }
    if (n == 0) continue;
    EXPECT_EQ(n, kNumLabels - 1) << source << " frame " << f.row.index;
    sum += fsum / n;
    ++frames;
  }
  *frames_out = frames;
  return frames ? sum / frames : NAN;
}

/// Body poses and tracker joints stored for the walk.
int count_rows(const fs::path& db) {
  storage::Store store = storage::Store::open(db);
  const auto sq = store.find_sequence(store.sessions().at(0).id, "walk");
  int n = static_cast<int>(store.body_poses(*sq).size());
  for (const auto& f : store.frames(*sq))
    for (const auto& j : store.mocap_joints(f.id)) n += j.source == "tracker" ? 1 : 0;
  return n;
}

/// ingest, track-rig and annotate of the walk (the truth's clock offset: the
/// test's stand-in for register-mocap) into `db`.
void ingest_track_annotate(const fs::path& session, const fs::path& db, const fs::path& log) {
  const double offset = read_json_file(session / "truth/mocap.json")["sequences"]["walk"]["mocap_offset_s"].get<double>();
  ASSERT_EQ(run_cli(fmt::format("ingest '{}' --db '{}'", session.string(), db.string()), log), 0) << read_all(log);
  ASSERT_EQ(run_cli(fmt::format("track-rig --db '{}' --sequence walk", db.string()), log), 0) << read_all(log);
  ASSERT_EQ(run_cli(fmt::format("annotate --db '{}' --mapping captury --units mm --axes zxy --mocap-offset {}",
                                db.string(), offset), log), 0) << read_all(log);
}

TEST(TrackBodyE2E, WalkAprilGridSeed1) {
  const fs::path session = test::fixture_session("walk-aprilgrid-s1");
  ASSERT_FALSE(session.empty());
  const fs::path dir = fs::path(test_paths::kTestTmp) / "track_body_e2e";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path log = dir / "log.txt", db = dir / "labels.db";
  ASSERT_NO_FATAL_FAILURE(ingest_track_annotate(session, db, log));
  const fs::path annotated = dir / "annotated.db";
  fs::copy_file(db, annotated);

  // Bad input first, on copies of the annotated store: nothing may be stored.
  {
    const fs::path bad_db = dir / "bad.db";
    fs::copy_file(annotated, bad_db);
    std::string labels = "[", entries = "[";
    for (int l = 0; l < kNumLabels; ++l) labels += fmt::format("{}\"{}\"", l ? "," : "", kLabelNames[static_cast<std::size_t>(l)]);
    for (int l = 0; l < kNumLabels - 1; ++l) entries += fmt::format("{}[10, 10, 1]", l ? "," : "");
    const fs::path det = dir / "short.json";
    std::ofstream(det) << R"({"format": "egocap-detections", "version": 1, "labels": )" << labels
                       << R"(], "frames": [{"frame": 0, "views": {"fisheye_left": )" << entries << "]}}]}";
    const fs::path bad_log = dir / "bad.txt";
    EXPECT_EQ(run_cli(fmt::format("track-body --db '{}' --detections '{}'", bad_db.string(), det.string()), bad_log), 2);
    EXPECT_NE(read_all(bad_log).find("expected 18 [u, v, confidence] entries"), std::string::npos) << read_all(bad_log);
    EXPECT_EQ(count_rows(bad_db), 0);
    // The fisheye images gone from the store (a session recorded without them).
    {
      storage::Store store = storage::Store::open(bad_db);
      store.exec("DELETE FROM frame_images WHERE camera_id IN (SELECT id FROM cameras WHERE kind = 'fisheye')");
    }
    std::ofstream(bad_log, std::ios::trunc).close();
    EXPECT_EQ(run_cli(fmt::format("track-body --db '{}'", bad_db.string()), bad_log), 2);
    EXPECT_NE(read_all(bad_log).find("fisheye image"), std::string::npos) << read_all(bad_log);
    EXPECT_EQ(count_rows(bad_db), 0);
  }

  ASSERT_EQ(run_cli(fmt::format("track-body --db '{}' --iterations 100", db.string()), log), 0) << read_all(log);
  int tracked_frames = 0, mocap_frames = 0;
  const double tracker_err = mean_joint_error(db, session, "walk", "tracker", &tracked_frames);
  const double mocap_err = mean_joint_error(db, session, "walk", "mocap:", &mocap_frames);
  std::printf("walk-aprilgrid-s1: tracker %.1f mm over %d frames, the noisy mocap %.1f mm over %d frames\n",
              1e3 * tracker_err, tracked_frames, 1e3 * mocap_err, mocap_frames);
  EXPECT_EQ(tracked_frames, 3);
  EXPECT_LT(tracker_err, 0.020);  // measured 16.8 mm (the mocap: 18.6 mm)

  // Resume: a rerun solves nothing and changes no row.
  storage::Store store = storage::Store::open(db);
  const auto sq = store.find_sequence(store.sessions().at(0).id, "walk");
  const auto before = store.body_poses(*sq);
  const fs::path rerun_log = dir / "rerun.txt";
  const std::string cmd = fmt::format("'{}' track-body --db '{}' --iterations 100 > '{}' 2>&1", EGOCAP_CLI, db.string(),
                                      rerun_log.string());
  ASSERT_EQ(WEXITSTATUS(std::system(cmd.c_str())), 0) << read_all(rerun_log);
  EXPECT_NE(read_all(rerun_log).find("0 frame(s) tracked"), std::string::npos) << read_all(rerun_log);
  EXPECT_NE(read_all(rerun_log).find("3 already tracked"), std::string::npos) << read_all(rerun_log);
  const auto after = store.body_poses(*sq);
  ASSERT_EQ(after.size(), before.size());
  for (std::size_t i = 0; i < after.size(); ++i) EXPECT_EQ(after[i].theta_rad, before[i].theta_rad);

  // The basin: the first frame started 10° off in every parameter (other
  // settings, so every frame is solved again). Measured 17.3 mm from this
  // draw (seed 1, core/random.h's "track-body init jitter" stream), 100
  // iterations a frame; bound 26 mm (1.5x). The draw decides it: the former
  // seeding (a bare mt19937_64) gave 40.6 mm from its draw 1 here, and 33-35 mm
  // on scripts/measure_tracker.sh's gesture seeds 1-3, where the left leg,
  // which the torso hides, stays where the draw put it (issue 18).
  ASSERT_EQ(run_cli(fmt::format("track-body --db '{}' --iterations 100 --init-jitter-deg 10", db.string()), log), 0)
      << read_all(log);
  const double jittered_err = mean_joint_error(db, session, "walk", "tracker", &tracked_frames);
  std::printf("walk-aprilgrid-s1 from 10 degrees off: tracker %.1f mm over %d frames\n", 1e3 * jittered_err,
              tracked_frames);
  EXPECT_EQ(tracked_frames, 3);
  EXPECT_LT(jittered_err, 0.026);
  const auto jittered = store.body_poses(*sq);
  ASSERT_EQ(jittered.size(), before.size());
  EXPECT_NE(jittered[0].theta_rad, before[0].theta_rad);
  EXPECT_DOUBLE_EQ(jittered[0].settings.at("init_jitter_rad").get<double>(), deg_to_rad(10.0));
}


// Sharded (storage/shard.h): 2 shards of the 3 frames in chunks of 2 (frames
// 0-1, where frame 1 starts from frame 0's pose and E_smooth holds it to it,
// and frame 2), merged, against one process with the same chunks: the same
// store, row for row.
TEST(TrackBodyE2E, TwoShardsMergedGiveTheRowsOfOneProcess) {
  const fs::path session = test::fixture_session("walk-aprilgrid-s1");
  ASSERT_FALSE(session.empty());
  const fs::path dir = fs::path(test_paths::kTestTmp) / fmt::format("track_body_shards_{}", ::getpid());
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path log = dir / "log.txt", db = dir / "labels.db";
  ASSERT_NO_FATAL_FAILURE(ingest_track_annotate(session, db, log));
  const fs::path single = dir / "single.db";
  test::e2e::copy_store(db, single);
  const std::string options = "--iterations 20 --chunk-frames 2";
  ASSERT_EQ(run_cli(fmt::format("track-body --db '{}' {}", single.string(), options), log), 0) << read_all(log);
  for (int i = 2; i >= 1; --i)
    ASSERT_EQ(run_cli(fmt::format("track-body --db '{}' --shard {}/2 --shard-db '{}/shard-{}.db' {}", db.string(), i,
                                  dir.string(), i, options), log), 0) << read_all(log);
  const fs::path merged = dir / "merged.db";
  ASSERT_EQ(run_cli(fmt::format("db merge --out '{}' '{}/shard-2.db' '{}/shard-1.db'", merged.string(), dir.string(),
                                dir.string()), log), 0) << read_all(log);
  ASSERT_EQ(run_cli(fmt::format("track-body --db '{}' {}", merged.string(), options), log), 0) << read_all(log);
  EXPECT_NE(read_all(log).find("3 already tracked"), std::string::npos) << "the run on the merged store tracks nothing";
  const auto want = test::e2e::dump_store(single), got = test::e2e::dump_store(merged);
  int body_rows = 0;
  for (const auto& line : want) body_rows += line.rfind("body_poses ", 0) == 0;
  EXPECT_EQ(body_rows, 6);  // 3 frames, each the tracker's row and the annotation's (its energy at the mocap's pose)
  EXPECT_TRUE(want == got) << test::e2e::diff_lines(want, got);
}

}  // namespace
