#pragma once
// Internal to storage/: thin RAII helpers over the SQLite C API. Not for the
// stages (they use storage/store.h).

#include <cmath>
#include <cstdint>
#include <string>
#include <string_view>
#include <unordered_map>

#include <sqlite3.h>

namespace egocap::storage::detail {

/// Throws the house error for an SQLite failure on `db` at `where` (the
/// database file and what was being done): constraint violations and "not a
/// database" are InputError (the data or the file is wrong), the rest JobError.
[[noreturn]] void throw_sqlite(sqlite3* db, int rc, const std::string& where);

/// Cache of prepared statements keyed by SQL text. Owns the statements
/// (finalized in clear() / the destructor).
class StatementCache {
 public:
  StatementCache() = default;
  StatementCache(const StatementCache&) = delete;
  StatementCache& operator=(const StatementCache&) = delete;
  ~StatementCache() { clear(); }

  /// The prepared statement for `sql` (prepared on first use with
  /// SQLITE_PREPARE_PERSISTENT). The caller resets it (see Stmt).
  sqlite3_stmt* get(sqlite3* db, const std::string& sql, const std::string& where);
  void clear();

 private:
  std::unordered_map<std::string, sqlite3_stmt*> stmts_;
};

/// A borrowed cached statement, reset and unbound on destruction so the next
/// user finds it clean. Bind with 1-based indices.
class Stmt {
 public:
  Stmt(sqlite3* db, sqlite3_stmt* s, std::string where) : db_(db), s_(s), where_(std::move(where)) {}
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  ~Stmt() {
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
  }

  sqlite3_stmt* get() const { return s_; }
  const std::string& where() const { return where_; }

  void bind(int i, int64_t v) { check(sqlite3_bind_int64(s_, i, v)); }
  void bind(int i, int v) { check(sqlite3_bind_int(s_, i, v)); }
  /// NaN binds as NULL (SQLite would do the same; explicit here).
  void bind(int i, double v) { check(std::isnan(v) ? sqlite3_bind_null(s_, i) : sqlite3_bind_double(s_, i, v)); }
  void bind(int i, std::string_view v) {
    check(sqlite3_bind_text(s_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT));
  }
  void bind(int i, const std::string& v) { bind(i, std::string_view(v)); }
  void bind(int i, const char* v) { bind(i, std::string_view(v)); }
  void bind_null(int i) { check(sqlite3_bind_null(s_, i)); }
  void bind_blob(int i, const void* data, int bytes) { check(sqlite3_bind_blob(s_, i, data, bytes, SQLITE_TRANSIENT)); }

  /// Steps once: true on a row, false when done; throws on error.
  bool step() {
    const int rc = sqlite3_step(s_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    throw_sqlite(db_, rc, where_);
  }
  /// Steps a statement that returns no rows (or ignores them) and resets it.
  void run() {
    while (step()) {
    }
    sqlite3_reset(s_);
  }
  void reset() {
    sqlite3_reset(s_);
  }

  int64_t col_int64(int i) const { return sqlite3_column_int64(s_, i); }
  int col_int(int i) const { return sqlite3_column_int(s_, i); }
  bool col_is_null(int i) const { return sqlite3_column_type(s_, i) == SQLITE_NULL; }
  /// NULL reads as NaN.
  double col_double(int i) const { return col_is_null(i) ? NAN : sqlite3_column_double(s_, i); }
  std::string col_text(int i) const {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(s_, i));
    return p ? std::string(p, static_cast<size_t>(sqlite3_column_bytes(s_, i))) : std::string();
  }

 private:
  void check(int rc) {
    if (rc != SQLITE_OK) throw_sqlite(db_, rc, where_ + " (bind)");
  }
  sqlite3* db_;
  sqlite3_stmt* s_;
  std::string where_;
};

/// Runs SQL text (possibly several statements) on `db`.
void exec(sqlite3* db, const std::string& sql, const std::string& where);

}  // namespace egocap::storage::detail
