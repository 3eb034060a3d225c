// The label store: connection set-up, migrations, transactions, info.
// Table reads and writes are in store_tables.cpp.

#include "storage/store.h"

#include <algorithm>
#include <array>
#include <fstream>
#include <mutex>
#include <regex>
#include <sstream>
#include <stdexcept>

#include "core/error.h"
#include "core/json_io.h"
#include "storage/sqlite_util.h"
#include "storage/store_impl.h"

namespace egocap::storage {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------
// detail

namespace detail {

void throw_sqlite(sqlite3* db, int rc, const std::string& where) {
  const int primary = rc & 0xff;
  const std::string msg = db ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
  const std::string text = where + ": " + msg;
  switch (primary) {
    case SQLITE_CONSTRAINT:
    case SQLITE_NOTADB:
    case SQLITE_MISMATCH:
    case SQLITE_RANGE:
      throw InputError(text);
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
      throw JobError(text + " (another process holds the database lock; retry when it has finished)");
    default:
      throw JobError(text);
  }
}

sqlite3_stmt* StatementCache::get(sqlite3* db, const std::string& sql, const std::string& where) {
  auto it = stmts_.find(sql);
  if (it != stmts_.end()) return it->second;
  sqlite3_stmt* s = nullptr;
  const int rc = sqlite3_prepare_v3(db, sql.c_str(), static_cast<int>(sql.size() + 1),
                                    SQLITE_PREPARE_PERSISTENT, &s, nullptr);
  if (rc != SQLITE_OK) throw_sqlite(db, rc, where + " (prepare)");
  stmts_.emplace(sql, s);
  return s;
}

void StatementCache::clear() {
  for (auto& [sql, s] : stmts_) sqlite3_finalize(s);
  stmts_.clear();
}

void exec(sqlite3* db, const std::string& sql, const std::string& where) {
  char* err = nullptr;
  const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err);
  if (rc != SQLITE_OK) {
    std::string msg = err ? err : sqlite3_errstr(rc);
    sqlite3_free(err);
    // Report with the message exec gave (errmsg may already be reset).
    const int primary = rc & 0xff;
    if (primary == SQLITE_CONSTRAINT || primary == SQLITE_NOTADB) throw InputError(where + ": " + msg);
    if (primary == SQLITE_BUSY || primary == SQLITE_LOCKED)
      throw JobError(where + ": " + msg + " (another process holds the database lock)");
    throw JobError(where + ": " + msg);
  }
}

}  // namespace detail

// ---------------------------------------------------------------------------
// migrations

std::vector<Migration> list_migrations(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec))
    throw_input_error(dir.string(), "migrations folder not found (expected NNNN_<name>.sql files)");
  static const std::regex kName(R"(^([0-9]{4})_([A-Za-z0-9_]+)\.sql$)");
  std::vector<Migration> out;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string fname = entry.path().filename().string();
    std::smatch m;
    if (!entry.is_regular_file() || !std::regex_match(fname, m, kName)) continue;
    out.push_back({std::stoi(m[1].str()), m[2].str(), entry.path()});
  }
  std::sort(out.begin(), out.end(), [](const Migration& a, const Migration& b) { return a.version < b.version; });
  if (out.empty()) throw_input_error(dir.string(), "no migrations (expected NNNN_<name>.sql files)");
  for (size_t i = 0; i < out.size(); ++i) {
    if (out[i].version != static_cast<int>(i) + 1)
      throw_input_error(out[i].file.string(), "migration version {} out of sequence (expected {}: versions "
                        "are contiguous from 0001, one file each)", out[i].version, i + 1);
  }
  return out;
}

namespace {

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw_input_error(p.string(), "cannot read migration file");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

int user_version(sqlite3* db, const std::string& where) {
  sqlite3_stmt* s = nullptr;
  int rc = sqlite3_prepare_v2(db, "PRAGMA user_version", -1, &s, nullptr);
  if (rc != SQLITE_OK) detail::throw_sqlite(db, rc, where);
  rc = sqlite3_step(s);
  if (rc != SQLITE_ROW) {
    sqlite3_finalize(s);
    detail::throw_sqlite(db, rc, where);
  }
  const int v = sqlite3_column_int(s, 0);
  sqlite3_finalize(s);
  return v;
}

std::string pragma_text(sqlite3* db, const std::string& sql, const std::string& where) {
  sqlite3_stmt* s = nullptr;
  int rc = sqlite3_prepare_v2(db, sql.c_str(), -1, &s, nullptr);
  if (rc != SQLITE_OK) detail::throw_sqlite(db, rc, where);
  rc = sqlite3_step(s);
  std::string out;
  if (rc == SQLITE_ROW) {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
    out = p ? p : "";
  } else if (rc != SQLITE_DONE) {
    sqlite3_finalize(s);
    detail::throw_sqlite(db, rc, where);
  }
  sqlite3_finalize(s);
  return out;
}

/// Applies migrations (version, target] each in its own IMMEDIATE transaction;
/// re-reads the version under the lock so two processes never both apply one.
int apply_migrations(sqlite3* db, const std::string& db_name, const std::vector<Migration>& migrations,
                     int target) {
  int applied = 0;
  for (const auto& m : migrations) {
    if (m.version > target) break;
    const std::string sql = read_text(m.file);
    detail::exec(db, "BEGIN IMMEDIATE", db_name + ": migrating");
    try {
      if (user_version(db, db_name) >= m.version) {
        detail::exec(db, "COMMIT", db_name);
        continue;
      }
      try {
        detail::exec(db, sql, m.file.string());
      } catch (const Error& e) {
        throw JobError(db_name + ": migration " + m.file.filename().string() + " failed: " + e.what());
      }
      sqlite3_stmt* s = nullptr;
      int rc = sqlite3_prepare_v2(db, "INSERT INTO schema_migrations(version, name) VALUES (?, ?)", -1, &s, nullptr);
      if (rc != SQLITE_OK) detail::throw_sqlite(db, rc, db_name + ": recording migration");
      sqlite3_bind_int(s, 1, m.version);
      sqlite3_bind_text(s, 2, m.name.c_str(), -1, SQLITE_TRANSIENT);
      rc = sqlite3_step(s);
      sqlite3_finalize(s);
      if (rc != SQLITE_DONE) detail::throw_sqlite(db, rc, db_name + ": recording migration");
      detail::exec(db, "PRAGMA user_version = " + std::to_string(m.version), db_name);
      detail::exec(db, "COMMIT", db_name + ": committing migration " + m.file.filename().string());
      ++applied;
    } catch (...) {
      if (!sqlite3_get_autocommit(db)) sqlite3_exec(db, "ROLLBACK", nullptr, nullptr, nullptr);
      throw;
    }
  }
  return applied;
}

}  // namespace

// ---------------------------------------------------------------------------
// Store

Store::Store(fs::path path, sqlite3* db, std::unique_ptr<Impl> impl)
    : db_(db), path_(std::move(path)), impl_(std::move(impl)) {}

Store::Store(Store&& o) noexcept
    : db_(std::exchange(o.db_, nullptr)),
      path_(std::move(o.path_)),
      supported_version_(o.supported_version_),
      schema_version_(o.schema_version_),
      tx_depth_(std::exchange(o.tx_depth_, 0)),
      impl_(std::move(o.impl_)) {}

Store& Store::operator=(Store&& o) noexcept {
  if (this != &o) {
    if (impl_) impl_->cache.clear();
    if (db_) sqlite3_close_v2(db_);
    db_ = std::exchange(o.db_, nullptr);
    path_ = std::move(o.path_);
    supported_version_ = o.supported_version_;
    schema_version_ = o.schema_version_;
    tx_depth_ = std::exchange(o.tx_depth_, 0);
    impl_ = std::move(o.impl_);
  }
  return *this;
}

Store::~Store() {
  if (impl_) impl_->cache.clear();
  // close_v2: if a Label2dReader still holds a statement the connection closes
  // when that statement is finalized.
  if (db_) sqlite3_close_v2(db_);
}

Store Store::open(const fs::path& path, const OpenOptions& options) {
  const std::string name = path.string();
  std::error_code ec;
  const bool exists = fs::exists(path, ec);
  if (!exists && (options.read_only || !options.create_if_missing))
    throw_input_error(name, "no such database file");
  if (exists && fs::is_directory(path, ec)) throw_input_error(name, "is a directory, expected an SQLite database file");

  const fs::path mig_dir = options.migrations_dir.empty() ? schema_dir() / "sql" : options.migrations_dir;
  const std::vector<Migration> migrations = list_migrations(mig_dir);
  int supported = migrations.back().version;
  if (options.max_version > 0) supported = std::min(supported, options.max_version);

  // SQLite's memory statistics (sqlite3_memory_used, which nothing here reads)
  // take a global mutex around every allocation; off, the label insert runs
  // ~5 % faster (bench/store.cpp). Process-wide and only before SQLite
  // initialises: once, before the first connection.
  static std::once_flag sqlite_configured;
  std::call_once(sqlite_configured, [] { sqlite3_config(SQLITE_CONFIG_MEMSTATUS, 0); });
  sqlite3* db = nullptr;
  // NOMUTEX: a Store is one connection used by one thread at a time (store.h),
  // which is SQLite's multi-thread mode; the serialized mode's per-call
  // connection mutex (every bind of a 512-parameter insert) is not needed.
  const int flags = (options.read_only ? SQLITE_OPEN_READONLY : (SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE)) |
                    SQLITE_OPEN_NOMUTEX;
  int rc = sqlite3_open_v2(name.c_str(), &db, flags, nullptr);
  if (rc != SQLITE_OK) {
    const std::string msg = db ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
    sqlite3_close_v2(db);
    throw_input_error(name, "cannot open database: {}", msg);
  }
  auto impl = std::make_unique<Impl>();
  impl->db_name = name;
  impl->migrations_dir = mig_dir;
  Store store(path, db, std::move(impl));
  store.supported_version_ = supported;
  sqlite3_extended_result_codes(db, 1);
  sqlite3_busy_timeout(db, options.busy_timeout_ms);

  // The first real read tells whether this is an SQLite file at all (open()
  // is lazy and accepts anything).
  int64_t page_count = 0;
  {
    sqlite3_stmt* s = nullptr;
    rc = sqlite3_prepare_v2(db, "SELECT count(*) FROM sqlite_schema", -1, &s, nullptr);
    if (rc == SQLITE_OK) rc = sqlite3_step(s);
    if (rc == SQLITE_ROW) rc = SQLITE_OK;
    sqlite3_finalize(s);
    if ((rc & 0xff) == SQLITE_NOTADB)
      throw_input_error(name, "not an SQLite database (SQLite says: file is not a database)");
    if (rc != SQLITE_OK) detail::throw_sqlite(db, rc, name + ": reading the schema");
    page_count = std::stoll(pragma_text(db, "PRAGMA page_count", name));
  }

  if (!options.read_only) {
    // A new file: pick the page size before WAL fixes it. 16 KiB pages halve
    // the B-tree depth and interior-page work of the labels table compared
    // with the 4 KiB default (measured in bench/store.cpp).
    if (page_count == 0) detail::exec(db, "PRAGMA page_size = 16384", name);
    const std::string mode = pragma_text(db, "PRAGMA journal_mode = WAL", name);
    if (mode != "wal") throw_input_error(name, "cannot switch to WAL journal mode (got '{}')", mode);
  }
  // synchronous = FULL, deliberately (STYLE.md: labels are the product; they
  // cannot be recomputed cheaply once the mocap session is over). In WAL mode
  // NORMAL keeps the file consistent but can lose the last committed
  // transactions on power loss; FULL fsyncs the WAL at every commit, so a batch
  // that returned is on disk. Writers batch thousands of rows per transaction,
  // so the fsync is paid once per batch, not per row.
  detail::exec(db,
               "PRAGMA synchronous = FULL;"
               "PRAGMA foreign_keys = ON;"
               "PRAGMA temp_store = MEMORY;"
               "PRAGMA cache_size = -65536;",  // 64 MiB page cache
               name);
  // A read-only store refuses writes twice: the connection's SQLITE_OPEN_READONLY
  // (the URI's mode=ro) and query_only, which makes any write statement an error.
  if (options.read_only) detail::exec(db, "PRAGMA query_only = 1", name);
  if (pragma_text(db, "PRAGMA foreign_keys", name) != "1")
    throw JobError(name + ": SQLite refused to enable foreign keys (built with SQLITE_OMIT_FOREIGN_KEY?)");

  const int version = user_version(db, name);
  if (version > supported)
    throw_input_error(name, "database schema version {} is newer than this egocap supports (version {}); "
                      "use a newer egocap", version, supported);
  if (version < supported && !options.read_only) {
    if (!options.migrate)
      throw_input_error(name, "database schema version {} is older than the supported version {}; "
                        "run `egocap db migrate --db {}`", version, supported, name);
    apply_migrations(db, name, migrations, supported);
  }
  store.schema_version_ = user_version(db, name);
  return store;
}

int Store::schema_version() const { return user_version(db_, impl_->db_name); }

int Store::migrate() {
  if (tx_depth_ > 0) throw std::logic_error("Store::migrate inside a transaction");
  const auto migrations = list_migrations(impl_->migrations_dir);
  const int applied = apply_migrations(db_, impl_->db_name, migrations, supported_version_);
  schema_version_ = user_version(db_, impl_->db_name);
  return applied;
}

StoreInfo Store::info() const {
  StoreInfo info;
  info.path = path_;
  info.schema_version = schema_version();
  info.supported_version = supported_version_;
  info.journal_mode = pragma_text(db_, "PRAGMA journal_mode", impl_->db_name);
  info.page_size = std::stoll(pragma_text(db_, "PRAGMA page_size", impl_->db_name));
  std::vector<std::string> tables;
  {
    auto s = impl_->stmt(db_,
                         "SELECT name FROM sqlite_schema WHERE type = 'table' AND name NOT LIKE 'sqlite_%' "
                         "ORDER BY rowid",
                         "listing tables");
    while (s.step()) tables.push_back(s.col_text(0));
  }
  for (const auto& t : tables) {
    // Table names come from sqlite_schema; quote them anyway.
    std::string quoted = "\"";
    for (char c : t) quoted += (c == '"') ? std::string("\"\"") : std::string(1, c);
    quoted += "\"";
    auto s = impl_->stmt(db_, "SELECT count(*) FROM " + quoted, "counting " + t);
    s.step();
    info.row_counts.emplace_back(t, s.col_int64(0));
  }
  return info;
}

void Store::exec(const std::string& sql) { detail::exec(db_, sql, impl_->db_name); }

Transaction Store::transaction() { return Transaction(*this); }

// ---------------------------------------------------------------------------
// Transaction

Transaction::Transaction(Store& store) : store_(&store), depth_(store.tx_depth_ + 1) {
  if (depth_ == 1)
    detail::exec(store.db_, "BEGIN IMMEDIATE", store.impl_->db_name + ": begin transaction");
  else
    detail::exec(store.db_, "SAVEPOINT sp" + std::to_string(depth_), store.impl_->db_name + ": savepoint");
  store.tx_depth_ = depth_;
}

Transaction::Transaction(Transaction&& o) noexcept
    : store_(std::exchange(o.store_, nullptr)), depth_(o.depth_) {}

Transaction::~Transaction() {
  if (store_) {
    try {
      rollback();
    } catch (...) {
      // A destructor must not throw; the connection already rolled back if
      // the failure was fatal (SQLite does on I/O errors).
    }
  }
}

void Transaction::commit() {
  if (!store_) throw std::logic_error("Transaction::commit: not active");
  if (store_->tx_depth_ != depth_) throw std::logic_error("Transaction::commit: an inner transaction is still open");
  Store* s = store_;
  const std::string where = s->impl_->db_name + ": commit";
  if (depth_ == 1) {
    detail::exec(s->db_, "COMMIT", where);  // on failure the transaction stays open; the destructor rolls back
  } else {
    detail::exec(s->db_, "RELEASE sp" + std::to_string(depth_), where);
  }
  s->tx_depth_ = depth_ - 1;
  store_ = nullptr;
}

void Transaction::rollback() {
  if (!store_) return;
  Store* s = store_;
  store_ = nullptr;
  s->tx_depth_ = depth_ - 1;
  if (depth_ == 1) {
    if (!sqlite3_get_autocommit(s->db_)) detail::exec(s->db_, "ROLLBACK", s->impl_->db_name + ": rollback");
  } else {
    const std::string sp = "sp" + std::to_string(depth_);
    detail::exec(s->db_, "ROLLBACK TO " + sp + "; RELEASE " + sp, s->impl_->db_name + ": rollback");
  }
}

}  // namespace egocap::storage

namespace egocap::storage {

std::string format_info(const StoreInfo& info) {
  std::string out;
  out += fmt::format("database        {}\n", info.path.string());
  out += fmt::format("schema version  {} (this egocap supports {}{})\n", info.schema_version, info.supported_version,
                     info.schema_version < info.supported_version ? "; run `egocap db migrate`" : "");
  out += fmt::format("journal mode    {}\n", info.journal_mode);
  out += fmt::format("page size       {} bytes\n", info.page_size);
  out += "rows\n";
  size_t width = 0;
  for (const auto& [t, n] : info.row_counts) width = std::max(width, t.size());
  for (const auto& [t, n] : info.row_counts) out += fmt::format("  {:<{}}  {}\n", t, width, n);
  return out;
}

nlohmann::json info_to_json(const StoreInfo& info) {
  nlohmann::json counts = nlohmann::json::object();
  for (const auto& [t, n] : info.row_counts) counts[t] = n;
  return {{"path", info.path.string()},       {"schema_version", info.schema_version},
          {"supported_version", info.supported_version}, {"journal_mode", info.journal_mode},
          {"page_size", info.page_size},      {"row_counts", counts}};
}

}  // namespace egocap::storage
