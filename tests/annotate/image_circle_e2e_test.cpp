// Issue 15, item 11, end to end: no label with visibility > 0 lies on a pixel
// its lens does not light (outside the lens's image circle).
//
// Synth: fixture lens-aprilgrid-s1 (tests/CMakeLists.txt: aprilgrid, seed 1,
// one capture frame and 16 fisheye calibration frames, 1280x1024). Two manifests:
//   - as synth writes it (its lens files carry their valid field of view);
//     ingest measures each lens's image circle in its frames;
//   - as a studio's would be after `egocap calibrate fisheye` on the
//     calibration sequences: the calibrated files, whose valid field of view is
//     the observed corners plus a margin (wider than the lit region: the
//     field report's 104° and 100.5° against the lens's 102.6°), and which
//     now carry the image circle the calibration images showed.
// Each: ingest, track-rig, annotate (the true label points as CSV mocap, no
// occlusion: every labelled point inside the image is visible). Every label
// with visibility > 0 is looked up in its frame: the pixel must be lit (the
// brightest channel above 12 within 1 px). The same stores with the image
// circles taken out of the camera rows (the model as stored before the fix)
// give the "before" figures: how many labels were visible on the black border.
//
// Real lens: a session whose fisheye calibration is a real OCamCalib file
// (tests/core/data/ocam_vivekmudgal_640x480.txt, whose polynomials are valid
// out to the image's corners, 87.4° at the half-diagonal) and whose frames
// show the image circle that lens's own published calibration photos show
// (measured with core's measure_image_circle on the 12 cal*.jpg photos of
// vivekmudgal/fisheye-localization, data/12may16/, commit 54c7dd12; the photos
// carry no licence and are not copied: the frames here are drawn with that
// circle). Ingest measures the circle, annotate's label projection
// (project_labels) decides visibility with the stored model; labels all round
// the camera are checked against the drawn circle.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <array>
#include <map>
#include <vector>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <unistd.h>

#include "annotate/labels.h"
#include "core/camera_io.h"
#include "core/json_io.h"
#include "core/skeleton.h"
#include "storage/store.h"
#include "tests/capture/synth_util.h"
#include "tests/shell_command.h"
#include "tests/test_paths.h"

using namespace egocap;
namespace fs = std::filesystem;

namespace {

/// `root` linked into `dir` (nothing copied), with session.json's walk mocap
/// replaced by a CSV of the true label points and, when given, the fisheye
/// cameras' calibration files replaced.
fs::path variant_session(const fs::path& root, const fs::path& dir, const std::map<std::string, fs::path>& lenses,
                         const std::vector<std::array<Vec3, kNumLabels>>* points_per_frame = nullptr) {
  fs::remove_all(dir);
  fs::create_directories(dir);
  for (const auto& e : fs::directory_iterator(root))
    if (e.path().filename() != "session.json") fs::create_symlink(fs::absolute(e.path()), dir / e.path().filename());
  nlohmann::json manifest = read_json_file(root / "session.json");
  double rate = 30.0;
  for (auto& s : manifest.at("sequences"))
    if (s.at("name") == "walk") {
      s["mocap"] = {{"file", "truth_labels.csv"}, {"format", "csv"}};
      rate = s.at("frame_rate_hz").get<double>();
    }
  for (auto& c : manifest.at("fisheye_cameras"))
    if (lenses.count(c.at("name").get<std::string>())) c["calibration"] = lenses.at(c.at("name").get<std::string>()).string();
  write_json_file(dir / "session.json", manifest);
  const nlohmann::json l3 = read_json_file(root / "truth/walk/labels3d.json");
  std::ofstream csv(dir / "truth_labels.csv");
  csv << "time";
  for (const auto& n : kLabelNames) csv << fmt::format(",{0}_x,{0}_y,{0}_z", n);
  csv << "\n";
  // The CSV must cover the video: the clip's samples at the frame times, and one
  // more frame's worth (the last sample repeated) so a 1-frame clip has a span.
  for (int extra = 0; extra < 2; ++extra)
    for (const auto& fr : l3.at("frames")) {
      if (extra && fr.at("frame").get<int>() + 1 != static_cast<int>(l3.at("frames").size())) continue;
      const int frame = fr.at("frame").get<int>();
      csv << fmt::format("{:.9f}", (frame + extra) / rate);
      if (points_per_frame) {
        for (const Vec3& p : points_per_frame->at(static_cast<size_t>(frame)))
          csv << fmt::format(",{:.9f},{:.9f},{:.9f}", p.x(), p.y(), p.z());
      } else {
        for (const auto& p : fr.at("points_m"))
          csv << fmt::format(",{:.9f},{:.9f},{:.9f}", p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
      }
      csv << "\n";
    }
  nlohmann::json mapping = {{"format", "egocap-mocap-mapping"}, {"version", 1}, {"name", "truth-labels"},
                            {"labels", nlohmann::json::object()}};
  for (const auto& n : kLabelNames) mapping["labels"][std::string(n)] = {{"point", std::string(n)}};
  write_json_file(dir / "truth_mapping.json", mapping);
  return dir;
}

struct Count {
  int labelled = 0;         ///< original labels with visibility > 0
  int on_dark = 0;          ///< … on a pixel the lens does not light
  int outside_circle = 0;   ///< … outside the store's image circle (0 for a store without one)
  std::map<std::string, int> visibility_of;  ///< "<frame>/<camera>/<label>" -> visibility (originals)
};

/// The labels of `db` against their frames.
Count count_labels(const fs::path& db, const fs::path& session_root) {
  Count c;
  storage::Store store = storage::Store::open(db);
  std::map<std::string, std::optional<ImageCircle>> circles;
  for (const auto& cam : store.cameras(store.sessions().at(0).id))
    if (cam.row.kind == storage::CameraKind::kFisheye) {
      const auto model = camera_model_from_json(cam.row.model, cam.row.name);
      circles[cam.row.name] = std::get<OCamCamera>(model).image_circle;
    }
  std::map<std::string, cv::Mat> images;
  storage::Label2dQuery q;
  q.include_mirrored = false;
  auto reader = store.read_labels_2d(q);
  for (storage::Label2dRecord r; reader.next(r);) {
    c.visibility_of[fmt::format("{}/{}/{}", r.frame_index, r.camera_name, static_cast<int>(r.label))] =
        static_cast<int>(r.visibility);
    if (r.visibility == Visibility::kNotLabelled) continue;
    ++c.labelled;
    if (!images.count(r.image_path)) images[r.image_path] = cv::imread((session_root / r.image_path).string());
    const cv::Mat& im = images[r.image_path];
    bool lit = false;
    const int u = static_cast<int>(std::lround(r.uv_px.x())), v = static_cast<int>(std::lround(r.uv_px.y()));
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const int x = std::clamp(u + dx, 0, im.cols - 1), y = std::clamp(v + dy, 0, im.rows - 1);
        const cv::Vec3b p = im.at<cv::Vec3b>(y, x);
        lit = lit || std::max({p[0], p[1], p[2]}) > 12;
      }
    if (!lit) ++c.on_dark;
    const auto& circle = circles[r.camera_name];
    if (circle && !circle->contains(r.uv_px)) ++c.outside_circle;
  }
  return c;
}

/// A copy of `db` whose fisheye camera rows have no image circle, re-annotated.
fs::path without_circles(const fs::path& db, const fs::path& copy) {
  fs::remove(copy);
  fs::copy_file(db, copy);
  storage::Store store = storage::Store::open(copy);
  for (const auto& cam : store.cameras(store.sessions().at(0).id)) {
    storage::CameraRow row = cam.row;
    if (row.kind != storage::CameraKind::kFisheye) continue;
    row.model.erase("image_circle");
    store.upsert_camera(row);
  }
  return copy;
}

struct LensFigures {
  Count after, before;
  int changed = 0;  ///< labels visible before, not labelled after
  int other_changes = 0;
};

// `extra` goes on annotate's command line.
LensFigures annotate_variant(const fs::path& session, const fs::path& work, const std::string& name, const fs::path& log,
                         const std::string& extra = "") {
  LensFigures f;
  const fs::path db = work / (name + ".db"), db_before = work / (name + "_no_circle.db");
  EXPECT_EQ(test::run_egocap_logged(fmt::format("ingest '{}' --db '{}'", session.string(), db.string()), log), 0) << test::read_text(log);
  EXPECT_EQ(test::run_egocap_logged(fmt::format("track-rig --db '{}' --sequence walk", db.string()), log), 0) << test::read_text(log);
  without_circles(db, db_before);
  for (const fs::path& d : {db, db_before})
    EXPECT_EQ(test::run_egocap_logged(fmt::format("annotate --db '{}' --mapping '{}' --units m --axes xyz --mocap-offset 0 --no-occlusion{}",
                                  d.string(), (session / "truth_mapping.json").string(), extra),
                      log),
              0)
        << test::read_text(log);
  f.after = count_labels(db, session);
  f.before = count_labels(db_before, session);
  for (const auto& [key, v] : f.before.visibility_of) {
    const int a = f.after.visibility_of.count(key) ? f.after.visibility_of.at(key) : -1;
    if (v > 0 && a == 0) ++f.changed;
    else if (a != v) ++f.other_changes;
  }
  std::printf("%s: %d labels visible (before: %d); on unlit pixels %d (before: %d); outside the stored circle %d; %d "
              "labels changed to not labelled, %d other changes\n",
              name.c_str(), f.after.labelled, f.before.labelled, f.after.on_dark, f.before.on_dark,
              f.after.outside_circle, f.changed, f.other_changes);
  return f;
}

TEST(ImageCircleE2e, NoVisibleLabelOnTheBlackBorderOfSynthLenses) {
  const fs::path root = test::fixture_session("lens-aprilgrid-s1");
  ASSERT_TRUE(fs::exists(root / "session.json"));
  const fs::path work = fs::path(EGOCAP_TEST_TMP) / fmt::format("annotate_image_circle_{}", ::getpid());
  fs::remove_all(work);
  fs::create_directories(work);
  const fs::path log = work / "cli.log";

  // The session as synth writes it.
  const LensFigures synth = annotate_variant(variant_session(root, work / "synth", {}), work, "synth_lens_files", log);
  EXPECT_GT(synth.after.labelled, 10);
  EXPECT_EQ(synth.after.on_dark, 0);
  EXPECT_EQ(synth.after.outside_circle, 0);
  EXPECT_EQ(synth.other_changes, 0);

  // Calibrated lens files, as a studio has them.
  std::map<std::string, fs::path> lenses;
  for (const std::string cam : {"fisheye_left", "fisheye_right"}) {
    const fs::path out = work / (cam + ".txt"), report = work / (cam + "_report.json");
    ASSERT_EQ(test::run_egocap_logged(fmt::format("calibrate fisheye --images '{}' --board '{}' --out '{}' --report '{}'",
                                  (root / "sequences/fisheye_calibration/fisheye" / cam).string(),
                                  (root / "boards/calib_board.json").string(), out.string(), report.string()),
                      log),
              0)
        << test::read_text(log);
    // calibrate fisheye wrote the circle it saw, in the file and in the report.
    const OCamCamera calibrated = load_ocam_txt(out);
    ASSERT_TRUE(calibrated.image_circle) << cam;
    const nlohmann::json rep = read_json_file(report);
    ASSERT_TRUE(rep.contains("image_circle"));
    EXPECT_NEAR(rep["image_circle"]["radius_px"].get<double>(), calibrated.image_circle->radius_px, 1e-9);
    // The true lens: lit up to its valid field of view, whose rim the circle is
    // (the affine terms, < 6e-4, make it an ellipse to within 0.4 px).
    const OCamCamera truth = load_ocam_txt(root / "calibration/fisheye" / (cam + ".txt"));
    EXPECT_NEAR(calibrated.image_circle->radius_px, truth.max_rho_px(), 1.5) << cam;
    EXPECT_NEAR(calibrated.image_circle->centre_px.x(), truth.yc, 1.5) << cam;
    EXPECT_NEAR(calibrated.image_circle->centre_px.y(), truth.xc, 1.5) << cam;
    std::printf("%s: calibrated valid to %.2f deg, true lens lit to %.2f deg; circle r %.2f px (true rim %.2f px)\n",
                cam.c_str(), rad_to_deg(calibrated.max_angle_rad), rad_to_deg(truth.max_angle_rad),
                calibrated.image_circle->radius_px, truth.max_rho_px());
    lenses[cam] = out;
  }
  const LensFigures calibrated = annotate_variant(variant_session(root, work / "calibrated", lenses), work,
                                              "calibrated_lens_files", log);
  EXPECT_GT(calibrated.after.labelled, 10);
  EXPECT_EQ(calibrated.after.on_dark, 0);
  EXPECT_EQ(calibrated.after.outside_circle, 0);
  EXPECT_EQ(calibrated.other_changes, 0);
  EXPECT_EQ(calibrated.changed, calibrated.before.on_dark);

  // The body's labels stay well inside these lenses; a head just outside the
  // lens (the field report's case) is a point near the rim. Points around the
  // rim of fisheye_left: 99° to 107.5° from its axis in 0.5° steps (the true
  // lens is lit to 102.6°, the calibrated file is valid to ~105°), at 1.5 m,
  // sideways (±40° about the image's horizontal, where the circle is inside
  // the image), placed with the true rig pose and rig_from_camera (truth/:
  // read by this test only; annotate uses its tracked pose and the calibrated
  // lens, so a pixel is checked against the frame, not an angle).
  const nlohmann::json rig = read_json_file(root / "truth/rig.json");
  Rigid3 rig_from_left;
  for (const auto& c : rig.at("cameras"))
    if (c.at("name") == "fisheye_left") rig_from_left = rigid_from_json(c.at("rig_from_camera"), "truth rig");
  const nlohmann::json poses = read_json_file(root / "truth/walk/rig_poses.json");
  std::vector<std::array<Vec3, kNumLabels>> rim_points;
  for (const auto& fr : poses.at("frames")) {
    const Rigid3 world_from_left = rigid_from_json(fr.at("world_from_rig"), "truth pose") * rig_from_left;
    std::array<Vec3, kNumLabels> pts;
    for (int l = 0; l < kNumLabels; ++l) {
      const double alpha = deg_to_rad(99.0 + 0.5 * l);
      const double phi = deg_to_rad((l % 2 ? 180.0 : 0.0) + (l % 5 - 2) * 20.0);
      pts[static_cast<size_t>(l)] =
          world_from_left * (1.5 * Vec3(std::sin(alpha) * std::cos(phi), std::sin(alpha) * std::sin(phi), std::cos(alpha)));
    }
    rim_points.push_back(pts);
  }
  const LensFigures rim = annotate_variant(variant_session(root, work / "rim", lenses, &rim_points), work,
                                       "calibrated_lens_files_rim_points", log,
                                       // The rim points are no body: their "head" lies near the lens rim,
                                       // 1.6 m from the rig, so annotate's head-to-rig check is off here.
                                       " --max-head-to-rig 0");
  EXPECT_GT(rim.before.on_dark, 0);  // before: visible on the black border
  EXPECT_EQ(rim.after.on_dark, 0);
  EXPECT_EQ(rim.after.outside_circle, 0);
  EXPECT_GT(rim.after.labelled, 0);  // the points inside the lit circle stay visible
  EXPECT_EQ(rim.other_changes, 0);
  // What changed is exactly what lay on the black border.
  EXPECT_EQ(rim.changed, rim.before.on_dark);
}

// The image circle of the real lens's photos (see top), measured with
// core's measure_image_circle on the union of the 12 photos (651 rim points,
// RMS 0.95 px; the rim 66.4..71.0° from the axis by the lens file).
constexpr double kRealCircleU = 332.99, kRealCircleV = 256.93, kRealCircleR = 342.53;

/// A frame of a lens lighting `circle`: a textured scene inside, sensor noise
/// in the black outside.
cv::Mat drawn_frame(cv::Size size, const ImageCircle& circle, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, 2.0);
  cv::Mat out(size, CV_8UC3);
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x) {
      cv::Vec3b& px = out.at<cv::Vec3b>(y, x);
      if (!circle.contains(Vec2(x, y))) {
        const int v = std::clamp(static_cast<int>(std::lround(std::abs(noise(rng)))), 0, 255);
        px = cv::Vec3b(v, v, v);
        continue;
      }
      const double shade = 60 + 50 * std::sin(0.05 * x + 0.3 * seed) * std::cos(0.04 * y);
      for (int c = 0; c < 3; ++c) px[c] = cv::saturate_cast<uchar>(shade + 30 * c + noise(rng));
    }
  return out;
}

TEST(ImageCircleE2e, RealLensFileSessionLabelsStopAtTheLensCircle) {
  const fs::path work = fs::path(EGOCAP_TEST_TMP) / fmt::format("annotate_image_circle_real_{}", ::getpid());
  const fs::path root = work / "session";
  fs::remove_all(work);
  fs::create_directories(root / "calibration/fisheye");
  const fs::path lens_file = fs::path(EGOCAP_SOURCE_DIR) / "tests/core/data/ocam_vivekmudgal_640x480.txt";
  fs::copy_file(lens_file, root / "calibration/fisheye/fisheye_left.txt");
  fs::copy_file(lens_file, root / "calibration/fisheye/fisheye_right.txt");
  write_json_file(root / "rig_board.json", {{"type", "checkerboard"}, {"inner_cols", 9}, {"inner_rows", 6},
                                            {"square_size_m", 0.025}});
  const ImageCircle truth{Vec2(kRealCircleU, kRealCircleV), kRealCircleR};
  const int frames = 4;
  for (const std::string cam : {"fisheye_left", "fisheye_right"}) {
    fs::create_directories(root / "sequences/walk" / cam);
    for (int i = 0; i < frames; ++i) {
      // fisheye_right: a lens that covers the sensor (no black border) and
      // that the manifest states as a 150° lens.
      const ImageCircle c = cam == "fisheye_left" ? truth : ImageCircle{Vec2(320, 240), 1000};
      cv::imwrite((root / "sequences/walk" / cam / fmt::format("{:06d}.png", i)).string(),
                  drawn_frame({640, 480}, c, static_cast<uint32_t>(i + 1)));
    }
  }
  const nlohmann::json manifest = {
      {"format", "egocap-session"},
      {"version", 1},
      {"name", "real-lens"},
      {"subjects", {{{"id", "s01"}, {"split", "train"}}}},
      {"board", "rig_board.json"},
      {"static_cameras", nlohmann::json::array()},
      {"fisheye_cameras",
       {{{"name", "fisheye_left"}, {"calibration", "calibration/fisheye/fisheye_left.txt"}},
        {{"name", "fisheye_right"}, {"calibration", "calibration/fisheye/fisheye_right.txt"}, {"field_of_view_deg", 150}}}},
      {"sequences",
       {{{"name", "walk"},
         {"subject", "s01"},
         {"kind", "capture"},
         {"num_frames", frames},
         {"frame_rate_hz", 30},
         {"fisheye_views",
          {{"fisheye_left", {{"images", "sequences/walk/fisheye_left/%06d.png"}}},
           {"fisheye_right", {{"images", "sequences/walk/fisheye_right/%06d.png"}}}}}}}}};
  write_json_file(root / "session.json", manifest);
  const fs::path db = work / "labels.db", log = work / "cli.log";
  ASSERT_EQ(test::run_egocap_logged(fmt::format("ingest '{}' --db '{}'", root.string(), db.string()), log), 0) << test::read_text(log);

  storage::Store store = storage::Store::open(db);
  std::map<std::string, OCamCamera> stored;
  for (const auto& cam : store.cameras(store.sessions().at(0).id))
    stored[cam.row.name] = std::get<OCamCamera>(camera_model_from_json(cam.row.model, cam.row.name));
  ASSERT_EQ(stored.size(), 2u);
  const OCamCamera& left = stored.at("fisheye_left");
  const OCamCamera& right = stored.at("fisheye_right");
  // The measured circle: the drawn one, to the rim points' quantisation (its
  // rim is only seen in the four corners: measured within 0.2 px).
  ASSERT_TRUE(left.image_circle);
  EXPECT_NEAR(left.image_circle->centre_px.x(), truth.centre_px.x(), 0.3);
  EXPECT_NEAR(left.image_circle->centre_px.y(), truth.centre_px.y(), 0.3);
  EXPECT_NEAR(left.image_circle->radius_px, truth.radius_px, 0.3);
  EXPECT_NEAR(rad_to_deg(left.max_angle_rad), 87.44, 0.01);  // the file's own range
  // The manifest's 150° lens: 75° from the axis; no black border, no circle.
  EXPECT_FALSE(right.image_circle);
  EXPECT_NEAR(rad_to_deg(right.max_angle_rad), 75.0, 1e-9);

  // Labels all round the camera, through annotate's projection and visibility.
  annotate::RigCamera with_circle{"fisheye_left", left, Rigid3::identity()};
  OCamCamera no_circle_model = left;
  no_circle_model.image_circle.reset();
  annotate::RigCamera without_circle{"fisheye_left", no_circle_model, Rigid3::identity()};
  const cv::Mat frame0 = cv::imread((root / "sequences/walk/fisheye_left/000000.png").string());
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  int visible = 0, visible_before = 0, outside_before = 0, outside = 0, on_dark = 0, changed = 0;
  for (int trial = 0; trial < 400; ++trial) {
    annotate::Labels3d pts;
    for (auto& p : pts) p = Vec3(u(rng), u(rng), u(rng) + 0.3);
    const annotate::Labels2d after = annotate::project_labels(pts, Rigid3::identity(), with_circle, nullptr);
    const annotate::Labels2d before = annotate::project_labels(pts, Rigid3::identity(), without_circle, nullptr);
    for (int l = 0; l < kNumLabels; ++l) {
      if (before[l].visibility != Visibility::kNotLabelled) {
        ++visible_before;
        outside_before += truth.contains(before[l].uv_px) ? 0 : 1;
        changed += after[l].visibility == Visibility::kNotLabelled ? 1 : 0;
      }
      if (after[l].visibility == Visibility::kNotLabelled) continue;
      ++visible;
      // Against the drawn circle (the measured one is within 0.3 px of it).
      outside += (after[l].uv_px - truth.centre_px).norm() > truth.radius_px + 0.3 ? 1 : 0;
      const cv::Vec3b px = frame0.at<cv::Vec3b>(static_cast<int>(std::lround(after[l].uv_px.y())),
                                                static_cast<int>(std::lround(after[l].uv_px.x())));
      on_dark += std::max({px[0], px[1], px[2]}) > 12 ? 0 : 1;
    }
  }
  std::printf("real lens: %d labels visible (before: %d, of which %d outside the lens circle); %d changed to not "
              "labelled; outside now %d, on unlit pixels %d\n",
              visible, visible_before, outside_before, changed, outside, on_dark);
  EXPECT_GT(outside_before, 50);  // before: labels in the black corners were visible
  EXPECT_EQ(outside, 0);
  EXPECT_LE(on_dark, 2);  // a label within 0.3 px of the rim may round onto an unlit pixel
  EXPECT_GT(visible, 3000);
}

}  // namespace
