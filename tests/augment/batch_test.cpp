// End to end through the store: labelled fisheye images in, sample images and
// rows out; resume after interruption; bit-identical re-rendering from a row.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

#include <unistd.h>

#include "augment/batch.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/json_io.h"
#include "core/progress.h"
#include "storage/coco_export.h"
#include "testing/green_screen_frame.h"
#include "tests/test_paths.h"

namespace egocap::augment {
namespace {

namespace fs = std::filesystem;
using storage::CameraId;
using storage::FrameId;

struct Fixture {
  fs::path dir, db, root;
  std::vector<FrameId> frames;
  CameraId left, right;
  Keypoints truth_left{};  // the labels of every frame's left image (same pose: enough here)
};

// `right_own`: also the right camera's own records (labels in its image), as
// annotate writes them: per frame left own, left from right, right own.
Fixture make_store(const std::string& name, int n_frames, bool right_own = false) {
  Fixture fx;
  fx.dir = fs::path(EGOCAP_TEST_TMP) / fmt::format("augment_{}_{}", name, ::getpid());
  fs::remove_all(fx.dir);
  fx.root = fx.dir / "session";
  fs::create_directories(fx.root / "walk" / "fisheye_left");
  fs::create_directories(fx.root / "walk" / "fisheye_right");
  fx.db = fx.dir / "store.sqlite";
  storage::Store store = storage::Store::open(fx.db);
  const auto session = store.upsert_session({"synthA", fx.root.string(), nlohmann::json::object()});
  const auto subject = store.upsert_subject({session, "s01", storage::Split::kTrain});
  const nlohmann::json model = {{"width", 640}, {"height", 512}};  // what export coco reads of the model
  fx.left = store.upsert_camera({session, "fisheye_left", storage::CameraKind::kFisheye, model, std::nullopt, Rigid3()});
  fx.right = store.upsert_camera({session, "fisheye_right", storage::CameraKind::kFisheye, model, std::nullopt, Rigid3()});
  storage::SequenceRow seq{session, subject, "walk", storage::SequenceKind::kCapture, 30.0, n_frames};
  const auto seq_id = store.upsert_sequence(seq);
  std::vector<storage::FrameRow> frows;
  for (int i = 0; i < n_frames; ++i) frows.push_back({seq_id, i, i / 30.0});
  fx.frames = store.upsert_frames(frows);
  std::vector<storage::FrameImageRow> images;
  std::vector<storage::Label2dRow> labels;
  for (int l = 0; l < kNumLabels; ++l)
    fx.truth_left[l] = {150.0 + 20 * l, 60.0 + 22 * l, l % 5 == 0 ? Visibility::kOccluded : Visibility::kVisible};
  for (int i = 0; i < n_frames; ++i) {
    for (int c = 0; c < 2; ++c) {
      const std::string cam = c ? "fisheye_right" : "fisheye_left";
      const std::string rel = fmt::format("walk/{}/{:06d}.png", cam, i);
      write_image(fx.root / rel, testing::render_synthetic_frame({640, 512}, 10 + i * 2 + c, 12, 8.0 * i - 10 * c, 2).image);
      images.push_back({fx.frames[i], c ? fx.right : fx.left, rel, storage::ImageStatus::kOk});
    }
    for (int l = 0; l < kNumLabels; ++l) {
      const Keypoint& k = fx.truth_left[l];
      labels.push_back({fx.frames[i], fx.left, std::nullopt, static_cast<Label>(l), Vec2(k.x_px, k.y_px), k.visibility, 0});
      // the right camera's image mirrored into a left view (annotate's derived rows)
      labels.push_back({fx.frames[i], fx.left, fx.right, static_cast<Label>(l), Vec2(639.0 - k.x_px, k.y_px),
                        k.visibility, storage::label_flags::kMirrored});
      if (right_own)
        labels.push_back({fx.frames[i], fx.right, std::nullopt, static_cast<Label>(l), Vec2(k.x_px, k.y_px),
                          k.visibility, 0});
    }
  }
  store.upsert_frame_images(images);
  store.upsert_labels_2d(labels);
  return fx;
}

BatchOptions options_for(const Fixture& fx) {
  BatchOptions o;
  o.db = fx.db;
  o.out_dir = fx.dir / "out";
  o.per_frame = 2;
  o.seed = 77;
  o.threads = 2;
  o.chunk_images = 2;
  o.procedural_per_kind = 1;
  o.quiet = true;
  return o;
}

TEST(Batch, RendersResumesAndRerendersBitForBit) {
  Progress::set_enabled(false);
  const Fixture fx = make_store("batch", 3);  // 3 frames × (own + mirrored) = 6 images
  BatchOptions o = options_for(fx);
  o.max_images = 3;  // "interrupted" after 3 images (the second chunk is cut short)
  const BatchSummary first = run_batch(o);
  EXPECT_EQ(first.images_total, 6);
  EXPECT_EQ(first.images_rendered, 3);
  EXPECT_FALSE(first.finished);
  std::printf("first run: %s\n", first.brief().c_str());

  o.max_images = -1;
  const BatchSummary second = run_batch(o);
  EXPECT_TRUE(second.resumed);
  EXPECT_EQ(second.images_before, 3);
  EXPECT_EQ(second.images_rendered, 3);
  EXPECT_TRUE(second.finished);
  const BatchSummary third = run_batch(o);  // done: nothing to do
  EXPECT_EQ(third.images_rendered, 0);
  EXPECT_TRUE(third.finished);

  storage::Store store = storage::Store::open(fx.db);
  const auto job = store.find_job(fmt::format("augment seed=77 out={}", fs::absolute(o.out_dir).string()));
  ASSERT_TRUE(job);
  const auto samples = store.samples(*job);
  ASSERT_EQ(samples.size(), 12u);  // 6 images × 2, no duplicates after the resume
  std::set<std::string> paths;
  for (const auto& s : samples) {
    paths.insert(s.row.image_path);
    EXPECT_TRUE(fs::is_regular_file(o.out_dir / s.row.image_path)) << s.row.image_path;
    EXPECT_EQ(s.row.width_px, 640);
    EXPECT_EQ(s.row.height_px, 512);
    // labels against the transformed truth
    const SampleDocument doc = SampleDocument::from_json(s.row.params, "row");
    Keypoints src = fx.truth_left;
    if (doc.source.flip)
      for (auto& k : src) k.x_px = 639.0 - k.x_px;  // the mirrored rows' labels (already left-looking)
    const Keypoints want = transform_keypoints(src, jitter_transform({640, 512}, doc.params.geometry),
                                               doc.params.geometry.mirror, {640, 512});
    ASSERT_EQ(s.row.labels.size(), static_cast<size_t>(kNumLabels));
    for (const auto& l : s.row.labels) {
      const Keypoint& w = want[static_cast<int>(l.label)];
      EXPECT_EQ(l.visibility, w.visibility);
      if (w.visibility != Visibility::kNotLabelled) {
        EXPECT_NEAR(l.uv_px.x(), w.x_px, 1e-9);
        EXPECT_NEAR(l.uv_px.y(), w.y_px, 1e-9);
      }
    }
  }
  EXPECT_EQ(paths.size(), 12u);

  // Re-render a mirrored-source sample and an own-image sample: same pixels.
  for (const auto& s : {samples.front(), samples.back()}) {
    const fs::path again = fx.dir / fmt::format("rerender_{}.png", s.id.value);
    rerender_sample(fx.db, s.id, again);
    const cv::Mat a = read_image(o.out_dir / s.row.image_path), b = read_image(again);
    ASSERT_EQ(a.size(), b.size());
    EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0) << "sample " << s.id.value;
  }
  // ... and through the command line, when the binary is built.
  if (fs::exists(EGOCAP_CLI)) {
    const auto& s = samples[5];
    const fs::path again = fx.dir / "cli_rerender.png";
    const std::string cmd = fmt::format("'{}' -q augment --rerender {} --db '{}' --out '{}'", EGOCAP_CLI, s.id.value,
                                        fx.db.string(), again.string());
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
    EXPECT_EQ(cv::norm(read_image(o.out_dir / s.row.image_path), read_image(again), cv::NORM_INF), 0.0);

    // COCO export of the samples: `egocap export coco --augmented`, valid
    // against the COCO schema (python3-jsonschema), keypoints = the source
    // labels moved through scale and mirror (with the left/right swap).
    const fs::path coco = fx.dir / "coco";
    const std::string exp = fmt::format("'{}' -q export coco --db '{}' --out '{}' --augmented", EGOCAP_CLI,
                                        fx.db.string(), coco.string());
    ASSERT_EQ(std::system(exp.c_str()), 0) << exp;
    const std::string check = fmt::format(
        "/usr/bin/python3 -c \"import json,jsonschema,sys; s=json.load(open('{}')); "
        "[jsonschema.validate(json.load(open(f)), s) for f in sys.argv[1:]]\" '{}' '{}'",
        (fs::path(EGOCAP_SCHEMA_DIR) / "coco-keypoints.schema.json").string(),
        (coco / "train_augmented.json").string(), (coco / "validation_augmented.json").string());
    EXPECT_EQ(std::system(check.c_str()), 0) << check;
    const nlohmann::json train = read_json_file(coco / "train_augmented.json");
    ASSERT_EQ(train["images"].size(), samples.size());
    ASSERT_EQ(train["annotations"].size(), samples.size());
    EXPECT_TRUE(read_json_file(coco / "validation_augmented.json")["images"].empty());
    std::map<int64_t, const storage::Stored<storage::SampleId, storage::SampleRow>*> by_id;
    for (const auto& smp : samples) by_id[smp.id.value] = &smp;
    int mirrored_sources = 0, flipped = 0;
    for (size_t i = 0; i < train["images"].size(); ++i) {
      const nlohmann::json& im = train["images"][i];
      const nlohmann::json& an = train["annotations"][i];
      ASSERT_EQ(an["image_id"], im["id"]);
      EXPECT_EQ(im["width"], 640);
      EXPECT_EQ(im["height"], 512);
      EXPECT_TRUE(fs::is_regular_file(coco / im["file_name"].get<std::string>())) << im["file_name"];
      const auto it = by_id.find(im["egocap"]["sample"]["id"].get<int64_t>());
      ASSERT_NE(it, by_id.end());
      const SampleDocument doc = SampleDocument::from_json(it->second->row.params, "row");
      EXPECT_EQ(im["egocap"]["mirrored"].get<bool>(), doc.source.flip);
      mirrored_sources += doc.source.flip;
      flipped += doc.params.geometry.mirror;
      Keypoints src = fx.truth_left;
      if (doc.source.flip)
        for (auto& k : src) k.x_px = 639.0 - k.x_px;
      const Keypoints want = transform_keypoints(src, jitter_transform({640, 512}, doc.params.geometry),
                                                 doc.params.geometry.mirror, {640, 512});
      int n = 0;
      for (int k = 0; k < kNumLabels; ++k) {
        const nlohmann::json& kp = an["keypoints"];
        EXPECT_EQ(kp[3 * k + 2].get<int>(), static_cast<int>(want[k].visibility)) << "label " << k;
        // written with JSON's shortest round-trip form: exact
        EXPECT_DOUBLE_EQ(kp[3 * k].get<double>(), want[k].x_px) << "label " << k;
        EXPECT_DOUBLE_EQ(kp[3 * k + 1].get<double>(), want[k].y_px) << "label " << k;
        n += want[k].visibility != Visibility::kNotLabelled;
      }
      EXPECT_EQ(an["num_keypoints"].get<int>(), n);
    }
    EXPECT_EQ(mirrored_sources, 6);  // 3 frames × 2 samples from the mirrored right view
    EXPECT_GT(flipped, 0);           // some samples were mirrored by the jitter (seed 77)
    EXPECT_LT(flipped, 12);
  }
}

TEST(Batch, MissingImagesAreSkippedNotFatal) {
  Progress::set_enabled(false);
  const Fixture fx = make_store("missing", 1);
  fs::remove(fx.root / "walk/fisheye_right/000000.png");
  BatchOptions o = options_for(fx);
  const BatchSummary s = run_batch(o);
  EXPECT_EQ(s.images_total, 2);
  EXPECT_EQ(s.images_skipped, 1);
  EXPECT_EQ(s.samples_written, 2);
  EXPECT_TRUE(s.finished);
}

/// Every file under `dir` (relative path -> bytes).
std::map<std::string, std::string> files_under(const fs::path& dir) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (!e.is_regular_file()) continue;
    std::ifstream f(e.path(), std::ios::binary);
    out[e.path().lexically_relative(dir).generic_string()] =
        std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  }
  return out;
}

// Issue 15 item 3: a truncated fisheye PNG. Augment skips it and records it in
// the store; the COCO export then leaves it out (before: augment only warned,
// and the export listed it, "0 images skipped").
TEST(Batch, AViewAndItsMirrorShareOnePreparationAndGiveTheBytesOfEitherAlone) {
  // The right camera's own view and the left view mirrored from it are one
  // image: the batch keys and decomposes it once and mirrors the prepared
  // frame (SampleSource::flip_after_prepare). The bytes must not depend on
  // whether the two were claimed together.
  Progress::set_enabled(false);
  const Fixture fx = make_store("pairs", 3, /*right_own=*/true);  // 3 frames × 3 records
  BatchOptions all = options_for(fx);
  all.chunk_images = 4;  // a pair across a chunk boundary too (records 3 and 4)
  const BatchSummary s_all = run_batch(all);
  ASSERT_TRUE(s_all.finished);
  EXPECT_EQ(s_all.images_rendered, 9);
  storage::Store store = storage::Store::open(fx.db);
  const auto job = store.find_job(fmt::format("augment seed=77 out={}", fs::absolute(all.out_dir).string()));
  ASSERT_TRUE(job);
  int mirrored = 0;
  for (const auto& smp : store.samples(*job)) {
    SampleDocument doc = SampleDocument::from_json(smp.row.params, "row");
    EXPECT_EQ(doc.source.flip_after_prepare, doc.source.flip);
    if (!doc.source.flip) continue;
    ++mirrored;
    const cv::Mat file = read_image(all.out_dir / smp.row.image_path);
    cv::Mat again;
    Keypoints labels;
    render_document(doc, again, labels);  // bit for bit from the stored document
    EXPECT_EQ(cv::norm(file, again, cv::NORM_INF), 0.0) << smp.row.image_path;
    // A document from before session 25 (no flip_after_prepare) still renders
    // its own way, the image mirrored first: other bits (how the prepared
    // frames themselves compare: render_test.cpp, MirroringThePreparedFrame...).
    nlohmann::json old = smp.row.params;
    old["source"].erase("flip_after_prepare");
    doc = SampleDocument::from_json(old, "old row");
    ASSERT_FALSE(doc.source.flip_after_prepare);
    cv::Mat before;
    render_document(doc, before, labels);
    cv::Mat diff;
    cv::absdiff(file, before, diff);
    const double mean_diff = cv::mean(diff.reshape(1))[0];
    std::printf("%s: mirrored first vs mirrored after preparing: mean |difference| %.3f grey levels, %.1f %% of "
                "pixels differ (a garment may take another's colour: k-means numbers them otherwise)\n", smp.row.image_path.c_str(), mean_diff,
                100.0 * cv::countNonZero(diff.reshape(1)) / double(diff.total() * 3));
    EXPECT_GT(cv::norm(file, before, cv::NORM_INF), 0.0);
  }
  EXPECT_EQ(mirrored, 6);
  // The same samples (seed, key) alone: their rows replace the job's, so last.
  BatchOptions left = options_for(fx), right = options_for(fx);
  left.out_dir = fx.dir / "out_left", left.query.camera = "fisheye_left";    // the mirrored view unpaired
  right.out_dir = fx.dir / "out_right", right.query.camera = "fisheye_right";  // the own view unpaired
  ASSERT_EQ(run_batch(left).images_rendered, 6);
  ASSERT_EQ(run_batch(right).images_rendered, 3);
  auto want = files_under(left.out_dir);
  for (auto& [rel, bytes] : files_under(right.out_dir)) want.emplace(rel, bytes);
  const auto got = files_under(all.out_dir);
  EXPECT_EQ(got.size(), 18u);
  EXPECT_TRUE(got == want);

}

TEST(Batch, AnUnreadableSourceIsRecordedForEveryLaterStage) {
  Progress::set_enabled(false);
  const Fixture fx = make_store("unreadable", 2);  // 2 frames × (left own + right mirrored onto left)
  const fs::path bad = fx.root / "walk/fisheye_right/000000.png";
  fs::resize_file(bad, fs::file_size(bad) / 2);
  BatchOptions o = options_for(fx);
  const BatchSummary s = run_batch(o);
  EXPECT_EQ(s.images_total, 4);
  EXPECT_EQ(s.images_skipped, 1);
  EXPECT_EQ(s.samples_written, 3 * o.per_frame);
  EXPECT_TRUE(s.finished);
  {
    storage::Store store = storage::Store::open(fx.db);
    for (int i = 0; i < 2; ++i)
      for (const CameraId cam : {fx.left, fx.right}) {
        const auto r = store.image_check(fx.frames[i], cam);
        ASSERT_TRUE(r);
        if (i == 0 && cam == fx.right) {
          EXPECT_EQ(r->status, storage::ImageStatus::kUnreadable);
          EXPECT_EQ(r->message.rfind("augment: " + bad.string(), 0), 0u) << r->message;
          EXPECT_EQ(r->width_px, 0);
        } else if (cam == fx.right) {
          EXPECT_EQ(r->status, storage::ImageStatus::kOk);
          EXPECT_EQ(r->width_px, 640);  // decoded (the mirrored view's source): the size is recorded too
          EXPECT_EQ(r->height_px, 512);
        } else {
          EXPECT_EQ(r->status, storage::ImageStatus::kOk);
          EXPECT_EQ(r->width_px, 640);
        }
      }
    // The export honours it: neither decoded again nor listed.
    storage::CocoExportOptions co;
    co.out_dir = fx.dir / "coco";
    co.quiet = true;
    const storage::CocoExportSummary ex = storage::export_coco(store, co);
    EXPECT_EQ(ex.images, 3);
    EXPECT_EQ(ex.skipped_images, 1);
    EXPECT_EQ(ex.unreadable_found, 0);  // augment had found it
    const nlohmann::json train = read_json_file(co.out_dir / "train.json");
    ASSERT_EQ(train["images"].size(), 3u);
    for (const auto& im : train["images"])
      EXPECT_FALSE(im["egocap"]["frame_index"] == 0 && im["egocap"]["image_camera"] == "fisheye_right") << im.dump();
  }
  // A later job skips it by its status, without reading the file.
  o.seed = 78;
  const BatchSummary again = run_batch(o);
  EXPECT_EQ(again.images_skipped, 1);
  EXPECT_EQ(again.samples_written, 3 * o.per_frame);
}

// Issue 15 item 14 without a small disk: a sample file that cannot be put in
// place (a folder stands at its name) is a job failure, not a skipped image.
// Before the fix the job skipped the image, exited 0 and was marked done, and
// the rerun wrote nothing.
TEST(Batch, AWriteErrorFailsTheJobAndTheRerunCompletesIt) {
  Progress::set_enabled(false);
  const Fixture fx = make_store("write_error", 3);  // 6 images in reader order: frame 0 own, frame 0 mirrored, ...
  BatchOptions ref = options_for(fx);
  ref.out_dir = fx.dir / "out_uninterrupted";
  ASSERT_TRUE(run_batch(ref).finished);

  BatchOptions o = options_for(fx);
  o.chunk_images = 4;                                             // the failing image is inside a chunk
  const fs::path blocker = o.out_dir / "synthA/walk/fisheye_left/000001_own_1.png";  // image 3, sample 1
  fs::create_directories(blocker);
  try {
    run_batch(o);
    FAIL() << "expected a JobError";
  } catch (const JobError& e) {
    EXPECT_THAT(std::string(e.what()), ::testing::HasSubstr(blocker.string()));
    EXPECT_THAT(std::string(e.what()), ::testing::HasSubstr("2 of 6 images done"));
    EXPECT_THAT(std::string(e.what()), ::testing::HasSubstr("run the same command again"));
  }
  {
    storage::Store store = storage::Store::open(fx.db);
    const auto job = store.find_job(fmt::format("augment seed=77 out={}", fs::absolute(o.out_dir).string()));
    ASSERT_TRUE(job);
    const storage::JobRow row = store.get_job(*job);
    EXPECT_EQ(row.status, storage::JobStatus::kFailed);
    EXPECT_EQ(row.cursor, 2);  // resumes at the image that failed
    EXPECT_THAT(row.message, ::testing::HasSubstr(blocker.string()));
    // Nothing half-written: the files are exactly those of the committed rows.
    std::set<std::string> rows;
    for (const auto& smp : store.samples(*job)) rows.insert(smp.row.image_path);
    EXPECT_EQ(rows.size(), 4u);  // 2 images × 2 samples
    std::set<std::string> files;
    for (const auto& [rel, bytes] : files_under(o.out_dir)) files.insert(rel);
    EXPECT_EQ(files, rows);
  }
  fs::remove(blocker);
  const BatchSummary second = run_batch(o);
  EXPECT_TRUE(second.resumed);
  EXPECT_EQ(second.images_before, 2);
  EXPECT_EQ(second.images_rendered, 4);
  EXPECT_TRUE(second.finished);
  // The files of an uninterrupted run, byte for byte.
  const auto want = files_under(ref.out_dir), got = files_under(o.out_dir);
  EXPECT_EQ(got.size(), 12u);
  EXPECT_TRUE(want == got);
}

TEST(Batch, BadOptionsAreInputErrors) {
  BatchOptions o;
  EXPECT_THROW(o.validate(), InputError);
  o.db = "x.sqlite";
  o.out_dir = "out";
  o.format = "gif";
  EXPECT_THROW(o.validate(), InputError);
  o.format = "jpg";
  o.seed = uint64_t{1} << 60;
  EXPECT_THROW(o.validate(), InputError);
  storage::Store store = storage::Store::open(fs::path(EGOCAP_TEST_TMP) / fmt::format("augment_bad_{}.sqlite", ::getpid()));
  EXPECT_THROW(rerender_sample(store.path(), storage::SampleId{12345}, "x.png"), InputError);
}

}  // namespace
}  // namespace egocap::augment
