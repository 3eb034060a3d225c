#pragma once
// Internal to storage/: the Store's private state, shared by its .cpp files.

#include <filesystem>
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

  /// A cached statement for `sql`, reset when the returned Stmt dies.
  Stmt stmt(sqlite3* db, const std::string& sql, const std::string& what) {
    const std::string where = db_name + ": " + what;
    return Stmt(db, cache.get(db, sql, where), where);
  }
};
}  // namespace detail

struct Store::Impl : detail::StoreState {};

}  // namespace egocap::storage
