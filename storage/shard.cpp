#include "storage/shard.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <set>
#include <system_error>

#include <fmt/format.h>
#include <sqlite3.h>

#include "core/error.h"
#include "core/progress.h"
#include "storage/sqlite_util.h"

namespace egocap::storage {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr const char* kMarkerPrefix = "shard ";

std::string marker_name(const std::string& stage, const ShardSpec& spec) {
  return fmt::format("{}{} {}", kMarkerPrefix, stage, spec.text());
}

// --- raw SQLite, for the copy and the merge ----------------------------------

struct Connection {
  sqlite3* db = nullptr;
  std::string where;
  Connection(const fs::path& path, int flags, std::string what) : where(std::move(what)) {
    const int rc = sqlite3_open_v2(path.c_str(), &db, flags, nullptr);
    if (rc != SQLITE_OK) {
      const std::string msg = db ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
      sqlite3_close(db);
      db = nullptr;
      throw_input_error(path.string(), "cannot open the store: {}", msg);
    }
    sqlite3_busy_timeout(db, 10000);
  }
  ~Connection() { sqlite3_close(db); }
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  void exec(const std::string& sql) {
    char* err = nullptr;
    const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err);
    if (rc != SQLITE_OK) {
      const std::string msg = err ? err : sqlite3_errstr(rc);
      sqlite3_free(err);
      if (rc == SQLITE_CONSTRAINT || (rc & 0xff) == SQLITE_CONSTRAINT)
        throw InputError(fmt::format("{}: {}", where, msg));
      throw JobError(fmt::format("{}: {} (while running: {})", where, msg, sql.substr(0, 200)));
    }
  }
  /// Rows of `sql` as text (NULL as nullopt).
  std::vector<std::vector<std::optional<std::string>>> rows(const std::string& sql) {
    sqlite3_stmt* s = nullptr;
    if (const int rc = sqlite3_prepare_v2(db, sql.c_str(), -1, &s, nullptr); rc != SQLITE_OK)
      detail::throw_sqlite(db, rc, where);
    std::vector<std::vector<std::optional<std::string>>> out;
    int rc = 0;
    while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
      std::vector<std::optional<std::string>> row;
      for (int c = 0; c < sqlite3_column_count(s); ++c)
        if (sqlite3_column_type(s, c) == SQLITE_NULL) row.emplace_back();
        else row.emplace_back(reinterpret_cast<const char*>(sqlite3_column_text(s, c)));
      out.push_back(std::move(row));
    }
    sqlite3_finalize(s);
    if (rc != SQLITE_DONE) detail::throw_sqlite(db, rc, where);
    return out;
  }
  int64_t number(const std::string& sql) {
    const auto r = rows(sql);
    return r.empty() || r[0].empty() || !r[0][0] ? 0 : std::stoll(*r[0][0]);
  }
};

std::string quoted(const std::string& s) {
  std::string out = "'";
  for (const char c : s) out += c == '\'' ? std::string("''") : std::string(1, c);
  return out + "'";
}
std::string ident(const std::string& s) { return '"' + s + '"'; }


/// Renames a closed store (and its job-lock companion's absence) into place.
void rename_store(const fs::path& from, const fs::path& to) {
  std::error_code ec;
  for (const char* suffix : {"-wal", "-shm", "-journal"}) fs::remove(to.string() + suffix, ec);
  fs::rename(from, to, ec);
  if (ec) throw JobError(fmt::format("{}: cannot rename {} into place: {}", to.string(), from.string(), ec.message()));
  fs::remove(from.string() + "-jobs.lock", ec);
}

struct Marker {
  fs::path file;
  std::string stage;
  ShardSpec spec;
  fs::path input;
  bool done = false;
};

Marker read_marker(const fs::path& shard) {
  if (!fs::is_regular_file(shard)) throw_input_error(shard.string(), "no such shard store");
  Connection c(shard, SQLITE_OPEN_READONLY, shard.string());
  std::vector<std::vector<std::optional<std::string>>> r;
  try {
    r = c.rows(fmt::format("SELECT name, params_json, status FROM jobs WHERE substr(name, 1, {}) = {} ORDER BY id",
                           std::string(kMarkerPrefix).size(), quoted(kMarkerPrefix)));
  } catch (const Error& e) {
    throw_input_error(shard.string(), "not a label store ({})", e.what());
  }
  if (r.empty())
    throw_input_error(shard.string(), "not a shard store (no 'shard <stage> I/N' job: made by --shard-db?)");
  if (r.size() > 1) throw_input_error(shard.string(), "holds {} shard markers; expected one", r.size());
  const json p = json::parse(r[0][1].value_or("{}"));
  Marker m;
  m.file = shard;
  m.stage = p.at("stage").get<std::string>();
  m.spec.index = p.at("index").get<int>();
  m.spec.count = p.at("count").get<int>();
  m.spec.chunk_frames = p.at("chunk_frames").get<int64_t>();
  m.input = p.at("input").get<std::string>();
  m.done = r[0][2].value_or("") == "done";
  return m;
}

struct Column {
  std::string name;
  int pk = 0;  ///< 1-based position in the primary key, 0 if not in it
};

std::vector<Column> columns_of(Connection& c, const std::string& schema, const std::string& table) {
  std::vector<Column> out;
  for (const auto& r : c.rows(fmt::format("PRAGMA {}.table_xinfo({})", schema, ident(table))))
    if (r.at(6).value_or("0") == "0")  // hidden 0: stored columns (generated ones are 2 and 3)
      out.push_back({r.at(1).value_or(""), std::stoi(r.at(5).value_or("0"))});
  return out;
}

std::string column_list(const std::vector<Column>& cols, const std::string& prefix = "") {
  std::string s;
  for (size_t i = 0; i < cols.size(); ++i) s += (i ? ", " : "") + prefix + ident(cols[i].name);
  return s;
}

/// "a.k1 IS b.k1 AND ..." over the columns (all, or the key's).
std::string same(const std::vector<Column>& cols, const std::string& a, const std::string& b, bool key_only) {
  std::string s;
  for (const auto& c : cols) {
    if (key_only && c.pk == 0) continue;
    // Keys with =, which an index serves; whole rows with IS, which matches NULLs.
    s += (s.empty() ? "" : " AND ") + fmt::format("{}.{} {} {}.{}", a, ident(c.name), key_only ? "=" : "IS", b,
                                                  ident(c.name));
  }
  return s.empty() ? "1" : s;
}

/// "<column> IN temp.shard_frames" for a table keyed by frame (its frame_id or
/// source_frame_id column; frames' own id), empty for the others.
std::string own_frames(const std::string& table, const std::vector<Column>& cols) {
  for (const auto& col : cols)
    if (col.name == "frame_id" || col.name == "source_frame_id" || (table == "frames" && col.name == "id"))
      return ident(col.name) + " IN temp.shard_frames";
  return {};
}

// Tables a stage appends to under a fresh integer id: their rows are appended,
// renumbered, in shard order. jobs is handled on its own.
const std::set<std::string> kAppendedTables = {"samples", "qc_results"};

}  // namespace

void backup_store(const fs::path& from, const fs::path& to) {
  Connection src(from, SQLITE_OPEN_READONLY, from.string());
  std::error_code ec;
  fs::remove(to, ec);
  Connection dst(to, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, to.string());
  sqlite3_backup* b = sqlite3_backup_init(dst.db, "main", src.db, "main");
  if (!b) throw JobError(fmt::format("{}: copying {}: {}", to.string(), from.string(), sqlite3_errmsg(dst.db)));
  int rc = 0;
  while ((rc = sqlite3_backup_step(b, 1024)) == SQLITE_OK || rc == SQLITE_BUSY || rc == SQLITE_LOCKED)
    if (rc != SQLITE_OK) sqlite3_sleep(20);
  sqlite3_backup_finish(b);
  if (rc != SQLITE_DONE)
    throw JobError(fmt::format("{}: copying {}: {}", to.string(), from.string(), sqlite3_errstr(rc)));
}

void remove_store_files(const fs::path& p) {
  std::error_code ec;
  for (const char* suffix : {"", "-wal", "-shm", "-journal", "-jobs.lock"}) fs::remove(p.string() + suffix, ec);
}

// ---------------------------------------------------------------------------

ShardSpec ShardSpec::parse(const std::string& text, int64_t chunk_frames, const std::string& where) {
  ShardSpec s;
  int consumed = 0;
  if (std::sscanf(text.c_str(), "%d/%d%n", &s.index, &s.count, &consumed) != 2 ||
      consumed != static_cast<int>(text.size()))
    throw_input_error(where, "expected I/N (this task's shard of N, 1-based), got '{}'", text);
  if (s.count < 1 || s.index < 1 || s.index > s.count)
    throw_input_error(where, "shard {} of {}: expected 1 <= I <= N", s.index, s.count);
  if (chunk_frames < 1) throw_input_error("--chunk-frames", "expected a chunk of at least 1 frame, got {}", chunk_frames);
  s.chunk_frames = chunk_frames;
  return s;
}

std::string ShardSpec::text() const { return fmt::format("{}/{}", index, count); }

FrameRange ShardSlice::range_of(SequenceId sequence) const {
  const auto it = ranges.find(sequence.value);
  return it == ranges.end() ? FrameRange{} : it->second;
}

std::string ShardSlice::job_name(const std::string& job) const { return fmt::format("{} [shard {}]", job, spec.text()); }

json ShardSlice::job_params(json params, const std::string& job, const FrameRange& range, int64_t end_cursor) const {
  params["shard"] = {{"index", spec.index},       {"count", spec.count},        {"chunk_frames", spec.chunk_frames},
                     {"first_frame", range.begin}, {"end_frame", range.end},    {"job", job},
                     {"end_cursor", end_cursor}};
  return params;
}

std::map<int64_t, FrameRange> shard_frame_ranges(const Store& store, const ShardSpec& spec) {
  struct Chunk {
    int64_t sequence, begin, end;
  };
  std::vector<Chunk> chunks;
  std::map<int64_t, FrameRange> out;
  for (const auto& ses : store.sessions())
    for (const auto& q : store.sequences(ses.id)) {
      out[q.id.value] = {};
      for (int64_t b = 0; b < q.row.num_frames; b += spec.chunk_frames)
        chunks.push_back({q.id.value, b, std::min<int64_t>(q.row.num_frames, b + spec.chunk_frames)});
    }
  const auto u = static_cast<int64_t>(chunks.size());
  const int64_t first = u * (spec.index - 1) / spec.count, last = u * spec.index / spec.count;
  for (int64_t k = first; k < last; ++k) {
    FrameRange& r = out[chunks[k].sequence];
    if (r.empty()) r = {chunks[k].begin, chunks[k].end};
    else r.end = chunks[k].end;
  }
  return out;
}

ShardSlice prepare_shard_store(const fs::path& input_db, const fs::path& shard_db, const std::string& stage,
                               const ShardSpec& spec) {
  const fs::path input = fs::absolute(input_db).lexically_normal();
  if (fs::absolute(shard_db).lexically_normal() == input)
    throw_input_error("--shard-db", "the shard store must be another file than --db ({})", input.string());
  const json marker = {{"stage", stage},
                       {"index", spec.index},
                       {"count", spec.count},
                       {"chunk_frames", spec.chunk_frames},
                       {"input", input.string()}};
  if (!fs::exists(shard_db)) {
    if (!fs::is_regular_file(input)) throw_input_error(input.string(), "no such store (the stage's --db)");
    const fs::path tmp = shard_db.string() + ".copying";
    remove_store_files(tmp);
    backup_store(input, tmp);
    {
      OpenOptions oo;
      oo.create_if_missing = false;
      Store s = Store::open(tmp, oo);
      if (s.find_job(marker_name(stage, spec)))
        throw_input_error(input.string(), "is itself shard {} of stage {}: shard the merged store instead",
                          spec.text(), stage);
      s.begin_or_resume_job(marker_name(stage, spec), marker);
    }
    rename_store(tmp, shard_db);
  } else {
    const Marker m = read_marker(shard_db);
    if (m.stage != stage || m.spec.index != spec.index || m.spec.count != spec.count ||
        m.spec.chunk_frames != spec.chunk_frames || m.input != input)
      throw_input_error(shard_db.string(),
                        "is shard {} of {} (stage {}, chunks of {} frames, input {}), not shard {} of {} (stage {}, "
                        "chunks of {} frames, input {}): give another --shard-db or remove it",
                        m.spec.index, m.spec.count, m.stage, m.spec.chunk_frames, m.input.string(), spec.index,
                        spec.count, stage, spec.chunk_frames, input.string());
  }
  OpenOptions oo;
  oo.create_if_missing = false;
  oo.read_only = true;
  const Store s = Store::open(shard_db, oo);
  ShardSlice slice;
  slice.spec = spec;
  slice.ranges = shard_frame_ranges(s, spec);
  return slice;
}

void finish_shard_store(const fs::path& shard_db, const std::string& stage) {
  const Marker m = read_marker(shard_db);
  if (m.stage != stage) throw_input_error(shard_db.string(), "is a shard of stage {}, not {}", m.stage, stage);
  OpenOptions oo;
  oo.create_if_missing = false;
  Store s = Store::open(shard_db, oo);
  const auto id = s.find_job(marker_name(m.stage, m.spec));
  if (!id) throw_input_error(shard_db.string(), "lost its shard marker job");
  s.finish_job(*id, JobStatus::kDone);
}

// ---------------------------------------------------------------------------

MergeSummary merge_shard_stores(const fs::path& out, const std::vector<fs::path>& shard_paths,
                                const std::optional<fs::path>& input_override) {
  const auto t0 = std::chrono::steady_clock::now();
  if (shard_paths.empty()) throw_input_error("db merge", "no shard stores given");
  std::vector<Marker> markers;
  for (const auto& p : shard_paths) markers.push_back(read_marker(p));
  std::sort(markers.begin(), markers.end(), [](const Marker& a, const Marker& b) { return a.spec.index < b.spec.index; });
  const Marker& first = markers.front();
  for (const auto& m : markers) {
    if (m.stage != first.stage || m.spec.count != first.spec.count || m.spec.chunk_frames != first.spec.chunk_frames ||
        m.input != first.input)
      throw_input_error(m.file.string(),
                        "is shard {} of {} of stage {} (chunks of {} frames) copied from {}, but {} is shard {} of {} "
                        "of stage {} (chunks of {} frames) copied from {}: shards of one job only",
                        m.spec.index, m.spec.count, m.stage, m.spec.chunk_frames, m.input.string(), first.file.string(),
                        first.spec.index, first.spec.count, first.stage, first.spec.chunk_frames, first.input.string());
    if (!m.done)
      throw_input_error(m.file.string(), "shard {} of stage {} has not finished: run its task again (it resumes)",
                        m.spec.text(), m.stage);
  }
  for (size_t k = 0; k < markers.size(); ++k)
    if (k > 0 && markers[k].spec.index == markers[k - 1].spec.index)
      throw_input_error(markers[k].file.string(), "shard {} is also given as {}", markers[k].spec.text(),
                        markers[k - 1].file.string());
  if (static_cast<int>(markers.size()) != first.spec.count) {
    std::vector<std::string> missing;
    std::set<int> have;
    for (const auto& m : markers) have.insert(m.spec.index);
    for (int i = 1; i <= first.spec.count; ++i)
      if (!have.count(i)) missing.push_back(std::to_string(i));
    throw_input_error("db merge", "stage {} was split in {} shards; shard(s) {} of {} not given", first.stage,
                      first.spec.count, fmt::join(missing, ", "), first.spec.count);
  }
  const fs::path input = input_override ? fs::absolute(*input_override) : first.input;
  if (!fs::is_regular_file(input))
    throw_input_error(input.string(),
                      "the store the shards were copied from is gone (give its new place with --input)");
  if (fs::absolute(out).lexically_normal() == input.lexically_normal())
    throw_input_error("--out", "must not be the shards' input store ({})", input.string());

  MergeSummary summary;
  summary.stage = first.stage;
  summary.shards = first.spec.count;
  summary.input = input;
  OpenOptions read_only;
  read_only.read_only = true;
  const Store input_store = Store::open(input, read_only);  // the slices, as the shards computed them
  const fs::path tmp = out.string() + ".merging";
  remove_store_files(tmp);
  backup_store(input, tmp);
  try {
    Connection c(tmp, SQLITE_OPEN_READWRITE, "db merge " + out.string());
    c.exec("PRAGMA foreign_keys = ON");
    c.exec(fmt::format("ATTACH DATABASE {} AS b", quoted(input.string())));
    std::vector<std::string> tables;
    for (const auto& r : c.rows("SELECT name FROM main.sqlite_schema WHERE type = 'table' AND name NOT LIKE 'sqlite_%' "
                                "ORDER BY rowid"))
      tables.push_back(*r.at(0));
    const int64_t base_max_job = c.number("SELECT ifnull(max(id), 0) FROM b.jobs");
    std::map<std::string, int64_t> base_max;
    for (const auto& t : kAppendedTables) base_max[t] = c.number(fmt::format("SELECT ifnull(max(id), 0) FROM b.{}", t));

    // The unsharded jobs, from the first shard, in the order its stage created them.
    struct JobPlan {
      std::string name;
      json params;
      int64_t end_cursor = 0;
    };
    std::vector<JobPlan> plan;
    const auto shard_jobs = [&](const std::string& schema, const Marker& m) {
      std::vector<std::pair<int64_t, JobPlan>> jobs;
      for (const auto& r : c.rows(fmt::format("SELECT id, name, params_json, status FROM {}.jobs WHERE id > {} AND "
                                              "substr(name, 1, {}) <> {} ORDER BY id",
                                              schema, base_max_job, std::string(kMarkerPrefix).size(),
                                              quoted(kMarkerPrefix)))) {
        json p = json::parse(r.at(2).value_or("{}"));
        if (!p.contains("shard"))
          throw_input_error(m.file.string(), "job '{}' was not run as a shard (no \"shard\" in its params)",
                            r.at(1).value_or(""));
        if (r.at(3).value_or("") != "done")
          throw_input_error(m.file.string(), "job '{}' is {}, not done: run the shard's task again (it resumes)",
                            r.at(1).value_or(""), r.at(3).value_or(""));
        JobPlan j;
        j.name = p.at("shard").at("job").get<std::string>();
        j.end_cursor = p.at("shard").at("end_cursor").get<int64_t>();
        p.erase("shard");
        j.params = std::move(p);
        jobs.emplace_back(std::stoll(r.at(0).value_or("0")), std::move(j));
      }
      return jobs;
    };
    Progress progress("db merge " + first.stage, static_cast<int64_t>(markers.size()), "shards");
    for (size_t k = 0; k < markers.size(); ++k) {
      const Marker& m = markers[k];
      c.exec(fmt::format("ATTACH DATABASE {} AS s", quoted(fs::absolute(m.file).string())));
      c.exec("BEGIN IMMEDIATE");
      // Jobs: every shard has the same ones; the first one's are the merged store's.
      const auto jobs = shard_jobs("s", m);
      if (k == 0) {
        for (const auto& [id, j] : jobs) {
          if (c.number(fmt::format("SELECT count(*) FROM main.jobs WHERE name = {}", quoted(j.name))) > 0)
            throw_input_error(input.string(), "already holds job '{}': the shards redid a job their input had", j.name);
          c.exec(fmt::format("INSERT INTO main.jobs(name, params_json, status, cursor) VALUES ({}, {}, 'running', {})",
                             quoted(j.name), quoted(j.params.dump()), j.end_cursor));
          plan.push_back(j);
        }
      } else {
        bool same_jobs = jobs.size() == plan.size();
        for (size_t i = 0; same_jobs && i < jobs.size(); ++i)
          same_jobs = jobs[i].second.name == plan[i].name && jobs[i].second.params == plan[i].params &&
                      jobs[i].second.end_cursor == plan[i].end_cursor;
        if (!same_jobs)
          throw_input_error(m.file.string(), "ran other jobs (or other options) than {}: every shard of a stage runs "
                            "the same command but for --shard", first.file.string());
      }
      // The frames this shard owns: of the tables keyed by frame, only their rows are the shard's.
      c.exec("DROP TABLE IF EXISTS temp.shard_frames");
      c.exec("CREATE TEMP TABLE shard_frames(id INTEGER PRIMARY KEY)");
      for (const auto& [sequence, range] : shard_frame_ranges(input_store, m.spec))
        if (!range.empty())
          c.exec(fmt::format("INSERT INTO temp.shard_frames SELECT id FROM b.frames WHERE sequence_id = {} AND "
                             "frame_index >= {} AND frame_index < {}",
                             sequence, range.begin, range.end));
      c.exec("DROP TABLE IF EXISTS temp.job_map");
      c.exec("CREATE TEMP TABLE job_map(old INTEGER PRIMARY KEY, new INTEGER NOT NULL)");
      for (const auto& [id, j] : jobs)
        c.exec(fmt::format("INSERT INTO temp.job_map VALUES ({}, (SELECT id FROM main.jobs WHERE name = {}))", id,
                           quoted(j.name)));

      for (const std::string& t : tables) {
        if (t == "jobs" || t == "sample_labels") continue;
        const std::vector<Column> cols = columns_of(c, "main", t);
        const std::string where = fmt::format("db merge: table {} of {}", t, m.file.string());
        const std::string own = own_frames(t, cols);
        if (kAppendedTables.count(t)) {
          // Rows of the input (of the shard's frames) must be the input's.
          const std::string old_rows = fmt::format(" WHERE id <= {}{}", base_max[t], own.empty() ? "" : " AND " + own);
          if (c.number(fmt::format("SELECT count(*) FROM (SELECT {0} FROM s.{1}{2} EXCEPT SELECT {0} FROM b.{1}{2})",
                                   column_list(cols), ident(t), old_rows)) > 0)
            throw_input_error(where, "rows the input already had were changed; a stage only appends to {}", t);
          c.exec("DROP TABLE IF EXISTS temp.row_map");
          c.exec(fmt::format("CREATE TEMP TABLE row_map AS SELECT id AS old, (SELECT ifnull(max(id), 0) FROM main.{0}) "
                             "+ row_number() OVER (ORDER BY id) AS new FROM s.{0} WHERE id > {1}",
                             ident(t), base_max[t]));
          std::string select;
          for (const auto& col : cols) {
            std::string v = "x." + ident(col.name);
            if (col.name == "id") v = "m.new";
            if (col.name == "job_id") v = "ifnull((SELECT j.new FROM temp.job_map j WHERE j.old = x.job_id), x.job_id)";
            select += (select.empty() ? "" : ", ") + v;
          }
          c.exec(fmt::format("INSERT INTO main.{0}({1}) SELECT {2} FROM s.{0} x JOIN temp.row_map m ON m.old = x.id "
                             "ORDER BY m.new",
                             ident(t), column_list(cols), select));
          summary.rows[t] += sqlite3_changes64(c.db);
          if (t == "samples") {
            const std::vector<Column> lc = columns_of(c, "main", "sample_labels");
            std::string lselect;
            for (const auto& col : lc) lselect += (lselect.empty() ? "" : ", ") +
                                                  (col.name == "sample_id" ? std::string("m.new") : "l." + ident(col.name));
            c.exec(fmt::format("INSERT INTO main.sample_labels({}) SELECT {} FROM s.sample_labels l JOIN temp.row_map "
                               "m ON m.old = l.sample_id ORDER BY m.new, l.label",
                               column_list(lc), lselect));
            summary.rows["sample_labels"] += sqlite3_changes64(c.db);
          }
          continue;
        }
        // A table with a natural key: the rows the shard changed or added —
        // of a table keyed by frame, in the shard's frames only (see the top:
        // this keeps a merge's cost to the rows the shards own).
        const std::string filter = own.empty() ? "" : " WHERE " + own;
        c.exec("DROP TABLE IF EXISTS temp.changed");
        c.exec(fmt::format("CREATE TEMP TABLE changed AS SELECT {0} FROM s.{1}{2} EXCEPT SELECT {0} FROM b.{1}{2}",
                           column_list(cols), ident(t), filter));
        const int64_t changed = c.number("SELECT count(*) FROM temp.changed");
        if (c.number(fmt::format("SELECT count(*) FROM (SELECT * FROM b.{0}{2}) x WHERE NOT EXISTS (SELECT 1 FROM "
                                 "s.{0} y WHERE {1})",
                                 ident(t), same(cols, "y", "x", true), filter)) > 0)
          throw_input_error(where, "the shard deleted rows of its input; the merge takes only rows written or changed");
        if (changed == 0) continue;
        const int64_t conflicts = c.number(fmt::format(
            "SELECT count(*) FROM temp.changed y JOIN main.{0} m ON {1} WHERE NOT ({2}) AND NOT EXISTS (SELECT 1 FROM "
            "b.{0} x WHERE {1} AND {3})",
            ident(t), same(cols, "m", "y", true), same(cols, "m", "y", false), same(cols, "x", "m", false)));
        if (conflicts > 0)
          throw_input_error(where, "{} rows were also changed, differently, by an earlier shard: the shards overlap "
                            "(made with other --chunk-frames?)", conflicts);
        std::string keys, updates;
        for (const auto& col : cols) {
          if (col.pk > 0) keys += (keys.empty() ? "" : ", ") + ident(col.name);
          else updates += (updates.empty() ? "" : ", ") + fmt::format("{0} = excluded.{0}", ident(col.name));
        }
        c.exec(fmt::format("INSERT INTO main.{0}({1}) SELECT {1} FROM temp.changed WHERE true ON CONFLICT({2}) DO {3}",
                           ident(t), column_list(cols), keys,
                           updates.empty() ? std::string("NOTHING") : "UPDATE SET " + updates));
        summary.rows[t] += changed;
      }
      c.exec("COMMIT");
      c.exec("DETACH DATABASE s");
      progress.advance();
    }
    progress.finish();
    c.exec("DROP TABLE IF EXISTS temp.shard_frames");
    c.exec("DROP TABLE IF EXISTS temp.job_map");
    c.exec("DROP TABLE IF EXISTS temp.row_map");
    c.exec("DROP TABLE IF EXISTS temp.changed");
    c.exec("DETACH DATABASE b");
    if (const auto bad = c.rows("PRAGMA foreign_key_check"); !bad.empty())
      throw_input_error(tmp.string(), "merged rows break {} foreign keys (first in table {})", bad.size(),
                        bad[0].at(0).value_or("?"));
    for (const auto& j : plan) summary.jobs.push_back(j.name);
  } catch (...) {
    remove_store_files(tmp);
    throw;
  }
  rename_store(tmp, out);
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return summary;
}

std::string format_merge_summary(const MergeSummary& s) {
  std::string out = fmt::format("merged {} shards of {} (input {}) in {:.1f} s\n", s.shards, s.stage, s.input.string(),
                                s.seconds);
  for (const auto& [t, n] : s.rows)
    if (n > 0) out += fmt::format("  {:<22} {} rows\n", t, n);
  for (const auto& j : s.jobs) out += fmt::format("  job to finish: {}\n", j);
  if (!s.jobs.empty())
    out += fmt::format("finish them with `egocap {} --db <merged store>` and the shards' options\n", s.stage);
  return out;
}

}  // namespace egocap::storage
