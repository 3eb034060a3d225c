// Issue 6's Must show, end to end on `egocap synth` sessions: ingest, capture's
// track-rig (rig poses ESTIMATED from the static views, not the truth), then
// `egocap annotate` (girth fitted to the keyed fisheye silhouettes, occlusion
// on), labels compared with truth/<seq>/labels2d_<camera>.json.
//
// Sessions: capture's end-to-end ones (tests/capture/synth_util.h, the same
// names and cache, so CI renders them once for both modules): 3 frames of the
// walk, 1280x1024, both rig boards, seeds 1 and 2. Their BVH carries the
// studio's default mocap noise (σ 1.5 cm per joint). Three annotate runs on
// the same rig poses:
//   - noise-free mocap with the torso: the studio's own BVH export of the same
//     subject and walk with --mocap-noise 0 (a 64x64 `egocap synth` of the same
//     seed writes it in seconds: same body, motion and mocap clock), read
//     through the built-in captury mapping, whose body_joints give the chest,
//     waist and pelvis to the occlusion body (Spine2, Spine1, Hips). This is
//     the Must show's run: visibility >= 98 % per seed, label error bounds.
//   - noise-free labels only: a CSV of the 18 true 3D label points
//     (truth/<seq>/labels3d.json) at the video frame times, read through
//     annotate's CSV reader with a mapping of its own without body_joints —
//     the fallback (torso placed from the labels) and a lab's joint-position
//     export; the same error bounds.
//   - the session's noisy BVH: the error is printed (the Must show's "report
//     how the error grows") and only bounded loosely.
// Shared cache: capture's tests render the same sessions; the render here runs
// under an exclusive lock on <cache>/<name>.lock, so two annotate tests (ctest
// -j) never render one session twice; synth writes a session by atomic rename,
// so a concurrent capture render is double work, not a torn session.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include <fmt/format.h>
#include <unistd.h>

#include "core/json_io.h"
#include "core/skeleton.h"
#include "storage/store.h"
#include "tests/capture/synth_util.h"
#include "tests/shell_command.h"
#include "tests/test_paths.h"

using namespace egocap;
namespace fs = std::filesystem;

namespace {

struct Figures {
  std::vector<double> err_px;  ///< labels both call labelled (vis > 0), sorted
  int agree = 0, total = 0;
  int confusion[3][3] = {};  ///< [truth][ours]
  double mean() const {
    double s = 0;
    for (double e : err_px) s += e;
    return err_px.empty() ? 0 : s / err_px.size();
  }
  double p99() const { return err_px.empty() ? 0 : err_px[std::min(err_px.size() - 1, size_t(0.99 * err_px.size()))]; }
  double agreement() const { return total ? double(agree) / total : 0; }
  std::string text() const {
    return fmt::format("{} labels, mean {:.3f} px, p99 {:.3f} px, visibility {:.1f} % (truth->ours 1->2 {}, 2->1 {}, "
                       "0<->x {})",
                       total, mean(), p99(), 100 * agreement(), confusion[1][2], confusion[2][1],
                       confusion[0][1] + confusion[0][2] + confusion[1][0] + confusion[2][0]);
  }
};

/// Original (not mirrored) labels of `seq` in the store against the truth.
Figures compare(const fs::path& db_file, const fs::path& session, const std::string& seq) {
  Figures f;
  storage::Store store = storage::Store::open(db_file);
  const auto sid = store.sessions().at(0).id;
  const auto sq = store.find_sequence(sid, seq);
  if (!sq) {
    ADD_FAILURE() << db_file << ": no sequence " << seq;
    return f;
  }
  const auto frames = store.frames(*sq);
  for (const auto& cam : store.cameras(sid)) {
    if (cam.row.kind != storage::CameraKind::kFisheye) continue;
    const nlohmann::json truth = read_json_file(session / "truth" / seq / fmt::format("labels2d_{}.json", cam.row.name));
    for (const auto& tf : truth.at("frames")) {
      const int index = tf.at("frame").get<int>();
      const auto fr = std::find_if(frames.begin(), frames.end(), [&](const auto& x) { return x.row.index == index; });
      if (fr == frames.end()) continue;
      for (const auto& r : store.labels_2d(fr->id, cam.id)) {
        if (r.mirrored_from) continue;
        const auto& kp = tf.at("keypoints").at(static_cast<int>(r.label));
        const int tv = kp.at(2).get<int>(), ov = static_cast<int>(r.visibility);
        ++f.total;
        f.agree += tv == ov;
        ++f.confusion[tv][ov];
        if (tv > 0 && ov > 0) f.err_px.push_back((r.uv_px - Vec2(kp.at(0).get<double>(), kp.at(1).get<double>())).norm());
      }
    }
  }
  std::sort(f.err_px.begin(), f.err_px.end());
  return f;
}

/// A folder that is `root` with the walk's mocap replaced by a CSV of the true
/// label points (everything else linked, so nothing is copied).
fs::path truth_mocap_session(const fs::path& root, const fs::path& dir, const std::string& seq) {
  fs::remove_all(dir);
  fs::create_directories(dir);
  for (const auto& e : fs::directory_iterator(root))
    if (e.path().filename() != "session.json") fs::create_symlink(fs::absolute(e.path()), dir / e.path().filename());
  nlohmann::json manifest = read_json_file(root / "session.json");
  double rate = 30.0;
  for (auto& s : manifest.at("sequences"))
    if (s.at("name") == seq) {
      s["mocap"] = {{"file", "truth_labels.csv"}, {"format", "csv"}};
      rate = s.at("frame_rate_hz").get<double>();
    }
  write_json_file(dir / "session.json", manifest);
  const nlohmann::json l3 = read_json_file(root / "truth" / seq / "labels3d.json");
  std::ofstream csv(dir / "truth_labels.csv");
  csv << "time";
  for (const auto& n : kLabelNames) csv << fmt::format(",{0}_x,{0}_y,{0}_z", n);
  csv << "\n";
  for (const auto& fr : l3.at("frames")) {
    csv << fmt::format("{:.9f}", fr.at("frame").get<int>() / rate);
    for (const auto& p : fr.at("points_m")) csv << fmt::format(",{:.9f},{:.9f},{:.9f}", p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
    csv << "\n";
  }
  nlohmann::json mapping = {{"format", "egocap-mocap-mapping"}, {"version", 1}, {"name", "truth-labels"},
                            {"labels", nlohmann::json::object()}};
  for (const auto& n : kLabelNames) mapping["labels"][std::string(n)] = {{"point", std::string(n)}};
  write_json_file(dir / "truth_mapping.json", mapping);
  return dir;
}

/// `dir` with session.json naming a noise-free BVH of the same subject and walk
/// as `root` (see top) instead of the session's noisy one; everything else linked.
fs::path noise_free_bvh_session(const fs::path& root, const fs::path& dir, const std::string& board, uint64_t seed,
                                const fs::path& log) {
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path tiny = dir.parent_path() / "mocap0_synth";
  EXPECT_EQ(test::run_egocap_logged(fmt::format("synth --out '{}' --force --board {} --seed {} --frames {} --calib-frames 0 "
                                "--cameras 2 --resolution 64x64 --mocap-noise 0 --threads 1",
                                tiny.string(), board, seed, test::kWalkFrames),
                    log),
            0)
      << test::read_text(log);
  for (const auto& e : fs::directory_iterator(root))
    if (e.path().filename() != "session.json") fs::create_symlink(fs::absolute(e.path()), dir / e.path().filename());
  if (!fs::exists(tiny / "sequences/walk/mocap.bvh")) {
    ADD_FAILURE() << "egocap synth wrote no noise-free BVH under " << tiny;
    return dir;
  }
  fs::copy_file(tiny / "sequences/walk/mocap.bvh", dir / "mocap0.bvh");
  nlohmann::json manifest = read_json_file(root / "session.json");
  for (auto& s : manifest.at("sequences"))
    if (s.at("name") == "walk") s["mocap"] = {{"file", "mocap0.bvh"}, {"format", "bvh"}};
  write_json_file(dir / "session.json", manifest);
  return dir;
}

/// Points the store's session row at another folder (same rig poses, other mocap).
void repoint(const fs::path& db, const fs::path& session) {
  storage::Store st = storage::Store::open(db);
  storage::SessionRow row = st.sessions().at(0).row;
  row.root_path = fs::absolute(session).string();
  row.manifest = read_json_file(session / "session.json");
  st.upsert_session(row);
}

struct Run {
  Figures clean, labels_only, noisy;
};

Run annotate_session(const std::string& board, uint64_t seed) {
  Run out;
  // capture's cached session (rendered if needed, under its file lock)
  const fs::path root = test::walk_session(board, seed);
  const fs::path work = fs::path(EGOCAP_TEST_TMP) / fmt::format("annotate_e2e_{}_{}_{}", board, seed, ::getpid());
  fs::remove_all(work);
  fs::create_directories(work);
  const fs::path log = work / "cli.log";
  const fs::path csv_session = truth_mocap_session(root, work / "session", "walk");
  const fs::path bvh_session = noise_free_bvh_session(root, work / "session_bvh0", board, seed, log);
  const fs::path labels_only = work / "labels.db", clean = work / "clean.db", noisy = work / "noisy.db";
  EXPECT_EQ(test::run_egocap_logged(fmt::format("ingest '{}' --db '{}'", csv_session.string(), labels_only.string()), log), 0)
      << test::read_text(log);
  EXPECT_EQ(test::run_egocap_logged(fmt::format("track-rig --db '{}' --sequence walk", labels_only.string()), log), 0)
      << test::read_text(log);
  // The same rig poses for every run; only the mocap differs.
  fs::copy_file(labels_only, clean);
  fs::copy_file(labels_only, noisy);
  repoint(clean, bvh_session);
  repoint(noisy, root);
  EXPECT_EQ(test::run_egocap_logged(fmt::format("annotate --db '{}' --mapping '{}' --units m --axes xyz --mocap-offset 0",
                                labels_only.string(), (csv_session / "truth_mapping.json").string()),
                    log),
            0)
      << test::read_text(log);
  const nlohmann::json mt = read_json_file(root / "truth/mocap.json").at("sequences").at("walk");
  for (const fs::path& db : {clean, noisy})
    EXPECT_EQ(test::run_egocap_logged(fmt::format("annotate --db '{}' --mapping captury --units mm --axes zxy --mocap-offset {:.9f}",
                                  db.string(), mt.at("mocap_offset_s").get<double>()),
                      log),
              0)
        << test::read_text(log);
  out.clean = compare(clean, root, "walk");
  out.labels_only = compare(labels_only, root, "walk");
  out.noisy = compare(noisy, root, "walk");
  std::printf("%s seed %llu, capture's rig poses: noise-free BVH with the torso: %s\n", board.c_str(),
              static_cast<unsigned long long>(seed), out.clean.text().c_str());
  std::printf("%s seed %llu, capture's rig poses: noise-free labels only (CSV): %s\n", board.c_str(),
              static_cast<unsigned long long>(seed), out.labels_only.text().c_str());
  std::printf("%s seed %llu, capture's rig poses: mocap noise %.3f m: %s\n", board.c_str(),
              static_cast<unsigned long long>(seed), mt.value("noise_sigma_m", 0.0), out.noisy.text().c_str());
  return out;
}

// Pools `seeds` of one board: the Must show's label error over all their labels,
// visibility per session.
struct Pooled {
  Figures clean, labels_only, noisy;
};

Pooled run_board(const std::string& board, std::initializer_list<uint64_t> seeds) {
  Pooled p;
  for (uint64_t seed : seeds) {
    const Run r = annotate_session(board, seed);
    // 108 original labels per session (3 frames x 2 cameras x 18): 98 % allows 2
    // disagreements. The Must show asks it of the sessions; we ask it of each seed.
    EXPECT_GT(r.clean.err_px.size(), 80u) << board << " seed " << seed;
    EXPECT_GE(r.clean.agreement(), 0.98) << board << " seed " << seed << ": " << r.clean.text();
    // Without the torso joints the chest hangs on the shoulder line (occlusion.h),
    // and the neck label on the chest's edge flips on some seeds: measured 100 /
    // 97.2 % (AprilGrid 1 / 2), 100 / 99.1 % (checkerboard); 10-frame sessions of
    // seeds 1-6 95.6-99.7 %. The fallback is held to 95 %.
    EXPECT_GE(r.labels_only.agreement(), 0.95) << board << " seed " << seed << ": " << r.labels_only.text();
    for (Figures* f : {&p.clean, &p.labels_only, &p.noisy}) {
      const Figures& g = f == &p.clean ? r.clean : f == &p.labels_only ? r.labels_only : r.noisy;
      f->err_px.insert(f->err_px.end(), g.err_px.begin(), g.err_px.end());
      f->agree += g.agree;
      f->total += g.total;
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) f->confusion[a][b] += g.confusion[a][b];
    }
  }
  for (Figures* f : {&p.clean, &p.labels_only, &p.noisy}) std::sort(f->err_px.begin(), f->err_px.end());
  std::printf("%s pooled, capture's rig poses: noise-free BVH with the torso: %s\n", board.c_str(),
              p.clean.text().c_str());
  std::printf("%s pooled, capture's rig poses: noise-free labels only: %s\n", board.c_str(),
              p.labels_only.text().c_str());
  std::printf("%s pooled, capture's rig poses: noisy mocap: %s\n", board.c_str(), p.noisy.text().c_str());
  // Mocap noise σ 1.5 cm per joint: a joint 0.3-1.5 m from a lens of ~330 px/rad
  // moves by several pixels (measured 8.1 px mean, p99 26 px); the error must
  // grow, and stay that of the noise, not of a broken chain.
  EXPECT_GT(p.noisy.mean(), 4 * p.clean.mean());
  EXPECT_LT(p.noisy.mean(), 25.0);
  return p;
}

}  // namespace

// The Must show: mean <= 0.5 px, p99 <= 1.5 px over the labels of two seeds
// (216 labels, so p99 is the third largest error), visibility >= 98 % per
// seed. Measured (3 frames per seed, session 5): noise-free BVH with the torso
// mean 0.254 px, p99 1.053 px (the BVH's 50 Hz samples interpolated to the
// 30 Hz frames: the labels-only CSV, sampled at the frames, gives 0.158 /
// 0.372 px), visibility 100 / 99.1 %; noisy mocap 8.11 px mean, 27.5 px p99,
// visibility 88.9 %.
TEST(AnnotateSynthE2E, CheckerboardSeeds1And2) {
  const Pooled p = run_board("checkerboard", {1, 2});
  for (const Figures* f : {&p.clean, &p.labels_only}) {
    EXPECT_LE(f->mean(), 0.5) << f->text();
    EXPECT_LE(f->p99(), 1.5) << f->text();
  }
  EXPECT_GE(p.clean.agreement(), 0.98) << p.clean.text();
}

// AprilGrid (capture's 2x3-tag rig board, 723865b), measured: noise-free BVH
// with the torso mean 0.251 px, p99 0.956 px, visibility 100 / 99.1 %; labels
// only 0.137 / 0.231 px, 100 / 97.2 %; noisy 8.09 px, 27.4 px, 88.9 %.
TEST(AnnotateSynthE2E, AprilGridSeeds1And2) {
  const Pooled p = run_board("aprilgrid", {1, 2});
  for (const Figures* f : {&p.clean, &p.labels_only}) {
    EXPECT_LE(f->mean(), 0.5) << f->text();
    EXPECT_LE(f->p99(), 1.5) << f->text();
  }
  EXPECT_GE(p.clean.agreement(), 0.98) << p.clean.text();
}
