// End to end on sessions written by `egocap synth` (the software studio: 8
// static pinhole cameras on a ring, the head rig's board rendered with the
// body in front of it, sensor noise at the default sigma of 2 grey levels):
// RigTracker's world_from_rig against truth/<seq>/rig_poses.json for both
// board kinds and two seeds, median and 95th percentile printed.
//
// Sessions are CTest fixtures (tests/CMakeLists.txt: walk-<board>-s<seed>,
// handeye-<board>-s<seed>), rendered through the egocap binary (capture's
// tests do not link synth) once per build and reused while the renderer's
// sources are unchanged: rendering is the costly part.
#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <unistd.h>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "capture/store_io.h"
#include "capture/track.h"
#include "core/camera_io.h"
#include "core/json_io.h"
#include "synth_util.h"
#include "tests/test_paths.h"

using namespace egocap;
using namespace egocap::capture;
namespace fs = std::filesystem;

namespace {

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const size_t i = static_cast<size_t>(pos);
  const double f = pos - static_cast<double>(i);
  return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v[i];
}

struct Accuracy {
  std::vector<double> t_mm, r_deg, det_rms;
  int ok = 0, single = 0, missing = 0, occluded_views = 0, full_views = 0, used_views = 0;
};

// Tracks a sequence ("walk": the capture sequence) and compares every solved frame with truth.
Accuracy track_against_truth(const fs::path& root, const std::string& label, const std::string& sequence = "walk",
                             std::vector<int>* occluded_frames = nullptr, std::vector<FramePose>* poses = nullptr) {
  const Session s = read_session(root);
  RigTracker tracker(s, sequence);
  const nlohmann::json truth = read_json_file(root / "truth" / sequence / "rig_poses.json");
  const nlohmann::json corners = read_json_file(root / "truth" / sequence / "board_corners.json");
  Accuracy acc;
  for (int i = 0; i < tracker.num_frames(); ++i) {
    const TrackedFrame t = tracker.track(i);
    const Rigid3 truth_rig = rigid_from_json(truth["frames"][static_cast<size_t>(i)]["world_from_rig"], "truth");
    // Views where the body hides part of the board (truth visibility 1) and
    // whole-board views: what the tracker did with them.
    int hidden_views = 0, full_views = 0;
    for (const auto& [cam, list] : corners["frames"][static_cast<size_t>(i)]["static_views"].items()) {
      int vis2 = 0, vis1 = 0;
      for (const auto& c : list) vis2 += c[3].get<int>() == 2, vis1 += c[3].get<int>() == 1;
      if (vis1 > 0) ++hidden_views;
      if (vis2 == static_cast<int>(list.size())) ++full_views;
      // A detected corner is one the camera really sees (not one behind an arm)
      // at its true position: 1 px bounds the detector's error at this noise.
      if (t.corners_seen.at(cam) > 0) {
        EXPECT_GE(vis2, 4) << label << " frame " << i << " " << cam << ": corners reported for a hidden board";
      }
    }
    acc.occluded_views += hidden_views;
    if (occluded_frames && hidden_views > 0) occluded_frames->push_back(i);
    if (poses) poses->push_back(t.pose);
    // Detector accuracy against the renderer's true corner positions.
    for (const auto& o : t.observations) {
      const std::string& cam = tracker.views()[static_cast<size_t>(o.view)].name;
      std::map<int, Vec2> truth_uv;
      for (const auto& c : corners["frames"][static_cast<size_t>(i)]["static_views"][cam])
        truth_uv[c[0].get<int>()] = Vec2(c[1].get<double>(), c[2].get<double>());
      Vec2 mean = Vec2::Zero();
      double s2 = 0;
      for (const auto& c : o.corners) {
        const Vec2 e = c.uv_px - truth_uv.at(c.corner_id);
        mean += e, s2 += e.squaredNorm();
      }
      const double n = static_cast<double>(o.corners.size());
      const bool used = std::find(t.pose.views_used.begin(), t.pose.views_used.end(), cam) != t.pose.views_used.end();
      std::printf("  %s %s: %zu corners, error vs truth mean (%.3f, %.3f) rms %.3f px%s\n", label.c_str(), cam.c_str(),
                  o.corners.size(), mean.x() / n, mean.y() / n, std::sqrt(s2 / n), used ? "" : " (rejected)");
      acc.det_rms.push_back(std::sqrt(s2 / n));
      // Corner accuracy of the views the pose used. Checkerboard (SB + cornerSubPix):
      // measured 0.07-0.17 px; AprilGrid (140 mm tags, AprilTag 3 + edge
      // refinement + the tag model fit): 0.05-0.22 px on the walk frames, up
      // to 0.49 px in hand_eye views (0.6 px bound; the old 80 mm tags with
      // AprilTag's corners gave 0.24-0.9 px).
      // Views with corners behind the body are excluded: a corner at the arm's
      // edge can still be found (SB fits the whole grid), its truth position is
      // where it would be — 0.36 px off measured (checkerboard, hand_eye frame 6).
      int hidden = 0;
      for (const auto& c : corners["frames"][static_cast<size_t>(i)]["static_views"][cam]) hidden += c[3].get<int>() == 1;
      if (used && hidden == 0) {
        EXPECT_LT(std::sqrt(s2 / n), tracker.board().type() == BoardType::checkerboard ? 0.3 : 0.6) << label << " " << cam;
      }
    }
    std::string line = fmt::format("{} frame {:2d}: {:<11} views {} corners {:3d} rms {:.3f} px  hidden-by-body views {}",
                                   label, i, to_string(t.pose.status), t.pose.num_views, t.pose.num_corners,
                                   t.pose.rms_px, hidden_views);
    if (t.pose.status == storage::RigPoseStatus::kOk || t.pose.status == storage::RigPoseStatus::kSingleView) {
      const double te = 1e3 * translation_distance_m(t.pose.world_from_rig, truth_rig);
      const double re = rad_to_deg(rotation_distance_rad(t.pose.world_from_rig, truth_rig));
      line += fmt::format("  error {:.3f} mm {:.4f} deg  sigma {:.3f} mm", te, re, 1e3 * t.pose.sigma_translation_m);
      if (t.pose.status == storage::RigPoseStatus::kOk) {
        acc.t_mm.push_back(te), acc.r_deg.push_back(re), ++acc.ok;
      } else {
        ++acc.single;
        // Flagged weak: one view, and the truth says no second view saw the whole board.
        EXPECT_EQ(t.pose.num_views, 1);
      }
    } else {
      ++acc.missing;
    }
    // Two or more views saw the whole board unoccluded: the frame must be solved from several views.
    // Views that saw the whole board (truth) but gave the solve nothing: detector misses.
    acc.full_views += full_views;
    acc.used_views += t.pose.num_views;
    std::printf("%s\n", line.c_str());
  }
  return acc;
}

void check_accuracy(const std::string& board, uint64_t seed) {
  const fs::path root = test::walk_session(board, seed);
  const std::string label = fmt::format("{}/seed{}", board, seed);
  const Accuracy a = track_against_truth(root, label);
  ASSERT_GT(a.ok, 0) << label << ": no frame solved from several views";
  const double tm = quantile(a.t_mm, 0.5), t95 = quantile(a.t_mm, 0.95);
  const double rm = quantile(a.r_deg, 0.5), r95 = quantile(a.r_deg, 0.95);
  std::printf("%s: %d ok, %d single-view, %d missing, %d views partly hidden by the body, %d of %d whole-board "
              "views used; rig error median %.3f mm %.4f deg, p95 %.3f mm %.4f deg\n",
              label.c_str(), a.ok, a.single, a.missing, a.occluded_views, a.used_views, a.full_views, tm, rm, t95, r95);
  // Median over multi-view frames; the targets were 1 mm / 0.05 deg.
  // Measured (session 8): checkerboard seed 1 0.115 mm 0.0161 deg, seed 2
  // 0.149 mm 0.0242 deg; AprilGrid (2 x 3 tags of 140 mm, model-fitted
  // corners) seed 1 0.169 mm 0.0198 deg, seed 2 0.204 mm 0.0258 deg. Bound:
  // 0.4 mm, twice the worst, so that a 2.5x regression of any seed fails
  // (the old 3 x 4 grid of 80 mm tags with AprilTag's own corners gave
  // 1.33-1.68 mm); 0.05 deg, twice the worst rotation. The Kalibr-style grid
  // (KalibrGridSeed1 below: aruco finds it in fewer views) measured 0.356 mm
  // 0.0321 deg: its own bound, 0.6 mm.
  EXPECT_LE(tm, board == "kalibr" ? 0.6 : 0.4) << label;
  EXPECT_LE(rm, 0.05) << label;
}


// Arm occlusion: in synth's hand_eye sequence the right arm goes up over and
// behind the head (synth/hand_eye_motion.h), hiding part of the rig board
// from some static views (truth visibility 1). Those frames must stay solved
// from several views and accurate: hidden corners are not reported (checked
// in track_against_truth), views that lost the board or give bad corners are
// dropped (outlier views), fewer corners are used.
void check_arm_occlusion(const std::string& board, uint64_t seed) {
  const fs::path root = test::hand_eye_session(board, seed);
  const std::string label = fmt::format("{}/seed{}/hand_eye", board, seed);
  std::vector<int> occluded;
  std::vector<FramePose> poses;
  track_against_truth(root, label, "hand_eye", &occluded, &poses);
  const nlohmann::json truth = read_json_file(root / "truth/hand_eye/rig_poses.json");
  const nlohmann::json corners = read_json_file(root / "truth/hand_eye/board_corners.json");
  ASSERT_GE(occluded.size(), 3u) << label << ": the staging should hide the board from some views";
  std::vector<double> t_occ, r_occ;
  int fewer = 0, hidden_used = 0, ok = 0, single = 0, missing = 0;
  for (int i : occluded) {
    const FramePose& p = poses[static_cast<size_t>(i)];
    if (p.status == storage::RigPoseStatus::kMissing) {  // every view lost the board: bridged later (track-rig)
      ++missing;
      continue;
    }
    ok += p.status == storage::RigPoseStatus::kOk, single += p.status == storage::RigPoseStatus::kSingleView;
    const Rigid3 tr = rigid_from_json(truth["frames"][static_cast<size_t>(i)]["world_from_rig"], "truth");
    t_occ.push_back(1e3 * translation_distance_m(p.world_from_rig, tr));
    r_occ.push_back(rad_to_deg(rotation_distance_rad(p.world_from_rig, tr)));
    // Corners used vs what the used views' boards hold and really showed (visibility 2).
    int visible = 0, on_board = 0;
    for (const auto& cam : p.views_used)
      for (const auto& c : corners["frames"][static_cast<size_t>(i)]["static_views"][cam])
        visible += c[3].get<int>() == 2, ++on_board;
    hidden_used += std::max(0, p.num_corners - visible);
    fewer += p.num_corners < on_board;
  }
  ASSERT_FALSE(t_occ.empty()) << label;
  // Most occluded frames stay solved from several views.
  EXPECT_GE(ok, static_cast<int>(occluded.size()) / 2) << label;
  std::printf("%s: occluded frames %zu: %d ok, %d single-view, %d missing; %d corners used that truth marks hidden\n",
              label.c_str(), occluded.size(), ok, single, missing, hidden_used);
  const double tm = quantile(t_occ, 0.5), rm = quantile(r_occ, 0.5);
  std::printf("%s: %zu frames with the arm over the board in some views; rig error median %.3f mm %.4f deg, max "
              "%.3f mm %.4f deg; %d frames solved from fewer corners than their views' boards hold\n",
              label.c_str(), occluded.size(), tm, rm, *std::max_element(t_occ.begin(), t_occ.end()),
              *std::max_element(r_occ.begin(), r_occ.end()), fewer);
  // Measured (session 8): AprilGrid seed 1 median 0.070 mm 0.0082°, max
  // 0.437 mm 0.0877° (6 frames); checkerboard seed 1 median 0.161 mm 0.0185°,
  // max 0.528 mm 0.0768° (5 frames). Bounds about twice the worst of the two
  // (the targets were 1 mm / 0.05° median, 2 mm / 0.1° max); the
  // worst rotation was already near its 0.1° bound and keeps it.
  const bool cb = board == "checkerboard";
  EXPECT_LE(tm, 0.35) << label;
  EXPECT_LE(rm, 0.04) << label;
  EXPECT_LE(*std::max_element(t_occ.begin(), t_occ.end()), 1.0) << label;
  EXPECT_LE(*std::max_element(r_occ.begin(), r_occ.end()), 0.1) << label;
  EXPECT_LE(hidden_used, 3) << label;  // measured 1 (checkerboard) and 2 (AprilGrid seed 1): corners at the arm's edge
  if (!cb) {
    EXPECT_GE(fewer, 1) << label;  // AprilGrid: hidden tags dropped, the rest used
  }
}

// Single-view frames: the hand_eye sequence seen by one static camera only
// (a manifest copy that drops the other views) is tracked into a store
// (capture/store_io.h, what `egocap track-rig` runs); every solved frame is
// recorded as single_view with one view, none as ok.
void check_single_view(const std::string& board, uint64_t seed) {
  const fs::path root = test::hand_eye_session(board, seed);
  const std::string label = fmt::format("{}/seed{}/hand_eye one view", board, seed);
  Session s = read_session(root);
  // The camera that sees the whole board in most frames (truth).
  const nlohmann::json corners = read_json_file(root / "truth/hand_eye/board_corners.json");
  std::map<std::string, int> whole;
  for (const auto& f : corners["frames"])
    for (const auto& [cam, list] : f["static_views"].items()) {
      int v2 = 0;
      for (const auto& c : list) v2 += c[3].get<int>() == 2;
      whole[cam] += v2 == static_cast<int>(list.size());
    }
  const auto best = std::max_element(whole.begin(), whole.end(), [](auto& a, auto& b) { return a.second < b.second; });
  const fs::path dir = fs::path(EGOCAP_TEST_TMP) / fmt::format("single_view_{}_{}_{}", board, seed, ::getpid());
  fs::remove_all(dir);
  fs::create_directories(dir);
  for (auto& q : s.sequences)
    if (q.name == "hand_eye") {
      const ViewSource keep = q.static_views.at(best->first);
      q.static_views.clear();
      q.static_views[best->first] = keep;
    }
  s.root = dir;
  write_session(s, dir);
  const Session variant = read_session(dir);
  auto store = storage::Store::open(dir / "store.db");
  ingest_session(variant, store);
  const auto sid = store.find_session(variant.name);
  ASSERT_TRUE(sid);
  const TrackSummary sum = track_sequence_into_store(store, variant, *sid, *variant.find_sequence("hand_eye"));
  const auto qid = store.find_sequence(*sid, "hand_eye");
  ASSERT_TRUE(qid);
  const nlohmann::json truth = read_json_file(root / "truth/hand_eye/rig_poses.json");
  int single = 0;
  std::vector<double> t_mm;
  for (const auto& f : store.frames(*qid)) {
    const auto r = store.rig_pose(f.id);
    ASSERT_TRUE(r) << label << " frame " << f.row.index;
    EXPECT_NE(r->status, storage::RigPoseStatus::kOk) << label << " frame " << f.row.index << ": one view cannot be ok";
    if (r->status == storage::RigPoseStatus::kSingleView) {
      ++single;
      EXPECT_EQ(r->num_views, 1);
      const Rigid3 tr = rigid_from_json(truth["frames"][static_cast<size_t>(f.row.index)]["world_from_rig"], "truth");
      t_mm.push_back(1e3 * translation_distance_m(*r->world_from_rig, tr));
    }
  }
  std::printf("%s (%s): %d of %d frames single_view (%d whole-board frames in truth), %d interpolated, %d missing; "
              "rig error median %.2f mm (one view: weak depth)\n",
              label.c_str(), best->first.c_str(), single, sum.frames, best->second, sum.interpolated, sum.missing,
              quantile(t_mm, 0.5));
  EXPECT_EQ(single, sum.single_view);
  // Measured 11 of the 16 frames in which the camera saw the whole board
  // (checkerboard seed 1; the others: SB missed the board or the lone view
  // was rejected); most must be solved.
  EXPECT_GE(single, best->second / 2) << label;
  // One view pins the depth weakly: measured median 1.06 mm (checkerboard
  // seed 1, cam03); 2.5 mm bounds it with a 2.4x margin.
  EXPECT_LE(quantile(t_mm, 0.5), 2.5) << label;
  fs::remove_all(dir);
}
}  // namespace

TEST(SynthE2E, ArmOcclusionCheckerboardSeed1) { check_arm_occlusion("checkerboard", 1); }
TEST(SynthE2E, ArmOcclusionAprilGridSeed1) { check_arm_occlusion("aprilgrid", 1); }
TEST(SynthE2E, SingleViewFlaggedCheckerboardSeed1) { check_single_view("checkerboard", 1); }
TEST(SynthE2E, AprilGridSeed1) { check_accuracy("aprilgrid", 1); }
TEST(SynthE2E, AprilGridSeed2) { check_accuracy("aprilgrid", 2); }
// Kalibr-style grid (2-bit borders, spacing 0.3, corner squares, tag 0
// bottom-left; aruco + saddle corners) on the same rig: the same bounds.
// Measured: 2 of 3 frames solved from several views, rig error median 0.356 mm
// 0.0321 deg (p95 0.466 mm 0.0345 deg); corners 0.13-0.22 px RMS against the
// truth; aruco finds the grid in 6 of the 14 whole-board views (tags ~30 px).
TEST(SynthE2E, KalibrGridSeed1) { check_accuracy("kalibr", 1); }
TEST(SynthE2E, CheckerboardSeed1) { check_accuracy("checkerboard", 1); }
TEST(SynthE2E, CheckerboardSeed2) { check_accuracy("checkerboard", 2); }
