// What stages record about frame images (schema 3, 0003_frame_image_checks.sql):
// the first finding stands, the reader carries it, older files still work.

#include <gtest/gtest.h>

#include "core/error.h"
#include "storage/store.h"
#include "tests/storage/fixture.h"

namespace egocap::storage {
namespace {

namespace fs = std::filesystem;
using testing::fresh_dir;

TEST(ImageChecks, TheFirstFindingStands) {
  const fs::path dir = fresh_dir();
  Store store = Store::open(dir / "db.sqlite");
  const auto s = testing::make_small_session(store, 2);
  const FrameId f = s.walk_frames[0];
  auto row_of = [&](CameraId cam) {
    const auto c = store.image_check(f, cam);
    if (!c) ADD_FAILURE() << "no row";
    return c.value_or(ImageCheckRow{});
  };
  EXPECT_EQ(row_of(s.fisheye_left).width_px, 0);  // ingest knows no size
  EXPECT_FALSE(store.image_check(f, CameraId{999}));
  const std::vector<ImageCheckRow> first = {{f, s.fisheye_left, ImageStatus::kOk, 640, 512, {}},
                                            {f, s.fisheye_right, ImageStatus::kUnreadable, 0, 0, "augment: x.png: bad"}};
  EXPECT_EQ(store.record_image_checks(first), 2);
  // A later, different finding changes nothing.
  const std::vector<ImageCheckRow> later = {{f, s.fisheye_left, ImageStatus::kOk, 320, 256, {}},
                                            {f, s.fisheye_right, ImageStatus::kOk, 640, 512, {}},
                                            {f, s.fisheye_right, ImageStatus::kMissing, 0, 0, "export coco: gone"}};
  EXPECT_EQ(store.record_image_checks(later), 0);
  EXPECT_EQ(row_of(s.fisheye_left).width_px, 640);
  EXPECT_EQ(row_of(s.fisheye_left).height_px, 512);
  EXPECT_EQ(row_of(s.fisheye_left).status, ImageStatus::kOk);
  EXPECT_EQ(row_of(s.fisheye_right).status, ImageStatus::kUnreadable);
  EXPECT_EQ(row_of(s.fisheye_right).message, "augment: x.png: bad");
  EXPECT_EQ(store.frame_images(f)[2].image_path, "sequences/walk/fisheye_right/0.png");
  // An image that decoded can still be found broken later (the file changed).
  EXPECT_EQ(store.record_image_checks(std::vector<ImageCheckRow>{
                {f, s.fisheye_left, ImageStatus::kUnreadable, 0, 0, "export coco: truncated"}}),
            1);
  EXPECT_EQ(row_of(s.fisheye_left).status, ImageStatus::kUnreadable);
  // The reader carries status and size.
  Label2dQuery q;
  store.upsert_labels_2d(testing::labels_for(s.walk_frames[1], s.fisheye_left, s.fisheye_right, 1));
  store.record_image_checks(std::vector<ImageCheckRow>{{s.walk_frames[1], s.fisheye_right, ImageStatus::kOk, 64, 48, {}}});
  Label2dReader reader = store.read_labels_2d(q);
  LabeledImage img;
  ASSERT_TRUE(reader.next_image(img));
  EXPECT_EQ(img.first.image_camera, s.fisheye_right);
  EXPECT_EQ(img.first.camera, s.fisheye_left);
  EXPECT_EQ(img.first.image_width_px, 64);
  EXPECT_EQ(img.first.image_height_px, 48);
  // A readable check without a size is a programming error, named.
  EXPECT_THROW(store.record_image_checks(std::vector<ImageCheckRow>{{f, s.fisheye_left, ImageStatus::kOk, 0, 0, {}}}),
               InputError);
}

TEST(ImageChecks, AnOlderSchemaStillReadsAndWritesFrameImages) {
  const fs::path path = fresh_dir() / "v2.sqlite";
  OpenOptions v2;
  v2.max_version = 2;  // what an egocap before 0003_frame_image_checks.sql made
  Store old = Store::open(path, v2);
  const auto s = testing::make_small_session(old, 2);
  const auto rows = old.frame_images(s.walk_frames[0]);
  ASSERT_EQ(rows.size(), 3u);
  ASSERT_TRUE(old.image_check(s.walk_frames[0], s.fisheye_left));
  EXPECT_EQ(old.image_check(s.walk_frames[0], s.fisheye_left)->width_px, 0);
  const std::vector<ImageCheckRow> check = {{s.walk_frames[0], s.fisheye_left, ImageStatus::kOk, 640, 512, {}}};
  EXPECT_THROW(old.record_image_checks(check), JobError);
  // Migrated, the rows keep their values (no size yet) and take checks.
  Store store = Store::open(path);
  EXPECT_GE(store.schema_version(), 3);
  const auto migrated = store.frame_images(s.walk_frames[0]);
  ASSERT_EQ(migrated.size(), 3u);
  EXPECT_EQ(migrated[1].image_path, rows[1].image_path);
  EXPECT_EQ(migrated[1].status, ImageStatus::kOk);
  EXPECT_EQ(store.image_check(s.walk_frames[0], s.fisheye_left)->width_px, 0);
  EXPECT_EQ(store.image_check(s.walk_frames[0], s.fisheye_left)->message, "");
  EXPECT_EQ(store.record_image_checks(check), 1);
  EXPECT_EQ(store.image_check(s.walk_frames[0], s.fisheye_left)->width_px, 640);
}

}  // namespace
}  // namespace egocap::storage
