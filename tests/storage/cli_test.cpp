// `egocap db info|migrate` end to end through the built binary.

#include <array>
#include <cstdio>
#include <fstream>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "storage/store.h"
#include "tests/storage/fixture.h"
#include "tests/shell_command.h"
#include "tests/test_paths.h"

namespace egocap::storage {
namespace {

using ::testing::HasSubstr;
using testing::fresh_dir;

using Result = test::ShellResult;

Result run_cli(const std::string& args) {
  const std::string cmd = std::string(EGOCAP_CLI) + " " + args + "";
  return test::run_shell(cmd);
}

TEST(DbCli, MigrateThenInfo) {
  const auto dir = fresh_dir();
  const auto path = dir / "old.sqlite";
  {
    OpenOptions v1;
    v1.max_version = 1;
    Store old = Store::open(path, v1);
    testing::make_small_session(old, 4);
  }
  Result info = run_cli("db info --db " + path.string());
  ASSERT_EQ(info.exit_code, 0) << info.output;
  EXPECT_THAT(info.output, HasSubstr("schema version  1"));
  EXPECT_THAT(info.output, HasSubstr("egocap db migrate"));
  // info must not have migrated the file.
  OpenOptions ro;
  ro.read_only = true;
  EXPECT_EQ(Store::open(path, ro).schema_version(), 1);

  Result mig = run_cli("db migrate --db " + path.string());
  ASSERT_EQ(mig.exit_code, 0) << mig.output;
  const int latest = static_cast<int>(list_migrations(std::filesystem::path(EGOCAP_SCHEMA_DIR) / "sql").size());
  EXPECT_THAT(mig.output, HasSubstr(fmt::format("1 -> {}", latest)));

  Result js = run_cli("db info --json --db " + path.string());
  ASSERT_EQ(js.exit_code, 0) << js.output;
  const auto j = nlohmann::json::parse(js.output);
  EXPECT_EQ(j["schema_version"], latest);
  EXPECT_EQ(j["journal_mode"], "wal");
  EXPECT_EQ(j["row_counts"]["frames"], 8);
  EXPECT_EQ(j["row_counts"]["frame_images"], 24);
  EXPECT_EQ(j["row_counts"]["cameras"], 3);
  EXPECT_EQ(j["row_counts"]["labels_2d"], 0);
}

TEST(DbCli, BadFilesExitTwoWithOneLine) {
  const auto dir = fresh_dir();
  std::ofstream(dir / "notes.sqlite") << "these are my notes, not a database, but long enough to look like a header";
  Result r = run_cli("db info --db " + (dir / "notes.sqlite").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.output, HasSubstr((dir / "notes.sqlite").string() + ": not an SQLite database"));
  r = run_cli("db info --db " + (dir / "absent.sqlite").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.output, HasSubstr("no such database file"));
  r = run_cli("db migrate");
  EXPECT_EQ(r.exit_code, 2);
}

}  // namespace
}  // namespace egocap::storage
