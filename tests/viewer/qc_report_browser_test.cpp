// Issue 19's report check: `egocap qc report` on a store labelled through the
// product's chain, with two faults put in, opened in Debian's chromium
// (headless, puppeteer-core: tests/viewer/qc_report_browser_check.cjs).
//
// The store: the kill-checkerboard-s1 fixture (40 walk frames at 640x512,
// synth's 1.5 cm mocap noise) through ingest, track-rig, annotate, track-body
// (stochastic) and validate, all by the CLI. The faults: frame 20's rig pose
// moved 12 mm before annotate (a rig glitch that reaches the labels), and
// frame 30's fisheye_left labels moved 40 px after it (labels off the body).
//
// What it shows:
//   - the report's JSON: the sequence needs review, the two faulty frames are
//     the worst two, shown first; rig_glitch flags frame 20 and the image
//     checks frame 30;
//   - PCK and AUC against the truth as this test computes them itself from
//     the truth files and the store (no shared code), to 1e-9; the clean
//     camera's PCK@20 ≥ 99 % (measured 99.9 %), the faulty one's at least 2
//     points lower (frame 30's labels out of 20 px);
//   - bad input (a --truth folder without truth, an unknown sequence, a
//     missing store): exit 2, the file or name in the message, no page;
//   - the page: no console error, no request but the file and data: URLs,
//     2 views per shown frame with their images, the timelines' flag marks,
//     the PCK table and curves; on the screenshots' pixels the labels (cyan)
//     and the tracker's joints (magenta) drawn on the views, and gone when
//     the overlays are toggled off.
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/json_io.h"
#include "storage/store.h"
#include "tests/shell_command.h"
#include "tests/test_paths.h"

namespace egocap {
namespace qc_report_browser_test {

namespace fs = std::filesystem;

test::ShellResult cli(const std::string& args) { return test::run_shell(fmt::format("'{}' -q {}", EGOCAP_CLI, args)); }

/// Pixels within 40 of (r, g, b) in each channel.
int count_colour(const cv::Mat& bgr, int r, int g, int b) {
  int n = 0;
  for (int y = 0; y < bgr.rows; ++y)
    for (int x = 0; x < bgr.cols; ++x) {
      const auto& p = bgr.at<cv::Vec3b>(y, x);
      n += std::abs(p[2] - r) < 40 && std::abs(p[1] - g) < 40 && std::abs(p[0] - b) < 40;
    }
  return n;
}

/// PCK at 20 px and AUC over 0–20 px of the store's original labels of one
/// camera against the truth file: the metric as keypoint_metrics.h states it,
/// computed here on its own.
struct Pck {
  int evaluated = 0, correct = 0;
  double auc_sum = 0;
};
Pck pck_of(const fs::path& db, const fs::path& truth_file, const std::string& camera) {
  const auto store = storage::Store::open(db);
  const auto session = store.sessions().at(0).id;
  const auto cam = *store.find_camera(session, camera);
  const auto seq = *store.find_sequence(session, "walk");
  const nlohmann::json truth = read_json_file(truth_file);
  Pck p;
  for (const auto& f : truth.at("frames")) {
    const auto frame = store.find_frame(seq, f.at("frame").get<int64_t>());
    if (!frame) continue;
    std::array<std::optional<Vec2>, kNumLabels> ours;
    for (const auto& l : store.labels_2d(*frame, cam))
      if (!l.mirrored_from && l.visibility != Visibility::kNotLabelled) ours[static_cast<size_t>(l.label)] = l.uv_px;
    for (int l = 0; l < kNumLabels; ++l) {
      const auto& kp = f.at("keypoints").at(l);
      if (kp.at(2).get<int>() == 0) continue;
      ++p.evaluated;
      if (!ours[l]) continue;
      const double d = std::hypot(ours[l]->x() - kp.at(0).get<double>(), ours[l]->y() - kp.at(1).get<double>());
      p.correct += d <= 20;
      p.auc_sum += std::max(0.0, 1 - d / 20);
    }
  }
  return p;
}

/// The frames validate flagged by label_visibility alone (qc_results), each
/// with the views it names.
std::map<int64_t, std::set<std::string>> visibility_only_frames(const fs::path& db) {
  const auto store = storage::Store::open(db);
  const auto session = store.sessions().at(0).id;
  const auto seq = *store.find_sequence(session, "walk");
  std::map<int64_t, int64_t> index_of;
  for (const auto& f : store.frames(seq)) index_of[f.id.value] = f.row.index;
  std::map<int64_t, std::string> camera_name;
  for (const auto& c : store.cameras(session)) camera_name[c.id.value] = c.row.name;
  std::map<int64_t, std::set<std::string>> checks, views;
  for (const auto& q : store.qc_results(seq, true)) {
    const int64_t i = index_of.at(q.frame.value);
    checks[i].insert(q.check_name);
    if (q.check_name == "label_visibility" && q.camera) views[i].insert(camera_name.at(q.camera->value));
  }
  std::map<int64_t, std::set<std::string>> out;
  for (const auto& [i, names] : checks)
    if (names == std::set<std::string>{"label_visibility"}) out[i] = views[i];
  return out;
}

/// Whether a stored original label of `camera` at frame `index` has another
/// visibility than the truth gives it.
bool visibility_differs_from_truth(const fs::path& db, const fs::path& truth_file, const std::string& camera,
                                   int64_t index) {
  const auto store = storage::Store::open(db);
  const auto session = store.sessions().at(0).id;
  const auto frame = *store.find_frame(*store.find_sequence(session, "walk"), index);
  const nlohmann::json truth = read_json_file(truth_file);
  for (const auto& f : truth.at("frames")) {
    if (f.at("frame").get<int64_t>() != index) continue;
    for (const auto& l : store.labels_2d(frame, *store.find_camera(session, camera)))
      if (!l.mirrored_from &&
          f.at("keypoints").at(static_cast<size_t>(l.label)).at(2).get<int>() != static_cast<int>(l.visibility))
        return true;
  }
  return false;
}

TEST(QcReportBrowser, FaultyFramesFirstPckAgainstTruthOverlaysOnThePixels) {
  const fs::path fixture = fs::path(test_paths::kFixtureDir) / "kill-checkerboard-s1";
  ASSERT_TRUE(fs::exists(fixture / "session.json"))
      << "synth fixture kill-checkerboard-s1 is not rendered: run through ctest (`ctest -R fixture.kill-checkerboard-s1`)";
  const fs::path puppeteer = fs::path(EGOCAP_TEST_TMP).parent_path() / "node/node_modules/puppeteer-core";
  ASSERT_TRUE(fs::exists("/usr/bin/chromium")) << "Debian's chromium is missing: run scripts/setup.sh";
  ASSERT_TRUE(fs::exists("/usr/bin/node")) << "nodejs is missing: run scripts/setup.sh";
  ASSERT_TRUE(fs::exists(puppeteer / "package.json"))
      << puppeteer << " is missing: scripts/setup.sh installs puppeteer-core there (npm)";
  const fs::path dir = fs::path(EGOCAP_TEST_TMP) / "qc_report_browser";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path db = dir / "labels.db";
  const std::string dbq = "'" + db.string() + "'";

  auto r = cli(fmt::format("ingest '{}' --db {}", fixture.string(), dbq));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = cli("track-rig --db " + dbq);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  {  // frame 20's rig pose 12 mm off, before annotate: a glitch that reaches the labels
    auto store = storage::Store::open(db);
    const auto seq = *store.find_sequence(store.sessions().at(0).id, "walk");
    auto pose = *store.rig_pose(*store.find_frame(seq, 20));
    ASSERT_TRUE(pose.world_from_rig.has_value());
    pose.world_from_rig->translation += Vec3(0.012, 0, 0);
    store.upsert_rig_poses(std::span<const storage::RigPoseRow>(&pose, 1));
  }
  const double offset_s =
      read_json_file(fixture / "truth/mocap.json")["sequences"]["walk"]["mocap_offset_s"].get<double>();
  r = cli(fmt::format("annotate --db {} --mapping captury --units mm --mocap-registration none --axes zxy "
                      "--mocap-offset {:.9f} --allow-partial-mocap",
                      dbq, offset_s));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  {  // frame 30's fisheye_left labels 40 px to the right, after annotate
    auto store = storage::Store::open(db);
    const auto session = store.sessions().at(0).id;
    const auto frame = *store.find_frame(*store.find_sequence(session, "walk"), 30);
    auto labels = store.labels_2d(frame, *store.find_camera(session, "fisheye_left"));
    for (auto& l : labels)
      if (!l.mirrored_from && l.visibility != Visibility::kNotLabelled) l.uv_px.x() += 40;
    store.upsert_labels_2d(labels);
  }
  r = cli("track-body --stochastic --db " + dbq);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = cli("validate --db " + dbq);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const fs::path out = dir / "report";
  r = cli(fmt::format("qc report --db {} --out '{}' --truth '{}' --json", dbq, out.string(), fixture.string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::printf("%s\n", r.output.c_str());

  // Bad input: named, exit 2, no page written.
  {
    const fs::path bad = dir / "bad";
    fs::create_directories(bad / "not_a_session");
    auto b = cli(fmt::format("qc report --db {} --out '{}' --truth '{}'", dbq, (bad / "a").string(),
                             (bad / "not_a_session").string()));
    EXPECT_EQ(b.exit_code, 2) << b.output;
    EXPECT_NE(b.output.find("labels2d_fisheye_left.json: no truth labels for camera 'fisheye_left'"), std::string::npos)
        << b.output;
    b = cli(fmt::format("qc report --db {} --out '{}' --sequence nope", dbq, (bad / "b").string()));
    EXPECT_EQ(b.exit_code, 2) << b.output;
    EXPECT_NE(b.output.find("no capture sequence named 'nope'"), std::string::npos) << b.output;
    b = cli(fmt::format("qc report --db '{}' --out '{}'", (bad / "missing.db").string(), (bad / "c").string()));
    EXPECT_EQ(b.exit_code, 2) << b.output;
    EXPECT_NE(b.output.find("missing.db"), std::string::npos) << b.output;
    for (const char* sub : {"a", "b", "c"}) EXPECT_FALSE(fs::exists(bad / sub / "report.html")) << sub;
  }

  // What the report says.
  const nlohmann::json j = read_json_file(out / "report.json");
  ASSERT_EQ(j.at("sequences").size(), 1u) << j.dump(1);
  const auto& s = j.at("sequences").at(0);
  EXPECT_EQ(s.at("verdict"), "review");
  EXPECT_EQ(s.at("frames"), 40);
  EXPECT_TRUE(s.at("validated").get<bool>());
  EXPECT_TRUE(s.at("tracked").get<bool>());
  // The flagged frames first: the two faulty ones, and any other a check
  // flags (before session 25 frame 6, a single-view pose 15 mm off its
  // neighbours, a real glitch of track-rig's that its tracked checkerboard
  // corners no longer make; and label_visibility's, annotate's own mistakes
  // under this fixture's 1.5 cm mocap noise — measured 5 frames, 6 since
  // session 25, shoulders and a knee marked occluded that the truth shows,
  // each checked against the truth here). The frames flagged as misplaced
  // come before those whose only flag is a visibility.
  const auto worst = s.at("worst_frames").get<std::vector<int64_t>>();
  const auto flagged = s.at("flagged_frames").get<std::vector<int64_t>>();
  const auto visibility_only = visibility_only_frames(db);
  for (const auto& [index, views] : visibility_only)
    for (const auto& camera : views)
      EXPECT_TRUE(visibility_differs_from_truth(db, fixture / "truth/walk" / ("labels2d_" + camera + ".json"), camera,
                                                index))
          << "label_visibility flagged frame " << index << " " << camera << " where every visibility is the truth's";
  EXPECT_LE(visibility_only.size(), 7u);
  ASSERT_EQ(worst.size(), 6u);
  ASSERT_LE(flagged.size() - visibility_only.size(), 4u) << s.at("flagged_frames").dump();
  const std::set<int64_t> flagged_set(flagged.begin(), flagged.end());
  EXPECT_TRUE(flagged_set.count(20) && flagged_set.count(30)) << s.at("flagged_frames").dump();
  // The worst frames are flagged ones (all of them, when they fit), the two faults among them.
  const std::set<int64_t> worst_first(worst.begin(),
                                      worst.begin() + static_cast<std::ptrdiff_t>(std::min(flagged.size(), worst.size())));
  const std::string lists = "worst " + s.at("worst_frames").dump() + ", flagged " + s.at("flagged_frames").dump();
  for (const int64_t i : worst_first) EXPECT_TRUE(flagged_set.count(i)) << lists;
  if (flagged.size() <= worst.size()) {
    EXPECT_EQ(worst_first, flagged_set) << lists;
  }
  EXPECT_TRUE(worst_first.count(20) && worst_first.count(30)) << lists;
  EXPECT_GE(s.at("flagged_frames_per_check").value("rig_glitch", 0), 1) << s.dump(1);
  EXPECT_GE(s.at("flagged_frames_per_check").value("label_on_body", 0), 1) << s.dump(1);

  // PCK and AUC against the truth, computed here.
  Pck all;
  std::map<std::string, Pck> per_camera;
  for (const std::string camera : {"fisheye_left", "fisheye_right"}) {
    const Pck p = pck_of(db, fixture / "truth/walk" / ("labels2d_" + camera + ".json"), camera);
    per_camera[camera] = p;
    all.evaluated += p.evaluated, all.correct += p.correct, all.auc_sum += p.auc_sum;
    const auto& t = s.at("pck_vs_truth").at(camera).at("all");
    EXPECT_EQ(t.at("evaluated").get<int>(), p.evaluated) << camera;
    EXPECT_NEAR(t.at("pck_percent").get<double>(), 100.0 * p.correct / p.evaluated, 1e-9) << camera;
    EXPECT_NEAR(t.at("auc_percent").get<double>(), 100.0 * p.auc_sum / p.evaluated, 1e-9) << camera;
  }
  const auto& t_all = s.at("pck_vs_truth").at("all").at("all");
  EXPECT_NEAR(t_all.at("pck_percent").get<double>(), 100.0 * all.correct / all.evaluated, 1e-9);
  const double pck_right = s.at("pck_vs_truth").at("fisheye_right").at("all").at("pck_percent").get<double>();
  const double pck_left = s.at("pck_vs_truth").at("fisheye_left").at("all").at("pck_percent").get<double>();
  std::printf("PCK@20 against the truth: fisheye_left %.2f %%, fisheye_right %.2f %%, all %.2f %% (AUC %.2f %%)\n",
              pck_left, pck_right, t_all.at("pck_percent").get<double>(), t_all.at("auc_percent").get<double>());
  EXPECT_GE(pck_right, 99.0);
  EXPECT_LE(pck_left, pck_right - 2.0);

  // The page in the browser.
  const test::ShellResult check = test::run_shell(fmt::format("/usr/bin/node '{}/tests/viewer/qc_report_browser_check.cjs' '{}' '{}' '{}'",
                                                              EGOCAP_SOURCE_DIR, puppeteer.string(),
                                                              (out / "report.html").string(), out.string()));
  std::printf("qc_report_browser_check.cjs: %s\n", check.output.c_str());
  ASSERT_EQ(check.exit_code, 0) << check.output;
  const nlohmann::json page = nlohmann::json::parse(check.output.substr(check.output.find('{')), nullptr, false);
  ASSERT_FALSE(page.is_discarded()) << check.output;
  EXPECT_EQ(page.at("sequences"), 1);
  EXPECT_EQ(page.at("views").get<int>(), 2 * static_cast<int>(worst.size()));
  EXPECT_EQ(page.at("images_drawn").get<int>(), 2 * static_cast<int>(worst.size()));
  EXPECT_EQ(page.at("frames").at(0).get<int64_t>(), worst[0]);
  EXPECT_GE(page.at("flag_marks").get<int>(), 2);
  EXPECT_EQ(page.at("pck_tables"), 1);
  EXPECT_EQ(page.at("pck_curves"), 3);  // two cameras and the pool
  EXPECT_GT(page.at("label_dots").get<int>(), 100);
  EXPECT_GT(page.at("tracker_marks").get<int>(), 100);
  EXPECT_EQ(page.at("hidden_label_dots"), 0);

  const cv::Mat on = cv::imread((out / "views_on.png").string(), cv::IMREAD_COLOR);
  const cv::Mat off = cv::imread((out / "views_off.png").string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(on.empty());
  ASSERT_FALSE(off.empty());
  const int labels_on = count_colour(on, 0, 229, 255), labels_off = count_colour(off, 0, 229, 255);
  const int tracker_on = count_colour(on, 255, 0, 255), tracker_off = count_colour(off, 255, 0, 255);
  std::printf("first frame's views %dx%d: label pixels %d on / %d off, tracker pixels %d on / %d off\n", on.cols, on.rows,
              labels_on, labels_off, tracker_on, tracker_off);
  EXPECT_GT(labels_on, 100);
  EXPECT_LT(labels_off, labels_on / 10 + 1);
  EXPECT_GT(tracker_on, 100);
  EXPECT_LT(tracker_off, tracker_on / 10 + 1);
}

}  // namespace qc_report_browser_test
}  // namespace egocap
