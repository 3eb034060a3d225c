// `egocap register-mocap` end to end, as a lab runs it: ingest, track-rig,
// register-mocap, annotate with the stored registration, and only then a look
// at the studio's truth (truth/mocap.json: the offset and world the synth
// mocap system used; truth/<seq>/labels2d_*.json: the labels of the
// noise-free body).
//
// Sessions (tests/CMakeLists.txt):
//   mocapreg-checkerboard-s3  noise-free mocap whose world is turned 30° and
//                             shifted (0.6, -0.4, 0.05) m, clock 0.42 s ahead;
//   kill-checkerboard-s1      the default Captury-like mocap (15 mm per axis),
//                             the studio's own world, 0.137 s ahead.

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "core/camera_io.h"
#include "core/geometry.h"
#include "core/json_io.h"
#include "storage/store.h"
#include "tests/capture/synth_util.h"
#include "tests/shell_command.h"
#include "tests/test_paths.h"

namespace egocap {
namespace {

namespace fs = std::filesystem;

struct LabelFigures {
  std::vector<double> errors_px;  // sorted; labels both call labelled
  int total = 0, agree = 0;
  double mean() const {
    double s = 0;
    for (double e : errors_px) s += e;
    return errors_px.empty() ? NAN : s / static_cast<double>(errors_px.size());
  }
  double p99() const { return errors_px.empty() ? NAN : errors_px[std::min(errors_px.size() - 1, static_cast<size_t>(0.99 * errors_px.size()))]; }
  double agreement() const { return total ? static_cast<double>(agree) / total : NAN; }
};

/// The store's original fisheye labels of `sequence` against the truth's,
/// leaving out frames whose rig pose is weak (single view) or interpolated.
LabelFigures compare_labels(const fs::path& db, const fs::path& session, const std::string& sequence) {
  storage::OpenOptions ro;
  ro.read_only = true;
  auto store = storage::Store::open(db, ro);
  LabelFigures f;
  const auto sessions = store.sessions();
  const auto seqs = store.sequences(sessions.at(0).id);
  const auto seq = std::find_if(seqs.begin(), seqs.end(), [&](const auto& s) { return s.row.name == sequence; });
  EXPECT_NE(seq, seqs.end());
  if (seq == seqs.end()) return f;
  const auto frames = store.frames(seq->id);
  for (const auto& cam : store.cameras(sessions.at(0).id)) {
    if (cam.row.kind != storage::CameraKind::kFisheye) continue;
    const nlohmann::json truth =
        read_json_file(session / "truth" / sequence / fmt::format("labels2d_{}.json", cam.row.name));
    for (const auto& tf : truth.at("frames")) {
      const int index = tf.at("frame").get<int>();
      for (const auto& row : store.labels_2d(frames.at(static_cast<size_t>(index)).id, cam.id)) {
        if (row.mirrored_from ||
            (row.flags & (storage::label_flags::kWeakRigPose | storage::label_flags::kInterpolatedRigPose)))
          continue;
        const auto& k = tf.at("keypoints").at(static_cast<int>(row.label));
        const int truth_vis = k.at(2).get<int>();
        ++f.total;
        f.agree += truth_vis == static_cast<int>(row.visibility);
        if (truth_vis > 0 && row.visibility != Visibility::kNotLabelled)
          f.errors_px.push_back(std::hypot(row.uv_px.x() - k.at(0).get<double>(), row.uv_px.y() - k.at(1).get<double>()));
      }
    }
  }
  std::sort(f.errors_px.begin(), f.errors_px.end());
  return f;
}

struct RegistrationError {
  double offset_ms = NAN, rotation_deg = NAN, translation_mm = NAN, sigma_offset_ms = NAN;
  nlohmann::json result;
};

/// register-mocap's JSON result of `sequence` against truth/mocap.json.
RegistrationError registration_error(const fs::path& json_file, const fs::path& session, const std::string& sequence) {
  RegistrationError e;
  const nlohmann::json all = read_json_file(json_file);
  for (const auto& [name, result] : all.at("sequences").items())  // "<session>/<sequence>"
    if (name.size() > sequence.size() && name.substr(name.size() - sequence.size() - 1) == "/" + sequence)
      e.result = result;
  EXPECT_FALSE(e.result.is_null()) << all.dump();
  const nlohmann::json truth = read_json_file(session / "truth/mocap.json").at("sequences").at(sequence);
  const Rigid3 estimated = rigid_from_json(e.result.at("world_from_mocap"), "estimate");
  const Rigid3 true_world = rigid_from_json(truth.at("world_from_mocap"), "truth");
  e.offset_ms = 1e3 * (e.result.at("offset_s").get<double>() - truth.at("mocap_offset_s").get<double>());
  e.sigma_offset_ms = 1e3 * e.result.at("sigma_offset_s").get<double>();
  e.rotation_deg = rotation_distance_rad(estimated, true_world) * 180.0 / kPi;
  e.translation_mm = 1e3 * (estimated.translation - true_world.translation).norm();
  return e;
}

fs::path work_dir(const std::string& name) {
  const fs::path dir = fs::path(EGOCAP_TEST_TMP) / fmt::format("{}_{}", name, ::getpid());
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

TEST(RegisterMocapE2E, NoiseFreeMocapInAMovedWorldGivesTheStudiosLabels) {
  const fs::path session = test::fixture_session("mocapreg-checkerboard-s3");
  const fs::path dir = work_dir("register_mocap_moved");
  const std::string db = (dir / "labels.db").string();
  auto r = test::run_egocap(fmt::format("ingest '{}' --db '{}'", session.string(), db));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = test::run_egocap(fmt::format("track-rig --db '{}'", db));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // The reference: the same store with the truth's offset and world stored as
  // its registration, so that the labels differ by the registration alone.
  const std::string reference = (dir / "reference.db").string();
  fs::copy_file(db, reference);
  {
    auto store = storage::Store::open(reference);
    const nlohmann::json truth = read_json_file(session / "truth/mocap.json").at("sequences").at("walk");
    storage::MocapRegistrationRow row;
    row.sequence = store.sequences(store.sessions().at(0).id).at(0).id;
    row.offset_s = truth.at("mocap_offset_s").get<double>();
    row.world_from_mocap = rigid_from_json(truth.at("world_from_mocap"), "truth");
    row.samples_used = 1;
    row.mocap_source = truth.at("file").get<std::string>();
    row.result = nlohmann::json::object();
    row.settings = {{"units", "mm"}};
    store.upsert_mocap_registration(row);
  }
  r = test::run_egocap(fmt::format("register-mocap --db '{}' --mapping captury --units mm --json '{}'", db,
                          (dir / "registration.json").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const RegistrationError e = registration_error(dir / "registration.json", session, "walk");
  std::cout << fmt::format("[ figures  ] moved world, noise-free mocap: offset error {:+.3f} ms (sigma {:.3f}), "
                           "rotation {:.4f} deg, translation {:.3f} mm; {}\n",
                           e.offset_ms, e.sigma_offset_ms, e.rotation_deg, e.translation_mm, e.result.dump());
  // 40 frames (1.3 s) of 640x512 rig poses (median 0.7 mm / 0.10°, p95 2.2 mm /
  // 0.19°) fix the offset well and the world less so. Measured: offset +0.07 ms
  // (sigma 0.22), rotation 0.28° (sigma 0.21°), translation 7.7 mm (sigma 3.4);
  // bounds: the blind chain's 2 ms for the offset, 3 sigma and 0.5° / 15 mm for
  // the world. (The 1 mm / 0.05° of the blind chain need a longer take at the
  // studio's resolution: scripts/measure_registration.sh.)
  EXPECT_LT(std::abs(e.offset_ms), 2.0);
  const double sigma_rotation_deg = e.result.at("sigma_rotation_rad").get<double>() * 180.0 / kPi;
  const double sigma_translation_mm = 1e3 * e.result.at("sigma_translation_m").get<double>();
  EXPECT_LT(e.rotation_deg, std::min(3.0 * sigma_rotation_deg, 0.5));
  EXPECT_LT(e.translation_mm, std::min(3.0 * sigma_translation_mm, 15.0));

  // annotate takes the stored registration (and refuses to be told otherwise).
  r = test::run_egocap(fmt::format("annotate --db '{}' --mapping captury --units mm --mocap-offset 0.42", db));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("a mocap registration is stored"), std::string::npos) << r.output;
  r = test::run_egocap(fmt::format("annotate --db '{}' --mapping captury --units cm", db));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--units 'mm'"), std::string::npos) << r.output;
  // Frame 15 is seen by one static view whose planar pose has two fits; track-rig
  // once stored the wrong one (0.75 m off), and annotate's head-near-rig check
  // refused the sequence for it. It now takes the one the motion agrees with.
  r = test::run_egocap(fmt::format("annotate --db '{}' --mapping captury --units mm --mocap-registration require", db));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(r.output.find("left unlabelled"), std::string::npos) << r.output;
  r = test::run_egocap(
      fmt::format("annotate --db '{}' --mapping captury --units mm --mocap-registration require", reference));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const LabelFigures f = compare_labels(db, session, "walk"), known = compare_labels(reference, session, "walk");
  std::cout << fmt::format("[ figures  ] labels vs truth: {} in both, mean {:.3f} px, p99 {:.3f} px, visibility "
                           "agreement {:.2f} %; with the true offset and world: mean {:.3f} px, p99 {:.3f} px, "
                           "visibility {:.2f} %\n",
                           f.errors_px.size(), f.mean(), f.p99(), 100 * f.agreement(), known.mean(), known.p99(),
                           100 * known.agreement());
  EXPECT_GT(f.errors_px.size(), 1000u);
  // Measured: 1.49 px mean, p99 3.91 px, against 0.33 and 1.01 with the truth's
  // placement (the 7.7 mm / 0.28° of world error above, 2.2 and 1.3 sigma; with
  // frame 15 still 0.75 m off and left to the Huber loss it had been 5.3 mm and
  // 1.02 px); bounds +1.6 px and +3 px. Visibility agreement 99.31 % against
  // 99.38 % (girth fits 1.051 / 1.053 to the silhouette keyer's band scaled
  // with the image, augment::silhouette_key_options; with the compositing
  // keyer's 6 px band 1.072 / 1.073 and 98.61 / 98.75 %).
  EXPECT_LT(f.mean(), known.mean() + 1.6);
  EXPECT_LT(f.p99(), known.p99() + 3.0);
  EXPECT_GT(f.agreement(), known.agreement() - 0.01);
}

TEST(RegisterMocapE2E, CapturyLikeNoiseIsRegisteredWithinItsUncertainty) {
  // The default mocap (15 mm per axis per joint, 50 Hz) in the studio's own
  // world read through Y-up axes, 0.137 s ahead: annotate's labels with the
  // registered offset must match those placed by the true offset.
  const fs::path session = test::fixture_session("kill-checkerboard-s1");
  const fs::path dir = work_dir("register_mocap_noisy");
  const std::string db = (dir / "labels.db").string(), reference = (dir / "reference.db").string();
  auto r = test::run_egocap(fmt::format("ingest '{}' --db '{}'", session.string(), db));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = test::run_egocap(fmt::format("track-rig --db '{}'", db));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  fs::copy_file(db, reference);
  // Bad input first: an offset range where the mocap does not overlap the
  // video, and annotate required to use a registration there is none of.
  r = test::run_egocap(fmt::format("register-mocap --db '{}' --units mm --offset-range 30,40", db));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("does not overlap the video"), std::string::npos) << r.output;
  r = test::run_egocap(fmt::format("annotate --db '{}' --units mm --mocap-registration require", db));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("no mocap registration is stored"), std::string::npos) << r.output;

  // The world estimated too: 62 noisy mocap samples leave it loose, and the
  // registration says so (its sigmas cover its errors).
  r = test::run_egocap(fmt::format("register-mocap --db '{}' --mapping captury --units mm --json '{}'", db,
                          (dir / "world.json").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const RegistrationError w = registration_error(dir / "world.json", session, "walk");
  std::cout << fmt::format("[ figures  ] Captury-like noise, world estimated: offset error {:+.3f} ms (sigma {:.3f}), "
                           "rotation {:.4f} deg (sigma {:.4f}), translation {:.3f} mm (sigma {:.3f})\n",
                           w.offset_ms, w.sigma_offset_ms, w.rotation_deg,
                           w.result.at("sigma_rotation_rad").get<double>() * 180.0 / kPi, w.translation_mm,
                           1e3 * w.result.at("sigma_translation_m").get<double>());
  EXPECT_LT(std::abs(w.offset_ms), 4.0 * w.sigma_offset_ms);
  EXPECT_LT(w.rotation_deg, 4.0 * w.result.at("sigma_rotation_rad").get<double>() * 180.0 / kPi);
  EXPECT_LT(w.translation_mm, 4.0 * 1e3 * w.result.at("sigma_translation_m").get<double>());

  // The studio's world through the mocap's axes (Captury calibrates with the
  // studio's cameras): only the offset and the head point are estimated.
  r = test::run_egocap(fmt::format("register-mocap --db '{}' --mapping captury --units mm --axes zxy --json '{}'", db,
                          (dir / "registration.json").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const RegistrationError e = registration_error(dir / "registration.json", session, "walk");
  std::cout << fmt::format("[ figures  ] Captury-like noise, world given: offset error {:+.3f} ms (sigma {:.3f}); {}\n",
                           e.offset_ms, e.sigma_offset_ms, e.result.dump());
  // Measured: -4.4 ms at sigma 6.0 ms (62 samples of 15 mm noise); bounds 3
  // sigma and 15 ms.
  EXPECT_LT(std::abs(e.offset_ms), std::min(3.0 * e.sigma_offset_ms, 15.0));
  EXPECT_LT(e.rotation_deg, 1e-9);
  EXPECT_LT(e.translation_mm, 1e-9);

  r = test::run_egocap(fmt::format("annotate --db '{}' --mapping captury --units mm", db));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const double offset =
      read_json_file(session / "truth/mocap.json").at("sequences").at("walk").at("mocap_offset_s").get<double>();
  r = test::run_egocap(fmt::format("annotate --db '{}' --mapping captury --units mm --axes zxy --mocap-offset {:.9f}", reference,
                          offset));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const LabelFigures ours = compare_labels(db, session, "walk"), known = compare_labels(reference, session, "walk");
  std::cout << fmt::format("[ figures  ] labels vs truth, registered: mean {:.3f} px, p99 {:.3f} px, visibility {:.2f} "
                           "%; with the true offset and axes: mean {:.3f} px, p99 {:.3f} px, visibility {:.2f} %\n",
                           ours.mean(), ours.p99(), 100 * ours.agreement(), known.mean(), known.p99(),
                           100 * known.agreement());
  // Measured: 4.34 against 4.21 px mean (the mocap's noise is most of both).
  EXPECT_LT(ours.mean(), known.mean() + 0.5);
  EXPECT_GT(ours.agreement(), known.agreement() - 0.01);
}

}  // namespace
}  // namespace egocap
