// egocap validate end to end: synth sessions labelled through the product's
// own chain, clean and with one injected fault each, the way a lab's mistakes
// reach a store — a wrong clock offset given to annotate (or a registration
// that is off), a mapping with left and right exchanged, a mocap file with a
// spiking or zeroed joint, rig poses off by millimetres or a degree — and
// validate's verdicts against the frames the fault was put in.
//   mocapreg-checkerboard-s3: noise-free mocap in a moved world (registered);
//   kill-checkerboard-s1: synth's default Captury-like mocap noise (1.5 cm).
// Both 40 walk frames at 640x512.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

#include <fmt/format.h>

#include "annotate/bvh.h"
#include "augment/matte.h"
#include "core/json_io.h"
#include "storage/store.h"
#include "tests/capture/synth_util.h"
#include "tests/test_paths.h"
#include "validate/validate.h"

using namespace egocap;
namespace fs = std::filesystem;

namespace validate_faults_test {

std::string read_all(const fs::path& p) {
  std::ifstream in(p);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

int run_cli(const std::string& args, const fs::path& log) {
  const std::string cmd = fmt::format("'{}' --quiet {} >> '{}' 2>&1", EGOCAP_CLI, args, log.string());
  return WEXITSTATUS(std::system(cmd.c_str()));
}

/// A session that shares the fixture's images (symlinks) but has its own
/// mocap file, so a test can put a fault in it.
fs::path session_with_own_mocap(const fs::path& fixture, const fs::path& dir) {
  fs::create_directories(dir / "sequences" / "walk");
  for (const char* entry : {"boards", "calibration", "truth"})
    if (fs::exists(fixture / entry)) fs::create_directory_symlink(fixture / entry, dir / entry);
  fs::copy_file(fixture / "session.json", dir / "session.json");
  for (const char* entry : {"fisheye", "static"})
    fs::create_directory_symlink(fixture / "sequences" / "walk" / entry, dir / "sequences" / "walk" / entry);
  fs::copy_file(fixture / "sequences" / "walk" / "mocap.bvh", dir / "sequences" / "walk" / "mocap.bvh");
  return dir;
}

struct Case {
  fs::path dir, session, tracked, log;
  bool registered = false;  // the mocap's world is moved: register-mocap places it
  double truth_offset_s = 0;
};

/// ingest + track-rig (+ register-mocap) once per fixture into `tracked`.
Case prepare(const std::string& fixture_name, bool registered) {
  Case c;
  const fs::path fixture = test::fixture_session(fixture_name);
  EXPECT_FALSE(fixture.empty());
  c.dir = fs::path(test_paths::kTestTmp) / ("validate_" + fixture_name);
  fs::remove_all(c.dir);
  fs::create_directories(c.dir);
  c.log = c.dir / "log.txt";
  c.registered = registered;
  c.session = session_with_own_mocap(fixture, c.dir / "session");
  c.truth_offset_s =
      read_json_file(fixture / "truth/mocap.json")["sequences"]["walk"]["mocap_offset_s"].get<double>();
  c.tracked = c.dir / "tracked.db";
  EXPECT_EQ(run_cli(fmt::format("ingest '{}' --db '{}'", c.session.string(), c.tracked.string()), c.log), 0)
      << read_all(c.log);
  EXPECT_EQ(run_cli(fmt::format("track-rig --db '{}' --sequence walk", c.tracked.string()), c.log), 0) << read_all(c.log);
  if (registered) {
    EXPECT_EQ(run_cli(fmt::format("register-mocap --db '{}' --mapping captury --units mm", c.tracked.string()), c.log), 0)
        << read_all(c.log);
  }
  return c;
}

/// A copy of the tracked store, annotated (offset_error_s added to the clock
/// annotate is given; `mapping` a built-in name or a file), then validated.
validate::SequenceValidation annotate_and_validate(const Case& c, const std::string& name, double offset_error_s = 0,
                                                   const std::string& mapping = "captury") {
  const fs::path db = c.dir / (name + ".db");
  fs::remove(db);
  fs::copy_file(c.tracked, db);
  std::string placement;
  if (c.registered) {
    if (offset_error_s != 0) {  // a registration whose clock is off
      storage::Store store = storage::Store::open(db);
      const auto seq = *store.find_sequence(store.sessions().at(0).id, "walk");
      auto reg = *store.mocap_registration(seq);
      reg.offset_s += offset_error_s;
      store.upsert_mocap_registration(reg);
    }
    placement = "--mocap-registration require";
  } else {
    placement = fmt::format("--mocap-registration none --axes zxy --mocap-offset {:.9f}", c.truth_offset_s + offset_error_s);
  }
  EXPECT_EQ(run_cli(fmt::format("annotate --db '{}' --mapping '{}' --units mm {} --allow-partial-mocap", db.string(),
                                mapping, placement),
                    c.log),
            0)
      << read_all(c.log);
  storage::Store store = storage::Store::open(db);
  validate::ValidateOptions o;
  o.quiet = true;
  const auto summary = validate::run_validate(store, o);
  EXPECT_EQ(summary.sequences.size(), 1u);
  return summary.sequences.empty() ? validate::SequenceValidation{} : summary.sequences[0];
}

std::set<int64_t> flagged_frames(const validate::FaultReport& r, const std::string& check) {
  std::set<int64_t> out;
  for (const auto& v : r.verdicts)
    if (v.flagged && v.check == check) out.insert(v.index);
  return out;
}

std::string flagged_text(const validate::FaultReport& r) {
  std::string out;
  for (const auto& v : r.verdicts)
    if (v.flagged) out += fmt::format("\n  frame {} {}: {}", v.index, v.check, v.message);
  return out;
}

class ValidateFaults : public ::testing::TestWithParam<std::pair<std::string, bool>> {};

TEST_P(ValidateFaults, CleanSessionsPassAndEachInjectedFaultIsNamed) {
  const auto [fixture, registered] = GetParam();
  const Case c = prepare(fixture, registered);
  ASSERT_FALSE(HasFailure());
  const double frame_s = 1.0 / 30.0;

  // Clean: no frame flagged; the clock within 5 ms (measured: noise-free
  // s3 −0.05 ms, noisy s1 see the printout).
  const auto clean = annotate_and_validate(c, "clean");
  std::printf("%s clean: %s\n", fixture.c_str(), clean.report.brief().c_str());
  // A flag on a clean session must be a real error: only a single-view rig
  // pose the truth puts more than 5 mm away (track-rig's weak poses).
  {
    const auto truth = read_json_file(c.session / "truth/walk/rig_poses.json");
    for (const auto& v : clean.report.verdicts) {
      if (!v.flagged) continue;
      EXPECT_EQ(v.check, "rig_glitch") << v.message;
      EXPECT_NE(v.message.find("single-view"), std::string::npos) << v.message;
      storage::Store store = storage::Store::open(c.dir / "clean.db");
      const auto seq = *store.find_sequence(store.sessions().at(0).id, "walk");
      const auto frame = *store.find_frame(seq, v.index);
      const auto& t = truth.at("frames").at(static_cast<size_t>(v.index)).at("world_from_rig").at("translation_m");
      const Vec3 truth_t(t[0].get<double>(), t[1].get<double>(), t[2].get<double>());
      const double error_mm = 1e3 * (store.rig_pose(frame)->world_from_rig->translation - truth_t).norm();
      std::printf("  clean flag, frame %lld: %.1f mm from the truth: %s\n", static_cast<long long>(v.index), error_mm,
                  v.message.c_str());
      EXPECT_GT(error_mm, 5.0) << v.message;
    }
  }
  ASSERT_TRUE(clean.report.offset.estimated) << clean.report.offset.reason;
  // The clock: noise-free within 1 ms (measured +0.14 ms ± 0.28); under 1.5 cm
  // mocap noise over 40 frames within 4 σ (measured −0.10 ± 6.1 ms), and never
  // flagged (a fault is ≥ half a frame, 16.7 ms).
  EXPECT_FALSE(clean.report.offset.flagged);
  if (registered) {
    EXPECT_LT(std::abs(clean.report.offset.offset_s), 0.001);
  } else {
    EXPECT_LT(std::abs(clean.report.offset.offset_s), 4 * clean.report.offset.sigma_s);
  }

  // The mocap 2 frames late and 1.5 frames early: every frame flagged, the lag
  // within 5 ms, and the message gives the fix.
  for (const double frames : {2.0, -1.5}) {
    const auto late = annotate_and_validate(c, fmt::format("offset{}", frames), frames * frame_s);
    std::printf("%s mocap %+.1f frames: %s\n", fixture.c_str(), frames, late.report.offset.reason.c_str());
    EXPECT_TRUE(late.report.offset.flagged) << late.report.brief();
    // Noise-free within 0.5 ms (measured −66.5 and +49.9 ms for −66.7 / +50.0);
    // under 1.5 cm noise within 8 ms (measured −71.1 ± 6.3 and +53.1 ± 6.0).
    EXPECT_NEAR(late.report.offset.offset_s, -frames * frame_s, registered ? 0.0005 : 0.008);
    EXPECT_EQ(static_cast<int>(flagged_frames(late.report, "mocap_offset").size()), late.report.frames_scored);
    EXPECT_NE(late.report.offset.reason.find("annotate with the mocap offset"), std::string::npos);
  }

  // Left and right exchanged in the mapping: every frame a swap.
  {
    std::string text = read_all(fs::path(test_paths::kSourceDir) / "schemas/mappings/captury.json");
    std::string swapped;
    for (size_t i = 0; i < text.size();) {
      if (text.compare(i, 4, "Left") == 0) swapped += "Right", i += 4;
      else if (text.compare(i, 5, "Right") == 0) swapped += "Left", i += 5;
      else swapped += text[i++];
    }
    const fs::path mapping = c.dir / "captury_swapped.json";
    std::ofstream(mapping) << swapped;
    const auto swap = annotate_and_validate(c, "swap", 0, mapping.string());
    const auto frames = flagged_frames(swap.report, "left_right_swap");
    EXPECT_EQ(static_cast<int>(frames.size()), swap.report.frames_scored) << swap.report.brief();
  }

  // The mocap file with a spike (the left forearm turned 60° for the mocap
  // samples of one video frame) and a dropout (the right forearm's channels
  // zeroed for three), at known video frames.
  {
    const fs::path bvh_path = c.session / "sequences/walk/mocap.bvh";
    const std::string original = read_all(bvh_path);
    annotate::Bvh bvh = annotate::read_bvh(bvh_path, {.units = "mm"});
    const double offset = c.truth_offset_s;
    const auto sample_at_video = [&](double t_video) {
      return static_cast<int>(std::lround((t_video + offset) / bvh.frame_time_s));
    };
    const int elbow = bvh.find("LeftForeArm");
    ASSERT_GE(elbow, 0);
    // Spike: every mocap sample within ± half a video frame of video frame 12
    // (so the video frame itself sees it, not only its neighbours' interpolation).

    for (int k = sample_at_video(12 * frame_s - 0.5 * frame_s); k <= sample_at_video(12 * frame_s + 0.5 * frame_s); ++k)
      for (int ch = 0; ch < static_cast<int>(bvh.joints[elbow].channels.size()); ++ch)
        if (bvh.joints[elbow].channels[ch] >= annotate::BvhChannel::kXrot)
          bvh.motion[static_cast<size_t>(k) * bvh.num_channels + bvh.joints[elbow].first_channel + ch] += 60.0;
    // A dropout: the right forearm's rotation channels written as zeros for
    // video frames 25-27 (the elbow snaps straight: its rest pose).
    const int dropped = bvh.find("RightForeArm");
    ASSERT_GE(dropped, 0);

    for (int k = sample_at_video(24.5 * frame_s); k <= sample_at_video(27.5 * frame_s); ++k)
      for (int ch = 0; ch < static_cast<int>(bvh.joints[dropped].channels.size()); ++ch)
        if (bvh.joints[dropped].channels[ch] >= annotate::BvhChannel::kXrot)
          bvh.motion[static_cast<size_t>(k) * bvh.num_channels + bvh.joints[dropped].first_channel + ch] = 0.0;
    annotate::write_bvh(bvh, bvh_path, {.metres_per_unit = 0.001});
    const auto faulty = annotate_and_validate(c, "mocap_faults");
    std::ofstream(bvh_path) << original;
    const auto frames = flagged_frames(faulty.report, "mocap_joint");
    std::printf("%s mocap faults:%s\n", fixture.c_str(), flagged_text(faulty.report).c_str());
    // What the faults did to the labels: each frame's largest label move
    // against the clean run, and the label's spike threshold.
    const auto labels_of = [&](const fs::path& db) {
      storage::Store store = storage::Store::open(db);
      const auto seq = *store.find_sequence(store.sessions().at(0).id, "walk");
      std::map<int64_t, std::array<Vec3, kNumLabels>> out;
      for (const auto& f : store.frames(seq))
        for (const auto& j : store.mocap_joints(f.id))
          if (j.source.rfind("mocap:", 0) == 0) out[f.row.index][static_cast<int>(j.label)] = j.position_in_world_m;
      return out;
    };
    const auto before = labels_of(c.dir / "clean.db"), after = labels_of(c.dir / "mocap_faults.db");
    int must = 0;
    for (const auto& [f, labels] : after) {
      double moved = 0, ratio = 0;
      for (int l = 0; l < kNumLabels; ++l) {
        const double d = (labels[l] - before.at(f)[l]).norm();
        moved = std::max(moved, d);
        ratio = std::max(ratio, d / faulty.report.spike_threshold_m[l]);
      }
      if (frames.count(f)) {
        EXPECT_GT(moved, 0.005) << "frame " << f << " flagged but its labels did not move" << flagged_text(faulty.report);
      }
      // A move of twice the threshold is caught (the trimmed fit's residual
      // is the move plus the motion's own, up to the threshold).
      if (ratio > 2) {
        ++must;
        EXPECT_TRUE(frames.count(f)) << "frame " << f << ": labels moved " << 1e3 * moved << " mm"
                                     << flagged_text(faulty.report);
      }
      if (moved > 0.005) std::printf("  frame %lld: labels moved %.0f mm, %.1f x the threshold, %s\n",
                                     static_cast<long long>(f), 1e3 * moved, ratio, frames.count(f) ? "flagged" : "not flagged");
    }
    EXPECT_GE(must, registered ? 3 : 1);  // the spike's frames (noise-free: 11-13)
    EXPECT_TRUE(frames.count(12)) << flagged_text(faulty.report);
  }

  // The command: JSON out, --fail-on-fault's exit 3 on a faulty store, a
  // store not yet annotated skipped with a warning, an unknown sequence named.
  if (registered) {
    const fs::path json = c.dir / "verdicts.json";
    ASSERT_EQ(run_cli(fmt::format("validate --db '{}' --json '{}' --fail-on-fault", (c.dir / "clean.db").string(),
                                  json.string()), c.log), 0) << read_all(c.log);
    const auto j = read_json_file(json);
    EXPECT_EQ(j.at("sequences").at(0).at("frames_flagged"), 0);
    EXPECT_LT(std::abs(j.at("sequences").at(0).at("offset").at("offset_s").get<double>()), 0.001);
    const fs::path out = c.dir / "swap_cli.txt";
    EXPECT_EQ(run_cli(fmt::format("validate --db '{}' --fail-on-fault", (c.dir / "swap.db").string()), out), 3);
    EXPECT_NE(read_all(out).find("left and right exchanged?"), std::string::npos) << read_all(out);
    EXPECT_NE(read_all(out).find("(--fail-on-fault)"), std::string::npos) << read_all(out);
    const fs::path bare = c.dir / "bare.txt";
    EXPECT_EQ(run_cli(fmt::format("validate --db '{}'", c.tracked.string()), bare), 0) << read_all(bare);
    EXPECT_NE(read_all(bare).find("no mocap labels (run egocap annotate first); skipped"), std::string::npos)
        << read_all(bare);
    const fs::path unknown = c.dir / "unknown.txt";
    EXPECT_EQ(run_cli(fmt::format("validate --db '{}' --sequence nope", c.tracked.string()), unknown), 2);
    EXPECT_NE(read_all(unknown).find("no capture sequence named 'nope'"), std::string::npos) << read_all(unknown);
    // The session folder moved since track-rig: the static images (read by
    // default) are not there; named, with the way on, and nothing written;
    // --no-static-images (and --no-images) check what the store holds.
    const fs::path moved = c.dir / "session_moved", gone = c.dir / "gone.txt";
    const auto stored_verdicts = [&] {
      storage::Store store = storage::Store::open(c.dir / "clean.db");
      return store.qc_results(*store.find_sequence(store.sessions().at(0).id, "walk")).size();
    };
    const size_t before = stored_verdicts();
    fs::rename(c.session, moved);
    EXPECT_EQ(run_cli(fmt::format("validate --db '{}'", (c.dir / "clean.db").string()), gone), 2) << read_all(gone);
    EXPECT_EQ(stored_verdicts(), before);
    EXPECT_NE(read_all(gone).find("--no-static-images to skip that check"), std::string::npos) << read_all(gone);
    EXPECT_EQ(run_cli(fmt::format("validate --db '{}' --no-static-images --no-images --json '{}'",
                                  (c.dir / "clean.db").string(), json.string()),
                      gone),
              0)
        << read_all(gone);
    fs::rename(moved, c.session);
    EXPECT_EQ(read_json_file(json).at("sequences").at(0).at("frames_flagged"), 0);
  }

  // The images: on the clean store every view's labels lie on the body; with
  // the two fisheye cameras' image paths exchanged in the store (a manifest
  // that names them the wrong way round) the crossed pairing fits better.
  {
    validate::ValidateOptions o;
    o.quiet = true;
    o.image_stride = 3;
    o.matte = [](const cv::Mat& bgr8) {
      augment::Matte m;
      augment::compute_matte(bgr8, augment::silhouette_key_options(bgr8.size()), m, "test");
      return m.alpha.clone();
    };
    const auto fraction_stats = [](const validate::FaultReport& r, const std::string& check) {
      int n = 0, flagged = 0;
      double min = INFINITY;
      for (const auto& v : r.verdicts)
        if (v.check == check) ++n, flagged += v.flagged ? 1 : 0, min = std::min(min, v.value);
      return std::tuple{n, flagged, min};
    };
    storage::Store clean_store = storage::Store::open(c.dir / "clean.db");
    const auto ok = validate::run_validate(clean_store, o).sequences.at(0).report;
    const auto [views, views_flagged, min_on_body] = fraction_stats(ok, "label_on_body");
    std::printf("%s images as stored: %d views, %d flagged, min on body %.3f\n", fixture.c_str(), views, views_flagged,
                min_on_body);
    EXPECT_EQ(views, 2 * 14);  // frames 0, 3, ..., 39, both cameras
    EXPECT_EQ(views_flagged, 0) << flagged_text(ok);
    EXPECT_GT(min_on_body, 0.85);  // measured 0.882 (15 of 17) on both; 1.000 over 600 views at 1280x1024 (seed 4)
    EXPECT_TRUE(flagged_frames(ok, "fisheye_images_exchanged").empty());
    // The lens files: each camera's image circle on its own lens's centre.
    {
      const auto [lens_views, lens_flagged, lens_min] = fraction_stats(ok, "fisheye_lens");
      double lens_max = 0;
      for (const auto& v : ok.verdicts)
        if (v.check == "fisheye_lens") lens_max = std::max(lens_max, v.value);
      std::printf("%s lens files as stored: %d views, %d flagged, circle %.3f-%.3f px from the lens centre\n",
                  fixture.c_str(), lens_views, lens_flagged, lens_min, lens_max);
      EXPECT_EQ(lens_views, 2 * 14);
      EXPECT_EQ(lens_flagged, 0) << flagged_text(ok);
      EXPECT_LT(lens_max, 0.5);  // measured 0.006-0.017 px (synth's circle is its lens's)
    }
    // The two lens files exchanged (as ingest would store a manifest that names
    // them the wrong way round), then one camera's given to both.
    for (const bool same_file : {false, true}) {
      const fs::path db = c.dir / "lenses.db";
      fs::remove(db);
      fs::copy_file(c.dir / "clean.db", db);
      storage::Store store = storage::Store::open(db);
      const auto session = store.sessions().at(0).id;
      auto left = store.get_camera(*store.find_camera(session, "fisheye_left"));
      auto right = store.get_camera(*store.find_camera(session, "fisheye_right"));
      const nlohmann::json left_model = left.model;
      left.model = right.model;
      if (!same_file) right.model = left_model;
      store.upsert_camera(left);
      store.upsert_camera(right);
      const auto r = validate::run_validate(store, o).sequences.at(0).report;
      const auto [lviews, lflagged, lmin] = fraction_stats(r, "fisheye_lens");
      std::printf("%s lens files %s: %d of %d views flagged\n", fixture.c_str(), same_file ? "the same" : "exchanged",
                  lflagged, lviews);
      EXPECT_EQ(lflagged, 2 * 14) << flagged_text(r);
      for (const auto& v : r.verdicts)
        if (v.check == "fisheye_lens" && v.flagged) {
          EXPECT_NE(v.message.find(same_file ? "have the same lens file" : "lens files (or their image folders) are exchanged"),
                    std::string::npos)
              << v.message;
          break;
        }
    }

    const fs::path db = c.dir / "exchanged.db";
    fs::remove(db);
    fs::copy_file(c.dir / "clean.db", db);
    storage::Store store = storage::Store::open(db);
    store.exec("UPDATE frame_images SET image_path = CASE WHEN image_path LIKE '%fisheye_left%' "
               "THEN replace(image_path, 'fisheye_left', 'fisheye_right') "
               "ELSE replace(image_path, 'fisheye_right', 'fisheye_left') END "
               "WHERE image_path LIKE '%fisheye_left%' OR image_path LIKE '%fisheye_right%'");
    const auto swapped = validate::run_validate(store, o).sequences.at(0).report;
    const auto exchanged = flagged_frames(swapped, "fisheye_images_exchanged");
    const auto [sviews, sflagged, smin] = fraction_stats(swapped, "label_on_body");
    std::printf("%s images exchanged: %zu of 14 frames flagged exchanged, %d of %d views with labels off the body "
                "(min on body %.3f)\n",
                fixture.c_str(), exchanged.size(), sflagged, sviews, smin);
    EXPECT_EQ(exchanged.size(), 14u) << swapped.brief();
    EXPECT_EQ(sflagged, sviews);  // measured: every view, 29-35 % of its labels on the body
    for (const auto& v : swapped.verdicts)
      if (v.check == "fisheye_images_exchanged" && v.flagged) {
        EXPECT_NE(v.message.find("image folders (or their manifest entries) are exchanged?"), std::string::npos)
            << v.message;
        break;
      }
  }

  // The tracker's agreement (track-body from the images, stochastic for
  // speed): none flagged as stored; left and right exchanged in the stored
  // mocap labels at frames 10-19, the tracker's joints left as the images put
  // them: those frames flagged by tracker_agreement (besides left_right_swap).
  if (registered) {
    const fs::path db = c.dir / "tracked_body.db";
    fs::remove(db);
    fs::copy_file(c.dir / "clean.db", db);
    ASSERT_EQ(run_cli(fmt::format("track-body --db '{}' --stochastic", db.string()), c.log), 0) << read_all(c.log);
    storage::Store store = storage::Store::open(db);
    validate::ValidateOptions o;
    o.quiet = true;
    const auto agree = validate::run_validate(store, o).sequences.at(0).report;
    int views = 0;
    for (const auto& v : agree.verdicts) views += v.check == "tracker_agreement" ? 1 : 0;
    EXPECT_GE(views, 2 * 38);  // both cameras of (nearly) every frame
    EXPECT_TRUE(flagged_frames(agree, "tracker_agreement").empty()) << flagged_text(agree);
    // Visibility against the tracker's body (label_visibility): as annotated,
    // none contradicted; `qc inject` marking visible labels occluded, those
    // frames; annotate run without its occlusion test (every label in the
    // image "visible"), most frames.
    int visibility_views = 0;
    for (const auto& v : agree.verdicts) visibility_views += v.check == "label_visibility" ? 1 : 0;
    EXPECT_GE(visibility_views, 2 * 38);
    EXPECT_TRUE(flagged_frames(agree, "label_visibility").empty()) << flagged_text(agree);
    {
      const fs::path hidden = c.dir / "hidden.db";
      ASSERT_EQ(run_cli(fmt::format("qc inject --db '{}' --out '{}' --fault label_hiddenx1 --seed 4", db.string(),
                                    hidden.string()),
                        c.log),
                0)
          << read_all(c.log);
      const auto injected = read_json_file(hidden.string() + ".faults.json");
      std::set<int64_t> frames;
      std::string described;
      for (const auto& f : injected.at("sequences").at(0).at("faults")) {
        frames.insert(f.at("frames").at(0).get<int64_t>());
        described += f.at("description").get<std::string>() + "; ";
      }
      storage::Store hs = storage::Store::open(hidden);
      const auto r = validate::run_validate(hs, o).sequences.at(0).report;
      std::printf("qc inject label_hiddenx1: %s validate's label_visibility flags %zu frames\n", described.c_str(),
                  flagged_frames(r, "label_visibility").size());
      EXPECT_EQ(flagged_frames(r, "label_visibility"), frames) << described << flagged_text(r);
    }
    {
      const fs::path unoccluded = c.dir / "no_occlusion.db";
      fs::remove(unoccluded);
      fs::copy_file(db, unoccluded);
      ASSERT_EQ(run_cli(fmt::format("annotate --db '{}' --mapping captury --units mm --mocap-registration require "
                                    "--allow-partial-mocap --no-occlusion",
                                    unoccluded.string()),
                        c.log),
                0)
          << read_all(c.log);
      storage::Store us = storage::Store::open(unoccluded);
      const auto r = validate::run_validate(us, o).sequences.at(0).report;
      const size_t hit = flagged_frames(r, "label_visibility").size();
      std::printf("annotate --no-occlusion: label_visibility flags %zu of %d frames\n", hit, r.frames_scored);
      EXPECT_GE(hit, 36u) << flagged_text(r);  // measured 40 of 40
    }
    const auto seq = *store.find_sequence(store.sessions().at(0).id, "walk");
    std::set<int64_t> swapped;
    for (const auto& f : store.frames(seq)) {
      if (f.row.index < 10 || f.row.index > 19) continue;
      auto joints = store.mocap_joints(f.id);
      std::vector<storage::MocapJointRow> rows;
      std::map<int, Vec3> mocap;
      for (const auto& j : joints)
        if (j.source.rfind("mocap:", 0) == 0) mocap[static_cast<int>(j.label)] = j.position_in_world_m;
      for (auto j : joints)
        if (j.source.rfind("mocap:", 0) == 0) {
          j.position_in_world_m = mocap.at(kLabelFlip[static_cast<int>(j.label)]);
          rows.push_back(j);
        }
      store.upsert_mocap_joints(rows);
      swapped.insert(f.row.index);
    }
    const auto disagree = validate::run_validate(store, o).sequences.at(0).report;
    EXPECT_EQ(flagged_frames(disagree, "tracker_agreement"), swapped) << flagged_text(disagree);
    EXPECT_EQ(flagged_frames(disagree, "left_right_swap"), swapped);
  }

  // Rig poses off: 10 mm, 1° and (noise-free mocap only) a 5 mm translation alone.
  {
    const fs::path db = c.dir / "glitch.db";
    fs::remove(db);
    fs::copy_file(c.dir / "clean.db", db);
    storage::Store store = storage::Store::open(db);
    const auto seq = *store.find_sequence(store.sessions().at(0).id, "walk");
    auto poses = store.rig_poses(seq);
    std::map<int64_t, storage::FrameId> ids;
    for (const auto& f : store.frames(seq)) ids.emplace(f.row.index, f.id);
    struct Glitch {
      int64_t frame;
      Vec3 shift_m;
      double turn_deg;
    };
    std::vector<Glitch> glitches = {{9, Vec3(0.006, -0.006, 0.005), 0.0}, {20, Vec3::Zero(), 1.0}};
    if (registered) glitches.push_back({30, Vec3(0.0, 0.005, 0.0), 0.0});
    std::vector<storage::RigPoseRow> changed;
    for (const auto& g : glitches)
      for (auto p : poses)
        if (p.frame.value == ids.at(g.frame).value) {
          p.world_from_rig->translation += g.shift_m;
          p.world_from_rig->rotation =
              p.world_from_rig->rotation * Eigen::Quaterniond(Eigen::AngleAxisd(deg_to_rad(g.turn_deg), Vec3(1, 1, 0).normalized()));
          changed.push_back(p);
        }
    ASSERT_EQ(changed.size(), glitches.size());
    store.upsert_rig_poses(changed);
    validate::ValidateOptions o;
    o.quiet = true;
    const auto summary = validate::run_validate(store, o);
    const auto& report = summary.sequences.at(0).report;
    std::set<int64_t> expected = flagged_frames(clean.report, "rig_glitch");  // track-rig's own weak poses
    for (const auto& g : glitches) expected.insert(g.frame);
    EXPECT_EQ(flagged_frames(report, "rig_glitch"), expected) << flagged_text(report);
    // The verdicts are in the store, the clean run's replaced.
    int stored = 0;
    for (const auto& q : store.qc_results(seq, true)) stored += q.check_name == "rig_glitch" ? 1 : 0;
    EXPECT_EQ(stored, static_cast<int>(expected.size()));
  }

  // Against the static images (validate's default; --no-static-images skips
  // them): under 1.5 cm mocap noise a 5 mm rig glitch is at the edge of what
  // the motion test can tell from the walk's own kinks (6 mm) and far below
  // the mocap's noise; the board's
  // reprojection names it (measured 0.79 px against a 0.48 px threshold at
  // 640x512; the clean frames 0.1-0.2 px). The images add no other flag.
  if (!registered) {
    const fs::path clean_db = c.dir / "clean.db", db = c.dir / "glitch_static.db";
    ASSERT_EQ(run_cli(fmt::format("qc inject --db '{}' --out '{}' --fault rig_translation=5x1 --seed 2", clean_db.string(),
                                  db.string()),
                      c.log),
              0)
        << read_all(c.log);
    const auto injected = read_json_file(db.string() + ".faults.json");
    const int64_t frame = injected.at("sequences").at(0).at("faults").at(0).at("frames").at(0).get<int64_t>();
    for (const bool with_images : {false, true}) {
      storage::Store store = storage::Store::open(db);
      const fs::path out = c.dir / (with_images ? "static_on.json" : "static_off.json");
      ASSERT_EQ(run_cli(fmt::format("validate --db '{}' --no-images {} --json '{}'", db.string(),
                                    with_images ? "" : "--no-static-images", out.string()),
                        c.log),
                0)
          << read_all(c.log);
      const auto verdicts = read_json_file(out);
      std::set<int64_t> rig;
      std::string why;
      for (const auto& v : verdicts.at("sequences").at(0).at("flagged"))
        if (v.at("check") == "rig_glitch") {
          rig.insert(v.at("frame").get<int64_t>());
          if (v.at("frame").get<int64_t>() == frame) why = v.at("message").get<std::string>();
        }
      std::printf("%s 5 mm glitch at frame %lld, static images %s: rig_glitch flags %zu frames%s%s\n", fixture.c_str(),
                  static_cast<long long>(frame), with_images ? "on" : "off", rig.size(), why.empty() ? "" : ": ",
                  why.c_str());
      // Without the images the motion test may or may not see it: 5 mm is
      // just under its 6 mm threshold, plus the poses' own error (since
      // session 25's refined checkerboard corners it sees this one: 6.9 mm).
      if (with_images) {
        EXPECT_TRUE(rig.count(frame)) << read_all(c.log);
        EXPECT_NE(why.find("px RMS off the corners of its static views"), std::string::npos) << why;
        std::set<int64_t> expected = flagged_frames(clean.report, "rig_glitch");
        expected.insert(frame);
        EXPECT_EQ(rig, expected);  // nothing else: the clean store's own flags and the glitch
      }
    }
  }

  // `egocap qc inject` (the product's fault injection) on the clean store,
  // one fault per copy, then validate on the copy: the fault's own check
  // flags its frame; the fisheye labels of that frame are placed again (a
  // label moved 20 cm moves in the image), the other frames' are as they
  // were, and the input store is left as it was. Then `egocap qc roc` on the
  // clean store. Noise-free mocap only (the other fixture adds nothing here).
  if (registered) {
    const fs::path clean_db = c.dir / "clean.db";
    const auto labels_of = [](const fs::path& db, int64_t index) {
      storage::Store store = storage::Store::open(db);
      const auto session = store.sessions().at(0).id;
      const auto frame = *store.find_frame(*store.find_sequence(session, "walk"), index);
      std::map<std::pair<std::string, int>, Vec2> out;  // (camera[+mirrored], label)
      for (const auto& cam : store.cameras(session))
        for (const auto& l : store.labels_2d(frame, cam.id))
          out[{cam.row.name + (l.mirrored_from ? "+mirrored" : ""), static_cast<int>(l.label)}] = l.uv_px;
      return out;
    };
    for (const std::string fault : {"rig_translation=10", "label_moved=20", "left_right_swap", "label_frozen"}) {
      const fs::path db = c.dir / "injected.db";
      const std::string spec = fault + "x1";
      ASSERT_EQ(run_cli(fmt::format("qc inject --db '{}' --out '{}' --fault {} --seed 5", clean_db.string(), db.string(),
                                    spec),
                        c.log),
                0)
          << read_all(c.log);
      const auto injected = read_json_file(db.string() + ".faults.json");
      const auto& f = injected.at("sequences").at(0).at("faults").at(0);
      const auto frames = f.at("frames").get<std::vector<int64_t>>();
      const std::string check = f.at("expected_check").get<std::string>();
      ASSERT_EQ(run_cli(fmt::format("validate --db '{}' --no-images --json '{}.json'", db.string(), db.string()), c.log), 0)
          << read_all(c.log);
      std::set<int64_t> hit;
      const auto verdicts = read_json_file(db.string() + ".json");  // held: a loop over a temporary's member dangles
      for (const auto& v : verdicts.at("sequences").at(0).at("flagged"))
        if (v.at("check") == check) hit.insert(v.at("frame").get<int64_t>());
      for (const int64_t i : frames) EXPECT_TRUE(hit.count(i)) << spec << ": " << f.dump() << " not flagged by " << check;
      // The fisheye labels: placed again at the fault's frame, untouched far from it.
      const auto before = labels_of(clean_db, frames[0]), after = labels_of(db, frames[0]);
      double moved_px = 0;
      for (const auto& [key, uv] : after)
        if (uv.allFinite() && before.at(key).allFinite()) moved_px = std::max(moved_px, (uv - before.at(key)).norm());
      std::printf("qc inject %s: %s; validate's %s flags %zu of %zu; labels moved up to %.1f px\n", spec.c_str(),
                  f.at("description").get<std::string>().c_str(), check.c_str(), hit.size(), frames.size(), moved_px);
      if (fault != "label_frozen") {
        EXPECT_GT(moved_px, 3.0) << spec;
      }
      const int64_t far = frames[0] > 20 ? 2 : 37;
      const auto far_before = labels_of(clean_db, far), far_after = labels_of(db, far);
      for (const auto& [key, uv] : far_after)
        EXPECT_TRUE((!uv.allFinite() && !far_before.at(key).allFinite()) || uv == far_before.at(key)) << spec << " frame " << far;
    }
    // The input store: as it was (its rig poses and verdicts).
    EXPECT_EQ(flagged_frames(clean.report, "rig_glitch").size(),
              [&] {
                storage::Store store = storage::Store::open(clean_db);
                int n = 0;
                for (const auto& q : store.qc_results(*store.find_sequence(store.sessions().at(0).id, "walk"), true))
                  n += q.check_name == "rig_glitch";
                return static_cast<size_t>(n);
              }());
    EXPECT_NE(run_cli(fmt::format("qc inject --db '{}' --out '{}' --fault label_zeroed", clean_db.string(),
                                  clean_db.string()),
                      c.log),
              0);
    EXPECT_NE(read_all(c.log).find("the output must not be the input store"), std::string::npos);
    // qc roc: one fault per case on 40 frames, every case found at the default thresholds.
    const fs::path roc = c.dir / "roc.json";
    ASSERT_EQ(run_cli(fmt::format("qc roc --db '{}' --count 1 --fault rig_rotation=1 --fault label_zeroed --fault "
                                  "clock_offset=2 --json '{}'",
                                  clean_db.string(), roc.string()),
                      c.log),
              0)
        << read_all(c.log);
    const auto roc_json = read_json_file(roc);
    for (const auto& k : roc_json.at("cases")) {
      for (const auto& p : k.at("points"))
        if (p.at("scale") == 1.0) {
          EXPECT_EQ(p.at("detected"), p.at("fault_frames")) << k.dump();
          EXPECT_EQ(p.at("false_alarms"), 0) << k.dump();
        }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Fixtures, ValidateFaults,
                         ::testing::Values(std::make_pair(std::string("mocapreg-checkerboard-s3"), true),
                                           std::make_pair(std::string("kill-checkerboard-s1"), false)),
                         [](const auto& info) { return info.param.second ? std::string("NoiseFreeMovedWorld") : std::string("CapturyLikeNoise"); });

}  // namespace validate_faults_test
