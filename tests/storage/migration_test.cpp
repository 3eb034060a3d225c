// Opening, migrations, refusals.

#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sqlite3.h>

#include "core/error.h"
#include "storage/store.h"
#include "tests/storage/fixture.h"
#include "tests/test_paths.h"

namespace egocap::storage {
namespace {

using ::testing::HasSubstr;
using testing::fresh_dir;

std::string query_text(const Store& store, const std::string& sql) {
  sqlite3_stmt* s = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(store.handle(), sql.c_str(), -1, &s, nullptr), SQLITE_OK) << sql;
  std::string out;
  if (sqlite3_step(s) == SQLITE_ROW) {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
    out = p ? p : "";
  }
  sqlite3_finalize(s);
  return out;
}

bool has_column(const Store& store, const std::string& table, const std::string& column) {
  return query_text(store, "SELECT count(*) FROM pragma_table_info('" + table + "') WHERE name = '" + column + "'") ==
         "1";
}

int num_migrations() { return static_cast<int>(list_migrations(std::filesystem::path(EGOCAP_SCHEMA_DIR) / "sql").size()); }

TEST(StoreOpen, MigratesFromEmptyWithTheConnectionSettings) {
  const auto path = fresh_dir() / "labels.sqlite";
  Store store = Store::open(path);
  ASSERT_GE(num_migrations(), 2);
  EXPECT_EQ(store.schema_version(), num_migrations());
  EXPECT_EQ(store.supported_version(), num_migrations());
  EXPECT_EQ(query_text(store, "PRAGMA journal_mode"), "wal");
  EXPECT_EQ(query_text(store, "PRAGMA foreign_keys"), "1");
  EXPECT_EQ(query_text(store, "PRAGMA synchronous"), "2");  // FULL: see store.cpp
  EXPECT_EQ(query_text(store, "PRAGMA page_size"), "16384");
  EXPECT_EQ(query_text(store, "SELECT count(*) FROM schema_migrations"), std::to_string(num_migrations()));
  for (const char* table : {"sessions", "subjects", "cameras", "sequences", "frames", "frame_images", "rig_poses",
                            "mocap_joints", "labels_2d", "samples", "sample_labels", "qc_results", "jobs"})
    EXPECT_EQ(query_text(store, std::string("SELECT count(*) FROM sqlite_schema WHERE type='table' AND name='") +
                                    table + "'"),
              "1")
        << table;
  // Re-opening applies nothing and changes nothing.
  Store again = Store::open(path);
  EXPECT_EQ(again.schema_version(), num_migrations());
  EXPECT_EQ(again.migrate(), 0);
}

TEST(StoreOpen, OlderDatabaseIsMigratedAndKeepsItsRows) {
  const auto path = fresh_dir() / "old.sqlite";
  JobId job;
  {
    OpenOptions v1;
    v1.max_version = 1;  // what an egocap with only 0001 made
    Store old = Store::open(path, v1);
    ASSERT_EQ(old.schema_version(), 1);
    EXPECT_FALSE(has_column(old, "jobs", "message"));
    EXPECT_EQ(query_text(old, "SELECT count(*) FROM sqlite_schema WHERE name = 'qc_results_flagged'"), "0");
    const auto s = testing::make_small_session(old, 3);
    old.upsert_labels_2d(testing::labels_for(s.walk_frames[1], s.fisheye_left, std::nullopt, 1));
    old.upsert_qc_results(std::vector<QcResultRow>{{s.walk_frames[2], std::nullopt, "tracker_mpjpe_m", 0.31, true, "big"}});
    job = old.begin_or_resume_job("annotate-walk", {{"seed", 7}}).id;
  }
  // Without migrate, the older schema is refused with the command to run.
  OpenOptions no_migrate;
  no_migrate.migrate = false;
  try {
    Store::open(path, no_migrate);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr(path.string()));
    EXPECT_THAT(e.what(), HasSubstr("version 1 is older"));
    EXPECT_THAT(e.what(), HasSubstr("egocap db migrate"));
  }

  Store store = Store::open(path);
  EXPECT_EQ(store.schema_version(), num_migrations());
  EXPECT_TRUE(has_column(store, "jobs", "message"));
  EXPECT_EQ(query_text(store, "SELECT count(*) FROM sqlite_schema WHERE name = 'qc_results_flagged'"), "1");
  // Rows kept.
  const auto session = store.find_session("synth-seed1");
  ASSERT_TRUE(session);
  const auto walk = store.find_sequence(*session, "walk");
  ASSERT_TRUE(walk);
  EXPECT_EQ(store.frames(*walk).size(), 3u);
  const auto left = store.find_camera(*session, "fisheye_left");
  const auto f1 = store.find_frame(*walk, 1);
  ASSERT_TRUE(left && f1);
  EXPECT_EQ(store.labels_2d(*f1, *left).size(), 18u);
  ASSERT_EQ(store.qc_results(*walk, true).size(), 1u);
  // The new column has its default for the old job, and works.
  const JobRow j = store.get_job(job);
  EXPECT_EQ(j.name, "annotate-walk");
  EXPECT_EQ(j.message, "");
  store.finish_job(job, JobStatus::kFailed, "mocap file vanished");
  EXPECT_EQ(store.get_job(job).message, "mocap file vanished");
}

// Version 6 rebuilds labels_2d and sample_labels with visibility's CHECK as
// an OR of equalities (0006_hot_table_checks.sql): a version-5 store keeps
// its rows, and the rebuilt tables refuse what the old constraints refused.
TEST(StoreOpen, TheHotTablesRebuiltAtVersion6KeepTheirRowsAndConstraints) {
  const auto path = fresh_dir() / "v5.sqlite";
  {
    OpenOptions v5;
    v5.max_version = 5;
    Store old = Store::open(path, v5);
    ASSERT_EQ(old.schema_version(), 5);
    const auto s = testing::make_small_session(old, 2);
    old.upsert_labels_2d(testing::labels_for(s.walk_frames[0], s.fisheye_left, std::nullopt, 1));
    old.upsert_labels_2d(testing::labels_for(s.walk_frames[1], s.fisheye_left, s.fisheye_right, 2));
    SampleRow sample;
    sample.source_frame = s.walk_frames[0];
    sample.source_camera = s.fisheye_left;
    sample.job = old.begin_or_resume_job("augment", {{"seed", 1}}).id;
    sample.image_path = "samples/a.jpg";
    sample.width_px = 640;
    sample.height_px = 512;
    sample.labels = {{Label::kHead, Vec2(320.5, 100.25), Visibility::kVisible},
                     {Label::kLeftFoot, Vec2(NAN, NAN), Visibility::kNotLabelled}};
    old.upsert_samples(std::vector<SampleRow>{sample});
  }
  Store store = Store::open(path);
  ASSERT_EQ(store.schema_version(), num_migrations());
  EXPECT_EQ(query_text(store, "SELECT count(*) FROM labels_2d"), "36");
  EXPECT_EQ(query_text(store, "SELECT count(*) FROM labels_2d WHERE flags & 4"), "18");
  EXPECT_EQ(query_text(store, "SELECT count(*) FROM sample_labels"), "2");
  EXPECT_EQ(query_text(store, "SELECT count(*) FROM sqlite_schema WHERE sql LIKE '%visibility IN%'"), "0");
  EXPECT_EQ(query_text(store, "PRAGMA foreign_key_check"), "");
  EXPECT_EQ(query_text(store, "PRAGMA integrity_check"), "ok");
  const auto s = store.find_session("synth-seed1");
  ASSERT_TRUE(s);
  const auto walk = store.find_sequence(*s, "walk");
  const auto left = store.find_camera(*s, "fisheye_left");
  ASSERT_TRUE(walk && left);
  const auto f0 = store.find_frame(*walk, 0);
  ASSERT_TRUE(f0);
  EXPECT_EQ(store.labels_2d(*f0, *left).size(), 18u);
  // The constraints still hold, for any writer (raw SQL here).
  const std::string frame = std::to_string(f0->value), cam = std::to_string(left->value);
  for (const char* visibility : {"3", "1.5", "-1"}) {
    const std::string sql = "INSERT OR REPLACE INTO labels_2d(frame_id, camera_id, image_camera_id, label, u_px, v_px, "
                            "visibility, flags) VALUES (" + frame + ", " + cam + ", " + cam + ", 0, 1, 2, " +
                            visibility + ", 0)";
    EXPECT_NE(sqlite3_exec(store.handle(), sql.c_str(), nullptr, nullptr, nullptr), SQLITE_OK) << sql;
    EXPECT_THAT(sqlite3_errmsg(store.handle()), HasSubstr("CHECK constraint failed")) << visibility;
    const std::string sample_sql =
        std::string("INSERT INTO sample_labels(sample_id, label, u_px, v_px, visibility) SELECT id, 5, 1, 2, ") +
        visibility + " FROM samples";
    EXPECT_NE(sqlite3_exec(store.handle(), sample_sql.c_str(), nullptr, nullptr, nullptr), SQLITE_OK) << sample_sql;
  }
  // The fisheye-only and parent keys too.
  const std::string bad_parent = "INSERT INTO labels_2d(frame_id, camera_id, image_camera_id, label, u_px, v_px, "
                                 "visibility, flags) VALUES (999, " + cam + ", " + cam + ", 0, 1, 2, 2, 0)";
  EXPECT_NE(sqlite3_exec(store.handle(), bad_parent.c_str(), nullptr, nullptr, nullptr), SQLITE_OK);
  EXPECT_THAT(sqlite3_errmsg(store.handle()), HasSubstr("FOREIGN KEY constraint failed"));
}

TEST(StoreOpen, NewerSchemaIsRefusedNamingFileAndVersions) {
  const auto path = fresh_dir() / "future.sqlite";
  {
    Store store = Store::open(path);
    store.exec("PRAGMA user_version = 99");
  }
  try {
    Store::open(path);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr(path.string()));
    EXPECT_THAT(e.what(), HasSubstr("version 99 is newer"));
    EXPECT_THAT(e.what(), HasSubstr("supports (version " + std::to_string(num_migrations()) + ")"));
  }
  // Read-only inspection refuses it too (it cannot know the tables).
  OpenOptions ro;
  ro.read_only = true;
  EXPECT_THROW(Store::open(path, ro), InputError);
}

TEST(StoreOpen, NonSqliteFileIsAClearInputError) {
  const auto path = fresh_dir() / "labels.sqlite";
  {
    std::ofstream out(path);
    out << "frame,label,u,v\n0,head,1,2\n";  // somebody's CSV with the wrong extension
    for (int i = 0; i < 200; ++i) out << "0,neck,3,4\n";
  }
  try {
    Store::open(path);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr(path.string()));
    EXPECT_THAT(e.what(), HasSubstr("not an SQLite database"));
  }
  // The file is untouched.
  std::ifstream in(path);
  std::string first;
  std::getline(in, first);
  EXPECT_EQ(first, "frame,label,u,v");
}

TEST(StoreOpen, MissingFileAndDirectoryAreInputErrors) {
  const auto dir = fresh_dir();
  OpenOptions no_create;
  no_create.create_if_missing = false;
  EXPECT_THROW(Store::open(dir / "absent.sqlite", no_create), InputError);
  OpenOptions ro;
  ro.read_only = true;
  EXPECT_THROW(Store::open(dir / "absent.sqlite", ro), InputError);
  EXPECT_FALSE(std::filesystem::exists(dir / "absent.sqlite"));
  EXPECT_THROW(Store::open(dir), InputError);
}

TEST(StoreOpen, BrokenMigrationFolderIsReported) {
  const auto dir = fresh_dir();
  EXPECT_THROW(list_migrations(dir / "nope"), InputError);
  std::filesystem::create_directories(dir / "sql");
  std::ofstream(dir / "sql" / "0001_a.sql") << "CREATE TABLE a(x);";
  std::ofstream(dir / "sql" / "0003_c.sql") << "CREATE TABLE c(x);";
  try {
    list_migrations(dir / "sql");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("0003_c.sql"));
    EXPECT_THAT(e.what(), HasSubstr("expected 2"));
  }
}

TEST(StoreOpen, AFailingMigrationLeavesTheOldVersion) {
  const auto dir = fresh_dir();
  std::filesystem::create_directories(dir / "sql");
  std::filesystem::copy_file(std::filesystem::path(EGOCAP_SCHEMA_DIR) / "sql" / "0001_initial.sql",
                             dir / "sql" / "0001_initial.sql");
  // Version 2 creates a table and then fails: the table must not survive.
  std::ofstream(dir / "sql" / "0002_bad.sql") << "CREATE TABLE half_done(x);\nSELECT * FROM no_such_table;\n";
  OpenOptions opt;
  opt.migrations_dir = dir / "sql";
  EXPECT_THROW(Store::open(dir / "db.sqlite", opt), Error);
  OpenOptions v1 = opt;
  v1.max_version = 1;
  Store store = Store::open(dir / "db.sqlite", v1);
  EXPECT_EQ(store.schema_version(), 1);
  EXPECT_EQ(query_text(store, "SELECT count(*) FROM sqlite_schema WHERE name = 'half_done'"), "0");
}

}  // namespace
}  // namespace egocap::storage
