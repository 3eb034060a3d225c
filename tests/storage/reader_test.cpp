// The streaming label reader used by the exporters.

#include <tuple>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sqlite3.h>

#include "storage/store.h"
#include "tests/storage/fixture.h"

namespace egocap::storage {
namespace {

using testing::fresh_dir;
using testing::labels_for;
using testing::make_small_session;

constexpr int kReaderFrames = 5;

/// Both sequences, both fisheye cameras, every frame; plus the right camera
/// mirrored onto the left on even walk frames.
testing::SmallSession fill(Store& store) {
  const auto s = make_small_session(store, kReaderFrames);
  std::vector<Label2dRow> rows;
  for (int i = 0; i < kReaderFrames; ++i)
    for (const auto& frames : {s.walk_frames, s.jump_frames})
      for (CameraId cam : {s.fisheye_left, s.fisheye_right}) {
        auto one = labels_for(frames[static_cast<size_t>(i)], cam, std::nullopt, i);
        rows.insert(rows.end(), one.begin(), one.end());
      }
  for (int i = 0; i < kReaderFrames; i += 2) {
    auto one = labels_for(s.walk_frames[static_cast<size_t>(i)], s.fisheye_left, s.fisheye_right, 100 + i);
    rows.insert(rows.end(), one.begin(), one.end());
  }
  // Written in reverse order: the reader's order must not depend on insertion.
  std::reverse(rows.begin(), rows.end());
  store.upsert_labels_2d(rows);
  return s;
}

TEST(LabelReader, StreamsEveryLabelInOrderWithItsContext) {
  Store store = Store::open(fresh_dir() / "db.sqlite");
  const auto s = fill(store);
  Label2dReader reader = store.read_labels_2d();
  Label2dRecord r;
  size_t n = 0;
  std::tuple<std::string, int64_t, int64_t, std::string, int> prev{"", -1, -1, "", -1};
  size_t mirrored = 0;
  while (reader.next(r)) {
    ++n;
    EXPECT_EQ(r.session, "synth-seed1");
    // Sequences by name ("jump" < "walk"), then frame, camera, image camera, label.
    const auto key = std::tuple{r.sequence, r.frame_index, r.camera.value, r.image_camera_name,
                                static_cast<int>(r.label)};
    EXPECT_LT(prev, key) << "record " << n;
    prev = key;
    if (r.sequence == "walk") {
      EXPECT_EQ(r.subject, "s01");
      EXPECT_EQ(r.split, Split::kTrain);
      EXPECT_EQ(r.timestamp_s, r.frame_index / 30.0);
    } else {
      EXPECT_EQ(r.subject, "s02");
      EXPECT_EQ(r.split, Split::kValidation);
    }
    // The image is the image camera's: for mirrored labels, the other camera.
    EXPECT_EQ(r.image_path,
              "sequences/" + r.sequence + "/" + r.image_camera_name + "/" + std::to_string(r.frame_index) + ".png");
    EXPECT_EQ(r.image_status, ImageStatus::kOk);
    if (r.flags & label_flags::kMirrored) {
      ++mirrored;
      EXPECT_EQ(r.camera_name, "fisheye_left");
      EXPECT_EQ(r.image_camera_name, "fisheye_right");
      EXPECT_EQ(r.uv_px.x(), 10.0 * (100 + r.frame_index) + static_cast<int>(r.label) + 0.25);
    } else {
      EXPECT_EQ(r.camera_name, r.image_camera_name);
      EXPECT_EQ(r.uv_px.x(), 10.0 * r.frame_index + static_cast<int>(r.label) + 0.25);
    }
  }
  EXPECT_EQ(n, static_cast<size_t>((2 * 2 * kReaderFrames + 3) * kNumLabels));
  EXPECT_EQ(mirrored, 3u * kNumLabels);
  EXPECT_FALSE(reader.next(r));  // stays at the end
}

TEST(LabelReader, FiltersAndGroupsByImage) {
  Store store = Store::open(fresh_dir() / "db.sqlite");
  fill(store);
  auto count = [&](const Label2dQuery& q) {
    Label2dReader reader = store.read_labels_2d(q);
    Label2dRecord r;
    size_t n = 0;
    while (reader.next(r)) ++n;
    return n;
  };
  Label2dQuery q;
  q.split = Split::kValidation;
  EXPECT_EQ(count(q), 2u * kReaderFrames * kNumLabels);
  q = {};
  q.camera = "fisheye_left";
  EXPECT_EQ(count(q), (2u * kReaderFrames + 3) * kNumLabels);
  q.include_mirrored = false;
  EXPECT_EQ(count(q), 2u * kReaderFrames * kNumLabels);
  q = {};
  q.sequence = "walk";
  q.session = "synth-seed1";
  EXPECT_EQ(count(q), (2u * kReaderFrames + 3) * kNumLabels);
  q.session = "other";
  EXPECT_EQ(count(q), 0u);

  Label2dReader reader = store.read_labels_2d();
  LabeledImage image;
  size_t images = 0;
  while (reader.next_image(image)) {
    ++images;
    ASSERT_EQ(image.labels.size(), static_cast<size_t>(kNumLabels));
    for (int l = 0; l < kNumLabels; ++l) {
      EXPECT_EQ(image.labels[static_cast<size_t>(l)].label, static_cast<Label>(l));
      EXPECT_EQ(image.labels[static_cast<size_t>(l)].frame, image.first.frame);
      EXPECT_EQ(image.labels[static_cast<size_t>(l)].image_camera_name, image.first.image_camera_name);
    }
  }
  EXPECT_EQ(images, 2u * 2 * kReaderFrames + 3);
}

TEST(LabelReader, TheQueryPlanNeverSorts) {
  // Streaming means no temporary B-tree holding every row: the ORDER BY must
  // be served by index order. Check the plan on a filled database (the
  // planner's choice depends on statistics, so ANALYZE first).
  Store store = Store::open(fresh_dir() / "db.sqlite");
  fill(store);
  store.exec("ANALYZE");
  Label2dReader reader = store.read_labels_2d();
  // The reader's statement is prepared on the store's connection: find its
  // SQL text there and ask for its plan.
  sqlite3_stmt* it = nullptr;
  std::string sql;
  while ((it = sqlite3_next_stmt(store.handle(), it)) != nullptr) {
    const std::string text = sqlite3_sql(it);
    if (text.find("FROM sessions se") != std::string::npos) sql = text;
  }
  ASSERT_FALSE(sql.empty());
  sqlite3_stmt* plan = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(store.handle(), ("EXPLAIN QUERY PLAN " + sql).c_str(), -1, &plan, nullptr), SQLITE_OK);
  std::string details;
  while (sqlite3_step(plan) == SQLITE_ROW) details += std::string(reinterpret_cast<const char*>(sqlite3_column_text(plan, 3))) + "\n";
  sqlite3_finalize(plan);
  EXPECT_THAT(details, ::testing::Not(::testing::HasSubstr("TEMP B-TREE"))) << details;
  EXPECT_THAT(details, ::testing::HasSubstr("SEARCH l USING PRIMARY KEY")) << details;
}

}  // namespace
}  // namespace egocap::storage
