#pragma once
// Internal to storage/: the Store's private state, shared by its .cpp files.

#include <filesystem>
#include <map>
#include <string>

#include "storage/sqlite_util.h"
#include "storage/store.h"

namespace egocap::storage {

namespace detail {
/// What a Store owns besides the connection. Free helpers take this.
struct StoreState {
  StatementCache cache;
  std::string db_name;                   ///< the file name, for messages
  std::filesystem::path migrations_dir;  ///< where open() found the migrations

  /// The jobs this Store runs (begin_or_resume_job until finish_job or the
  /// Store's end): job id -> the byte of the store's job-lock file it holds.
  /// The lock file's descriptor: -1 until the first job.
  std::map<int64_t, off_t> job_locks;
  int job_lock_fd = -1;

  StoreState() = default;
  StoreState(const StoreState&) = delete;
  StoreState& operator=(const StoreState&) = delete;
  ~StoreState();

  /// A cached statement for `sql`, reset when the returned Stmt dies.
  Stmt stmt(sqlite3* db, const std::string& sql, const std::string& what) {
    const std::string where = db_name + ": " + what;
    return Stmt(db, cache.get(db, sql, where), where);
  }
};
}  // namespace detail

struct Store::Impl : detail::StoreState {};

}  // namespace egocap::storage
