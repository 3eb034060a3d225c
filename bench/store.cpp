// Label store insert rate: 2D label rows per second into labels_2d, on a real
// file (ext4 here) with the store's production settings: WAL,
// synchronous=FULL, foreign keys ON (incl. the fisheye-only composite keys), CHECKs.
//
//   BM_LabelsBatched/10000      Store::upsert_labels_2d with 10 k rows per
//                               transaction (multi-row INSERTs of 64 rows,
//                               bound by index, cached statements).
//   BM_LabelsOnePerTxn          one transaction (and one fsync) per row.
//   BM_LabelsSingleRowStmt/...  the usual SQLite bulk-insert recipe, for comparison: one
//                               prepared single-row INSERT per row, 10 k rows
//                               per transaction, synchronous NORMAL (arg 1)
//                               or FULL (arg 2).
//
//   build/bench/bench_store --benchmark_repetitions=3 --benchmark_report_aggregates_only=true
//
// Measured (session 19, this 2-core VM, nothing else running; medians of 5,
// three runs side by side with the build before): BM_LabelsBatched
// 1.00-1.03 M rows/s real (8.9 ms CPU per 10 k rows) against 0.66-0.68 M/s
// (13.7-14.0 ms) before. The gain: visibility's CHECK as an OR of equalities
// (schema 6; an IN list inside a CHECK is evaluated through an ephemeral
// table per row: ~4.5 ms of the 14), connections in SQLite's multi-thread
// mode (no mutex per bind) and memory statistics off (no global mutex per
// allocation), ~0.5 ms each. Still synchronous=FULL: synchronous=NORMAL gave
// 1.06 M/s and was not worth the weaker durability. Statements of 128 or 256
// rows measure the same as 64.
// The database goes to $EGOCAP_BENCH_DIR (default: the system temp folder).

#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>
#include <sqlite3.h>

#include "storage/store.h"

namespace {

using namespace egocap::storage;
namespace fs = std::filesystem;

fs::path bench_dir() {
  const char* env = std::getenv("EGOCAP_BENCH_DIR");
  fs::path dir = (env && *env) ? fs::path(env) : fs::temp_directory_path() / "egocap-bench-store";
  fs::create_directories(dir);
  return dir;
}

struct Fixture {
  fs::path path;
  Store store;
  std::vector<Label2dRow> rows;  ///< prebuilt: label generation is not what we measure

  static Store fresh(const fs::path& p) {
    for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(p.string() + suffix);
    return Store::open(p);
  }

  /// A session with two fisheye cameras and `num_frames` frames; 36 label rows per frame.
  Fixture(const std::string& name, int num_frames) : path(bench_dir() / (name + ".sqlite")), store(fresh(path)) {
    const SessionId s = store.upsert_session({"bench", "/bench", {}});
    CameraRow cam;
    cam.session = s;
    cam.kind = CameraKind::kFisheye;
    cam.model = {{"model", "ocam"}};
    cam.name = "fisheye_left";
    const CameraId left = store.upsert_camera(cam);
    cam.name = "fisheye_right";
    const CameraId right = store.upsert_camera(cam);
    const SequenceId seq = store.upsert_sequence({s, std::nullopt, "walk", SequenceKind::kCapture, 30.0, num_frames});
    std::vector<FrameRow> frames;
    for (int i = 0; i < num_frames; ++i) frames.push_back({seq, i, i / 30.0});
    const std::vector<FrameId> ids = store.upsert_frames(frames);
    rows.reserve(static_cast<size_t>(num_frames) * 36);
    for (int i = 0; i < num_frames; ++i)
      for (CameraId c : {left, right})
        for (int l = 0; l < egocap::kNumLabels; ++l) {
          Label2dRow r;
          r.frame = ids[static_cast<size_t>(i)];
          r.camera = c;
          r.label = static_cast<egocap::Label>(l);
          r.uv_px = egocap::Vec2(100.0 + 0.37 * i + l, 200.0 + 0.11 * i - l);
          r.visibility = egocap::Visibility::kVisible;
          rows.push_back(r);
        }
  }
};

void BM_LabelsBatched(benchmark::State& state) {
  const size_t per_txn = static_cast<size_t>(state.range(0));
  Fixture fx("batched", 20000);  // 720 k rows available
  size_t next = 0;
  for (auto _ : state) {
    if (next + per_txn > fx.rows.size()) {
      state.SkipWithError("ran out of prebuilt rows; lower the iteration count");
      break;
    }
    fx.store.upsert_labels_2d(std::span(fx.rows).subspan(next, per_txn));
    next += per_txn;
  }
  state.SetItemsProcessed(static_cast<int64_t>(next));
}
BENCHMARK(BM_LabelsBatched)->Arg(10000)->Iterations(60)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_LabelsOnePerTxn(benchmark::State& state) {
  Fixture fx("one_per_txn", 200);
  size_t next = 0;
  for (auto _ : state) {
    if (next >= fx.rows.size()) {
      state.SkipWithError("ran out of prebuilt rows");
      break;
    }
    fx.store.upsert_labels_2d(std::span(fx.rows).subspan(next, 1));  // its own transaction
    ++next;
  }
  state.SetItemsProcessed(static_cast<int64_t>(next));
}
BENCHMARK(BM_LabelsOnePerTxn)->Iterations(3000)->Unit(benchmark::kMicrosecond)->UseRealTime();

// The usual SQLite bulk-insert recipe, on the same schema and connection: single-row
// prepared INSERT, 10 k rows per transaction.
void BM_LabelsSingleRowStmt(benchmark::State& state) {
  Fixture fx("single_row", 20000);
  sqlite3* db = fx.store.handle();
  fx.store.exec(state.range(0) == 1 ? "PRAGMA synchronous = NORMAL" : "PRAGMA synchronous = FULL");
  sqlite3_stmt* s = nullptr;
  sqlite3_prepare_v2(db,
                     "INSERT OR REPLACE INTO labels_2d(frame_id, camera_id, image_camera_id, label, u_px, v_px, "
                     "visibility, flags) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)",
                     -1, &s, nullptr);
  const size_t per_txn = 10000;
  size_t next = 0;
  for (auto _ : state) {
    if (next + per_txn > fx.rows.size()) {
      state.SkipWithError("ran out of prebuilt rows");
      break;
    }
    sqlite3_exec(db, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr);
    for (size_t i = next; i < next + per_txn; ++i) {
      const Label2dRow& r = fx.rows[i];
      sqlite3_bind_int64(s, 1, r.frame.value);
      sqlite3_bind_int64(s, 2, r.camera.value);
      sqlite3_bind_int64(s, 3, r.camera.value);
      sqlite3_bind_int(s, 4, static_cast<int>(r.label));
      sqlite3_bind_double(s, 5, r.uv_px.x());
      sqlite3_bind_double(s, 6, r.uv_px.y());
      sqlite3_bind_int(s, 7, static_cast<int>(r.visibility));
      sqlite3_bind_int(s, 8, static_cast<int>(r.flags));
      if (sqlite3_step(s) != SQLITE_DONE) state.SkipWithError(sqlite3_errmsg(db));
      sqlite3_reset(s);
    }
    sqlite3_exec(db, "COMMIT", nullptr, nullptr, nullptr);
    next += per_txn;
  }
  sqlite3_finalize(s);
  state.SetItemsProcessed(static_cast<int64_t>(next));
}
BENCHMARK(BM_LabelsSingleRowStmt)->Arg(1)->Arg(2)->Iterations(60)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
