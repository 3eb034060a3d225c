// RigTracker's prediction rebuilt from stored poses (capture/track.h
// remember_solved_pose, which track_sequence_into_store calls when a job
// resumes): a tracker given the poses of frames 0..k-1 as the store gives
// them back tracks frame k bit for bit as the tracker that tracked frames
// 0..k-1 itself. tests/e2e/kill_resume_test.cpp kills the real job; this is
// the fast check of the same property on capture's cached 3-frame session.
#include <filesystem>
#include <map>

#include <unistd.h>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "capture/session.h"
#include "capture/store_io.h"
#include "capture/track.h"
#include "storage/store.h"
#include "tests/capture/synth_util.h"
#include "tests/test_paths.h"

using namespace egocap;
using namespace egocap::capture;
namespace fs = std::filesystem;

namespace {

/// Every field of a tracked frame that reaches the store or the next frame, as text with exact bits.
std::string frame_bits(const TrackedFrame& t) {
  const auto& p = t.pose;
  std::string s = fmt::format("{} views {} corners {} rms {:a} roi {} guided_from_previous {}\n", to_string(p.status),
                              p.num_views, p.num_corners, p.rms_px, t.roi_search, t.guided_from_previous);
  const auto& q = p.world_from_rig.rotation;
  const auto& x = p.world_from_rig.translation;
  s += fmt::format("world_from_rig {:a} {:a} {:a} {:a} {:a} {:a} {:a}\n", q.w(), q.x(), q.y(), q.z(), x.x(), x.y(),
                   x.z());
  for (const auto& g : t.guided_views) s += "guided " + g + "\n";
  for (const auto& o : t.observations)
    for (const auto& c : o.corners) s += fmt::format("view {} corner {} {:a} {:a}\n", o.view, c.corner_id, c.uv_px.x(), c.uv_px.y());
  return s;
}

// checkerboard seed 2: the board where the prediction decides the guided
// corners (guided_corners_test.cpp: SB alone finds one view on frames 1, 2).
TEST(TrackResume, PredictionRebuiltFromStoredPosesTracksTheSameBits) {
  const fs::path root = test::walk_session("checkerboard", 2);
  const Session s = read_session(root);
  const fs::path db = fs::path(EGOCAP_TEST_TMP) / fmt::format("capture_track_resume_{}.db", ::getpid());
  for (const char* ext : {"", "-wal", "-shm"}) fs::remove(db.string() + ext);
  storage::Store store = storage::Store::open(db);
  ingest_session(s, store);
  const storage::SessionId sid = store.sessions().at(0).id;
  const auto qid = store.find_sequence(sid, "walk");
  ASSERT_TRUE(qid);

  RigTracker uninterrupted(s, "walk");
  const int n = uninterrupted.num_frames();
  ASSERT_GE(n, 3);
  std::vector<TrackedFrame> tracked;
  for (int i = 0; i < n; ++i) tracked.push_back(uninterrupted.track(i));
  // The "interrupted" job stored frames 0..n-2 and stopped.
  const int cursor = n - 1;
  std::vector<storage::RigPoseRow> rows;
  for (int i = 0; i < cursor; ++i) {
    ASSERT_NE(tracked[static_cast<size_t>(i)].pose.status, storage::RigPoseStatus::kMissing) << "frame " << i;
    rows.push_back(rig_pose_row(*store.find_frame(*qid, i), tracked[static_cast<size_t>(i)].pose));
  }
  store.upsert_rig_poses(rows);

  std::map<int64_t, int> index_of;
  for (const auto& f : store.frames(*qid)) index_of[f.id.value] = static_cast<int>(f.row.index);
  RigTracker resumed(s, "walk");
  for (const auto& r : store.rig_poses(*qid)) resumed.remember_solved_pose(index_of.at(r.frame.value), *r.world_from_rig, r.num_views);
  const TrackedFrame again = resumed.track(cursor);
  EXPECT_EQ(frame_bits(again), frame_bits(tracked.back()));

  // What a resume that forgets the prediction tracks (the old track-rig):
  // full images, no extrapolation. Measured on this frame: the same status,
  // views and corners (ok, 3, 60) from the full-image search, 1.8e-4 mm from
  // the uninterrupted pose (the ROI search's corners differ in their last
  // digits); on the 40-frame session of tests/e2e up to 0.48 mm.
  RigTracker forgetful(s, "walk");
  const TrackedFrame cold = forgetful.track(cursor);
  std::printf("frame %d uninterrupted: %s, %d views, %d corners, roi %d; rebuilt: %s; without the prediction: %s, %d "
              "views, %d corners, %.2e mm from the uninterrupted pose\n",
              cursor, to_string(tracked.back().pose.status).c_str(), tracked.back().pose.num_views,
              tracked.back().pose.num_corners, tracked.back().roi_search,
              frame_bits(again) == frame_bits(tracked.back()) ? "identical" : "differs",
              to_string(cold.pose.status).c_str(), cold.pose.num_views, cold.pose.num_corners,
              1e3 * translation_distance_m(cold.pose.world_from_rig, tracked.back().pose.world_from_rig));
  EXPECT_TRUE(tracked.back().roi_search);
  EXPECT_NE(frame_bits(cold), frame_bits(tracked.back())) << "the prediction does not matter on this frame: the test "
                                                             "would not see a resume that forgets it";
}

}  // namespace
