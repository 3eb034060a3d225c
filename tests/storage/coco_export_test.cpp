// `export coco` against real image files: every listed image decodes (issue 15
// item 3), every image entry carries its file's size (item 10), and what the
// export finds is recorded once in the store for every later stage.
//
// The session: two fisheye cameras of different resolutions (left 640x400,
// right 640x480, as in the field report), 3 frames of the train subject, each
// with the left camera's own labels, the right camera's own labels and the
// right image mirrored onto the left camera (annotate's derived rows).

#include <fstream>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/image_io.h"
#include "core/json_io.h"
#include "storage/coco_export.h"
#include "storage/coco_rle.h"
#include "storage/store.h"
#include "tests/storage/fixture.h"

namespace egocap::storage {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using testing::fresh_dir;

constexpr int kFrames = 3;
const cv::Size kLeftSize(640, 400), kRightSize(640, 480);

struct TwoLensSession {
  fs::path root, db;
  SessionId session;
  CameraId left, right;
  std::vector<FrameId> frames;
};

fs::path image_rel(const std::string& camera, int frame) {
  return fs::path("walk") / camera / fmt::format("{:06d}.png", frame);
}

TwoLensSession make_two_lens_session(const fs::path& dir) {
  TwoLensSession s;
  s.root = dir / "session";
  s.db = dir / "labels.sqlite";
  Store store = Store::open(s.db);
  s.session = store.upsert_session({"two-lens", s.root.string(), {{"format", "egocap-session"}}});
  const SubjectId subject = store.upsert_subject({s.session, "s01", Split::kTrain});
  CameraRow cam;
  cam.session = s.session;
  cam.kind = CameraKind::kFisheye;
  cam.rig_from_camera = Rigid3();
  cam.name = "fisheye_left";
  cam.model = {{"model", "ocamcalib"}, {"width", kLeftSize.width}, {"height", kLeftSize.height}};
  s.left = store.upsert_camera(cam);
  cam.name = "fisheye_right";
  cam.model = {{"model", "ocamcalib"}, {"width", kRightSize.width}, {"height", kRightSize.height}};
  s.right = store.upsert_camera(cam);
  const SequenceId seq = store.upsert_sequence({s.session, subject, "walk", SequenceKind::kCapture, 30.0, kFrames});
  std::vector<FrameRow> frows;
  for (int i = 0; i < kFrames; ++i) frows.push_back({seq, i, i / 30.0});
  s.frames = store.upsert_frames(frows);
  std::vector<FrameImageRow> images;
  std::vector<Label2dRow> labels;
  for (int i = 0; i < kFrames; ++i) {
    for (auto [id, name, size] : {std::tuple{s.left, "fisheye_left", kLeftSize},
                                  std::tuple{s.right, "fisheye_right", kRightSize}}) {
      cv::Mat im(size, CV_8UC3, cv::Scalar(40 + 60 * i, 120, 200));
      cv::circle(im, {100 + 30 * i, 150}, 40, cv::Scalar(0, 255, 0), -1);  // not symmetric: a flip shows
      write_image(s.root / image_rel(name, i), im);
      images.push_back({s.frames[i], id, image_rel(name, i).generic_string(), ImageStatus::kOk});
    }
    for (const auto& r : testing::labels_for(s.frames[i], s.left, std::nullopt, i)) labels.push_back(r);
    for (const auto& r : testing::labels_for(s.frames[i], s.right, std::nullopt, i)) labels.push_back(r);
    for (const auto& r : testing::labels_for(s.frames[i], s.left, s.right, i)) labels.push_back(r);
  }
  store.upsert_frame_images(images);
  store.upsert_labels_2d(labels);
  return s;
}

/// A PNG cut to half its bytes: the header reads, the pixels do not.
void truncate_to_half(const fs::path& file) { fs::resize_file(file, fs::file_size(file) / 2); }

CocoExportOptions copy_export(const fs::path& out) {
  CocoExportOptions o;
  o.out_dir = out;
  o.images = CocoImageMode::kCopy;
  o.quiet = true;
  return o;
}

TEST(CocoExport, EveryImageEntryHasItsFilesSize) {
  const fs::path dir = fresh_dir();
  const TwoLensSession s = make_two_lens_session(dir);
  Store store = Store::open(s.db);
  const fs::path out = dir / "coco";
  const CocoExportSummary summary = export_coco(store, copy_export(out));
  EXPECT_EQ(summary.images, 3 * kFrames);
  EXPECT_EQ(summary.skipped_images, 0);
  const nlohmann::json train = read_json_file(out / "train.json");
  ASSERT_EQ(train["images"].size(), static_cast<size_t>(3 * kFrames));
  int mirrored = 0;
  for (const auto& im : train["images"]) {
    const cv::Mat file = read_image(out / im["file_name"].get<std::string>());
    // Before the fix the mirrored right image (640x480) was listed with the
    // left camera's 640x400 (measured with the unfixed egocap).
    EXPECT_EQ(im["width"].get<int>(), file.cols) << im.dump();
    EXPECT_EQ(im["height"].get<int>(), file.rows) << im.dump();
    const bool from_right = im["egocap"]["image_camera"] == "fisheye_right";
    EXPECT_EQ(file.size(), from_right ? kRightSize : kLeftSize) << im.dump();
    mirrored += im["egocap"]["mirrored"].get<bool>();
  }
  EXPECT_EQ(mirrored, kFrames);
  // The sizes the export decoded are recorded for the next stage.
  for (const FrameId f : s.frames)
    for (const CameraId cam : {s.left, s.right}) {
      const auto c = store.image_check(f, cam);
      ASSERT_TRUE(c);
      const cv::Size want = cam == s.right ? kRightSize : kLeftSize;
      EXPECT_EQ(c->status, ImageStatus::kOk);
      EXPECT_EQ(c->width_px, want.width);
      EXPECT_EQ(c->height_px, want.height);
    }
}

TEST(CocoExport, AnImageThatDoesNotDecodeIsLeftOutAndRecordedOnce) {
  const fs::path dir = fresh_dir();
  const TwoLensSession s = make_two_lens_session(dir);
  // Frame 2's left image: the field report's case (before the fix it was
  // listed in train.json, "0 images skipped", and copied broken). Frame 1's
  // right image, the source of a mirrored entry too (before: the export
  // stopped at its flip, exit 2, no train.json).
  const fs::path bad_left = s.root / image_rel("fisheye_left", 2), bad_right = s.root / image_rel("fisheye_right", 1);
  truncate_to_half(bad_left);
  truncate_to_half(bad_right);
  Store store = Store::open(s.db);

  const fs::path out = dir / "coco";
  const CocoExportSummary summary = export_coco(store, copy_export(out));
  // Left out: frame 2's left entry, frame 1's right entry and its mirrored left view.
  EXPECT_EQ(summary.images, 3 * kFrames - 3);
  EXPECT_EQ(summary.annotations, 3 * kFrames - 3);
  EXPECT_EQ(summary.skipped_images, 3);
  EXPECT_EQ(summary.unreadable_found, 2);
  EXPECT_THAT(summary.brief(), HasSubstr("3 images skipped"));
  const nlohmann::json train = read_json_file(out / "train.json");
  ASSERT_EQ(train["images"].size(), static_cast<size_t>(3 * kFrames - 3));
  for (const auto& im : train["images"]) {
    const int f = im["egocap"]["frame_index"];
    const std::string cam = im["egocap"]["image_camera"];
    EXPECT_FALSE(f == 1 && cam == "fisheye_right") << im.dump();
    EXPECT_FALSE(f == 2 && cam == "fisheye_left") << im.dump();
    EXPECT_NO_THROW(read_image(out / im["file_name"].get<std::string>())) << im.dump();
  }
  // Ids stay consecutive and annotations follow their images.
  for (size_t i = 0; i < train["images"].size(); ++i) {
    EXPECT_EQ(train["images"][i]["id"], static_cast<int>(i) + 1);
    EXPECT_EQ(train["annotations"][i]["image_id"], static_cast<int>(i) + 1);
  }

  // Recorded in the store: status, and a message naming the stage and the file.
  for (auto [frame, cam, file] : {std::tuple{s.frames[1], s.right, bad_right}, std::tuple{s.frames[2], s.left, bad_left}}) {
    const auto c = store.image_check(frame, cam);
    ASSERT_TRUE(c);
    EXPECT_EQ(c->status, ImageStatus::kUnreadable);
    EXPECT_THAT(c->message, HasSubstr("export coco"));
    EXPECT_THAT(c->message, HasSubstr(file.string()));
  }
  const auto rows = store.frame_images(s.frames[1]);
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[1].camera, s.right);
  EXPECT_EQ(rows[1].status, ImageStatus::kUnreadable);
  EXPECT_EQ(rows[1].image_path, image_rel("fisheye_right", 1).generic_string());  // the path is kept

  // Once: the next export honours the store without decoding the files again
  // (repaired on disk meanwhile, they stay left out until re-ingested) and
  // finds nothing new.
  write_image(bad_right, cv::Mat(kRightSize, CV_8UC3, cv::Scalar(1, 2, 3)));
  write_image(bad_left, cv::Mat(kLeftSize, CV_8UC3, cv::Scalar(1, 2, 3)));
  const CocoExportSummary again = export_coco(store, copy_export(dir / "coco2"));
  EXPECT_EQ(again.images, 3 * kFrames - 3);
  EXPECT_EQ(again.skipped_images, 3);
  EXPECT_EQ(again.unreadable_found, 0);
}

TEST(CocoExport, AMissingFileIsRecordedMissing) {
  const fs::path dir = fresh_dir();
  const TwoLensSession s = make_two_lens_session(dir);
  fs::remove(s.root / image_rel("fisheye_left", 2));
  Store store = Store::open(s.db);
  CocoExportOptions o = copy_export(dir / "coco");
  o.images = CocoImageMode::kLink;  // linking reads nothing for itself: the check still decodes
  const CocoExportSummary summary = export_coco(store, o);
  EXPECT_EQ(summary.images, 3 * kFrames - 1);
  EXPECT_EQ(summary.skipped_images, 1);
  const auto c = store.image_check(s.frames[2], s.left);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->status, ImageStatus::kMissing);
  EXPECT_THAT(c->message, HasSubstr("no such file"));
}


/// A stand-in for the keyer: alpha 1 on the pure green disc the session's images hold.
cv::Mat green_disc_alpha(const cv::Mat& bgr8) {
  cv::Mat alpha(bgr8.size(), CV_32F, cv::Scalar(0));
  for (int y = 0; y < bgr8.rows; ++y)
    for (int x = 0; x < bgr8.cols; ++x) {
      const auto p = bgr8.at<cv::Vec3b>(y, x);
      if (p[0] == 0 && p[1] == 255 && p[2] == 0) alpha.at<float>(y, x) = 1;
    }
  return alpha;
}

TEST(CocoExport, MasksAreTheMatteAsRleFlippedForMirroredRecordsAndAMissingFileIsLeftOut) {
  const fs::path dir = fresh_dir();
  const TwoLensSession s = make_two_lens_session(dir);
  fs::remove(s.root / image_rel("fisheye_right", 1));  // frame 1's right image and its mirrored view go
  Store store = Store::open(s.db);
  CocoExportOptions o = copy_export(dir / "coco");
  o.images = CocoImageMode::kLink;
  o.matte = green_disc_alpha;
  o.mask_png = true;
  const CocoExportSummary summary = export_coco(store, o);
  EXPECT_EQ(summary.images, 3 * kFrames - 2);
  EXPECT_EQ(summary.skipped_images, 2);
  EXPECT_EQ(summary.masks, 3 * kFrames - 2);
  EXPECT_EQ(summary.masks_written, 3 * kFrames - 2);
  const nlohmann::json train = read_json_file(dir / "coco" / "train.json");
  ASSERT_EQ(train["annotations"].size(), static_cast<size_t>(3 * kFrames - 2));
  for (size_t i = 0; i < train["images"].size(); ++i) {
    const auto& im = train["images"][i];
    const auto& a = train["annotations"][i];
    const int f = im["egocap"]["frame_index"];
    const bool mirrored = im["egocap"]["mirrored"];
    // The disc of frame f: centre (100 + 30 f, 150), radius 40, in the image camera's image.
    const cv::Size size = im["egocap"]["image_camera"] == "fisheye_right" ? kRightSize : kLeftSize;
    cv::Mat want(size, CV_8U, cv::Scalar(0));
    cv::circle(want, {100 + 30 * f, 150}, 40, cv::Scalar(1), -1);
    if (mirrored) cv::flip(want, want, 1);
    const cv::Mat png = read_image(dir / "coco" / im["mask_file"].get<std::string>());
    EXPECT_EQ(cv::countNonZero(png != want * 255), 0) << im.dump();
    EXPECT_EQ(a["area"].get<double>(), cv::countNonZero(want)) << im.dump();
    EXPECT_EQ(a["segmentation"]["size"], nlohmann::json({size.height, size.width}));
    EXPECT_EQ(a["segmentation"]["counts"], rle_counts_string(rle_runs(want)));
    // The box holds the disc (pixel indices) and the labelled keypoints.
    const cv::Rect disc = mask_box(want);
    EXPECT_LE(a["bbox"][0].get<double>(), disc.x);
    EXPECT_GE(a["bbox"][0].get<double>() + a["bbox"][2].get<double>(), disc.x + disc.width - 1);
  }
  const auto c = store.image_check(s.frames[1], s.right);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->status, ImageStatus::kMissing);
}

}  // namespace
}  // namespace egocap::storage
