#pragma once
// The end-to-end tests' view of a store and of the CLI (tests/e2e): run
// `egocap` as a child process, read a job's cursor without waiting for a
// writer, PRAGMA integrity_check, an ordered dump of every table, a
// page-for-page copy. SQLite itself reads the store here, not storage/, so a
// fault of the store's code cannot hide in the check.
//
// The dump leaves out only the columns that hold wall-clock times:
// schema_migrations.applied_at, sessions.created_at, jobs.started_at and
// jobs.updated_at (SQLite's strftime('now') when the row was written). Row ids
// stay in: a resumed job must not leave rows behind that renumber the others.
#include <gtest/gtest.h>

#include <cerrno>
#include <filesystem>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <fcntl.h>
#include <spawn.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fmt/format.h>

#include "tests/capture/synth_util.h"
#include "tests/test_paths.h"

extern char** environ;

namespace egocap::test::e2e {

namespace fs = std::filesystem;

// --- running the CLI ---------------------------------------------------------

inline pid_t spawn_cli(const std::vector<std::string>& args, const fs::path& log) {
  std::vector<std::string> argv_s = {EGOCAP_CLI, "--quiet"};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, EGOCAP_CLI, &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  return rc == 0 ? pid : -1;
}

/// Runs the CLI to its end; its exit code (-1 when it did not exit normally).
inline int run_cli(const std::vector<std::string>& args, const fs::path& log) {
  const pid_t pid = spawn_cli(args, log);
  if (pid < 0) return -1;
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// --- reading the store with SQLite itself -------------------------------------

struct Db {
  sqlite3* h = nullptr;
  Db(const fs::path& p, int flags) {
    if (sqlite3_open_v2(p.c_str(), &h, flags, nullptr) != SQLITE_OK) {
      sqlite3_close(h);
      h = nullptr;
    }
  }
  ~Db() { sqlite3_close(h); }
  Db(const Db&) = delete;
  Db& operator=(const Db&) = delete;
};

/// The cursor and status of the job whose name starts with `prefix`; nullopt
/// when there is none yet or the store is busy (the child may be stopped
/// holding a lock: never wait for it).
struct JobState {
  int64_t cursor = 0;
  std::string status;
};
inline std::optional<JobState> job_state(sqlite3* h, const std::string& prefix) {
  sqlite3_stmt* s = nullptr;
  if (!h) return std::nullopt;
  if (sqlite3_prepare_v2(h, "SELECT cursor, status FROM jobs WHERE substr(name, 1, length(?1)) = ?1", -1, &s,
                         nullptr) != SQLITE_OK)
    return std::nullopt;
  sqlite3_bind_text(s, 1, prefix.c_str(), -1, SQLITE_TRANSIENT);
  std::optional<JobState> out;
  if (sqlite3_step(s) == SQLITE_ROW)
    out = JobState{sqlite3_column_int64(s, 0), reinterpret_cast<const char*>(sqlite3_column_text(s, 1))};
  sqlite3_finalize(s);
  return out;
}
inline std::optional<JobState> job_state(const fs::path& db, const std::string& prefix) {
  if (!fs::exists(db)) return std::nullopt;
  Db d(db, SQLITE_OPEN_READONLY);
  return job_state(d.h, prefix);
}

inline std::string integrity_check(const fs::path& db) {
  Db d(db, SQLITE_OPEN_READWRITE);  // read-write: opening recovers the killed writer's WAL
  if (!d.h) return "cannot open " + db.string();
  sqlite3_stmt* s = nullptr;
  std::string out;
  if (sqlite3_prepare_v2(d.h, "PRAGMA integrity_check", -1, &s, nullptr) != SQLITE_OK) return sqlite3_errmsg(d.h);
  while (sqlite3_step(s) == SQLITE_ROW) out += reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
  sqlite3_finalize(s);
  return out;
}

inline std::vector<std::vector<std::string>> query(sqlite3* h, const std::string& sql) {
  std::vector<std::vector<std::string>> rows;
  sqlite3_stmt* s = nullptr;
  if (sqlite3_prepare_v2(h, sql.c_str(), -1, &s, nullptr) != SQLITE_OK) {
    ADD_FAILURE() << sql << ": " << sqlite3_errmsg(h);
    return rows;
  }
  while (sqlite3_step(s) == SQLITE_ROW) {
    std::vector<std::string> row;
    for (int c = 0; c < sqlite3_column_count(s); ++c) {
      switch (sqlite3_column_type(s, c)) {
        case SQLITE_NULL: row.push_back("NULL"); break;
        case SQLITE_INTEGER: row.push_back(std::to_string(sqlite3_column_int64(s, c))); break;
        case SQLITE_FLOAT: row.push_back(fmt::format("{:a}", sqlite3_column_double(s, c))); break;  // exact bits
        case SQLITE_BLOB: {
          const auto* p = static_cast<const unsigned char*>(sqlite3_column_blob(s, c));
          std::string hex = "x'";
          for (int k = 0; k < sqlite3_column_bytes(s, c); ++k) hex += fmt::format("{:02x}", p[k]);
          row.push_back(hex + "'");
          break;
        }
        default: row.push_back(fmt::format("'{}'", reinterpret_cast<const char*>(sqlite3_column_text(s, c))));
      }
    }
    rows.push_back(std::move(row));
  }
  sqlite3_finalize(s);
  return rows;
}

/// Columns left out of the dump: wall-clock times (see the top).
inline const std::set<std::string> kTimeColumns = {"schema_migrations.applied_at", "sessions.created_at", "jobs.started_at",
                                            "jobs.updated_at"};

/// The store as lines "<table> <row>", every table's rows ordered by its key
/// (then by every column), the schema and user_version first.
inline std::vector<std::string> dump_store(const fs::path& db) {
  std::vector<std::string> out;
  Db d(db, SQLITE_OPEN_READONLY);
  if (!d.h) {
    ADD_FAILURE() << "cannot open " << db;
    return out;
  }
  for (const auto& r : query(d.h, "PRAGMA user_version")) out.push_back("user_version " + r.at(0));
  for (const auto& r : query(d.h, "SELECT type, name, sql FROM sqlite_schema ORDER BY type, name"))
    out.push_back("schema " + r.at(0) + " " + r.at(1) + " " + r.at(2));
  for (const auto& t : query(d.h, "SELECT name FROM sqlite_schema WHERE type = 'table' ORDER BY name")) {
    const std::string table = t.at(0).substr(1, t.at(0).size() - 2);
    std::vector<std::string> cols;
    std::map<int, std::string> key;
    for (const auto& c : query(d.h, fmt::format("PRAGMA table_info(\"{}\")", table))) {
      const std::string name = c.at(1).substr(1, c.at(1).size() - 2);
      if (kTimeColumns.count(table + "." + name)) continue;
      cols.push_back('"' + name + '"');
      if (c.at(5) != "0") key[std::stoi(c.at(5))] = '"' + name + '"';
    }
    std::string order;
    for (const auto& [k, name] : key) order += name + ", ";
    for (size_t i = 0; i < cols.size(); ++i) order += std::to_string(i + 1) + (i + 1 < cols.size() ? ", " : "");
    std::string list;
    for (size_t i = 0; i < cols.size(); ++i) list += cols[i] + (i + 1 < cols.size() ? ", " : "");
    for (const auto& r : query(d.h, fmt::format("SELECT {} FROM \"{}\" ORDER BY {}", list, table, order))) {
      std::string line = table;
      for (const auto& v : r) line += " " + v;
      out.push_back(std::move(line));
    }
  }
  return out;
}

/// Lines of `a` and `b` that differ (first `max` of them), for the failure message.
inline std::string diff_lines(const std::vector<std::string>& a, const std::vector<std::string>& b, size_t max = 12) {
  std::string out;
  size_t shown = 0, differing = 0;
  for (size_t i = 0; i < std::max(a.size(), b.size()); ++i) {
    const std::string x = i < a.size() ? a[i] : "<none>", y = i < b.size() ? b[i] : "<none>";
    if (x == y) continue;
    ++differing;
    if (shown++ < max) out += fmt::format("  reference: {}\n  compared:  {}\n", x, y);
  }
  return fmt::format("{} of {} / {} lines differ\n{}", differing, a.size(), b.size(), out);
}

/// Every regular file under `dir`: relative path -> bytes.
inline std::map<std::string, std::string> read_tree(const fs::path& dir) {
  std::map<std::string, std::string> out;
  if (!fs::exists(dir)) return out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) out[e.path().lexically_relative(dir).generic_string()] = test::read_text(e.path());
  return out;
}

/// A page-for-page copy of a closed store (SQLite's backup API: the WAL a
/// closed store may keep beside it is part of what it copies).
inline void copy_store(const fs::path& from, const fs::path& to) {
  for (const char* ext : {"", "-wal", "-shm", "-journal"}) fs::remove(to.string() + ext);
  Db src(from, SQLITE_OPEN_READONLY), dst(to, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  ASSERT_TRUE(src.h && dst.h) << from << " -> " << to;
  sqlite3_backup* b = sqlite3_backup_init(dst.h, "main", src.h, "main");
  ASSERT_NE(b, nullptr) << sqlite3_errmsg(dst.h);
  EXPECT_EQ(sqlite3_backup_step(b, -1), SQLITE_DONE) << from;
  EXPECT_EQ(sqlite3_backup_finish(b), SQLITE_OK) << sqlite3_errmsg(dst.h);
}

}  // namespace egocap::test::e2e
