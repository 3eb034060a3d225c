// `egocap db merge` (storage/shard.h): what merging N shard stores costs as
// N and the frames grow. Each configuration builds, untimed, an input store
// of one sequence (frames, 10 cameras' frame images, as ingest and track-rig
// leave it) and N shard stores made from it by prepare_shard_store, each
// holding what annotate writes for its frames (18 mocap joints and 54 label
// rows per frame: 2 fisheye cameras and the mirrored view) under its shard
// job; the timed part is merge_shard_stores into a fresh file. BM_MergeSamples
// does the same for augment: 4 samples per frame (2 per fisheye image), each
// with a 3.8 kB params document (the size augment writes) and 18 labels.
//
//   build/bench/bench_shard_merge --benchmark_repetitions=3 --benchmark_report_aggregates_only=true
//
// Args: frames, shards. Counter: frames merged per second.
//
// Measured (session 20, this 2-core VM, medians of 3): BM_Merge 5000 frames
// 583-623 ms for N = 1, 2, 4, 8, 16 (0.12 ms per frame, ~450 k label rows/s),
// 20 000 frames 2.3-2.4 s for N = 4 and 16; BM_MergeSamples 5000 frames
// 844 / 916 / 971 ms for N = 1 / 4 / 16. Flat in N because each shard's
// frame-keyed rows are compared for its own frames only. Stores go to $EGOCAP_BENCH_DIR (default: the system temp folder).

#include <cstdlib>
#include <filesystem>
#include <map>
#include <tuple>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include "storage/shard.h"
#include "storage/store.h"

namespace {

using namespace egocap::storage;
namespace fs = std::filesystem;

fs::path bench_dir() {
  const char* d = std::getenv("EGOCAP_BENCH_DIR");
  const fs::path p = fs::path(d ? d : fs::temp_directory_path().c_str()) / "egocap_bench_shard_merge";
  fs::create_directories(p);
  return p;
}

struct Built {
  fs::path dir;
  std::vector<fs::path> shards;
};

Built build(int frames, int shards, bool samples) {
  Built b;
  b.dir = bench_dir() / fmt::format("f{}_n{}{}", frames, shards, samples ? "_samples" : "");
  fs::remove_all(b.dir);
  fs::create_directories(b.dir);
  const fs::path input = b.dir / "input.db";
  std::vector<CameraId> fisheye;
  {
    Store s = Store::open(input);
    Transaction tx = s.transaction();
    const SessionId ses = s.upsert_session({"bench", "/data/bench", {{"version", 1}}});
    std::vector<CameraId> cams;
    for (int c = 0; c < 10; ++c) {
      CameraRow cam;
      cam.session = ses;
      cam.name = c < 8 ? fmt::format("cam{:02d}", c) : fmt::format("fisheye_{}", c - 8);
      cam.kind = c < 8 ? CameraKind::kStatic : CameraKind::kFisheye;
      cam.model = {{"model", c < 8 ? "pinhole" : "ocam"}};
      cams.push_back(s.upsert_camera(cam));
    }
    const SequenceId q = s.upsert_sequence({ses, std::nullopt, "walk", SequenceKind::kCapture, 30.0, frames});
    std::vector<FrameRow> rows;
    for (int i = 0; i < frames; ++i) rows.push_back({q, i, i / 30.0});
    const auto ids = s.upsert_frames(rows);
    std::vector<FrameImageRow> images;
    for (const auto f : ids)
      for (const auto c : cams) images.push_back({f, c, "sequences/walk/x.png", ImageStatus::kOk});
    s.upsert_frame_images(images);
    tx.commit();
  }
  for (int i = 1; i <= shards; ++i) {
    const fs::path p = b.dir / fmt::format("annotate-{}.db", i);
    const ShardSpec spec = ShardSpec::parse(fmt::format("{}/{}", i, shards), 100);
    const ShardSlice slice = prepare_shard_store(input, p, "annotate", spec);
    Store s = Store::open(p);
    const SequenceId q = s.sequences(s.sessions().at(0).id).at(0).id;
    const FrameRange r = slice.range_of(q);
    const std::string whole = samples ? "augment seed=1 out=/data/samples" : "annotate:bench/walk";
    const JobResume job =
        s.begin_or_resume_job(slice.job_name(whole), slice.job_params({{"stage", "bench"}}, whole, r, frames));
    std::vector<CameraId> fish;
    for (const auto& c : s.cameras(s.sessions().at(0).id))
      if (c.row.kind == CameraKind::kFisheye) fish.push_back(c.id);
    std::vector<Label2dRow> labels;
    std::vector<MocapJointRow> joints;
    Transaction tx = s.transaction();
    for (const auto& f : s.frames(q)) {
      if (!r.contains(f.row.index)) continue;
      for (int l = 0; l < 18; ++l) {
        joints.push_back({f.id, static_cast<egocap::Label>(l), {0.01 * l, 0.2, 1.0 + f.row.index}, "mocap:bench.bvh"});
        for (const auto c : fish)
          labels.push_back({f.id, c, std::nullopt, static_cast<egocap::Label>(l), {10.0 + l, 20.0 + f.row.index % 400},
                            egocap::Visibility::kVisible, 0});
        labels.push_back({f.id, fish[1], fish[0], static_cast<egocap::Label>(l), {30.0 + l, 40.0},
                          egocap::Visibility::kOccluded, label_flags::kMirrored});
      }
    }
    if (samples) {
      std::string filler(3700, 'x');  // a params document of augment's size
      std::vector<SampleRow> rows;
      for (const auto& f : s.frames(q)) {
        if (!r.contains(f.row.index)) continue;
        for (const auto c : fish)
          for (int k = 0; k < 2; ++k) {
            SampleRow row;
            row.source_frame = f.id;
            row.source_camera = c;
            row.job = job.id;
            row.job_seed = 1;
            row.sample_index = k;
            row.params = {{"filler", filler}, {"frame", f.row.index}};
            row.image_path = fmt::format("bench/walk/{:06d}_{}.png", f.row.index, k);
            row.width_px = 640;
            row.height_px = 512;
            for (int l = 0; l < 18; ++l)
              row.labels.push_back({static_cast<egocap::Label>(l), {1.0 * l, 2.0 * k}, egocap::Visibility::kVisible});
            rows.push_back(std::move(row));
          }
        if (rows.size() >= 4096) {
          s.upsert_samples(rows);
          rows.clear();
        }
      }
      s.upsert_samples(rows);
    } else {
      s.upsert_mocap_joints(joints);
      s.upsert_labels_2d(labels);
    }
    s.advance_job_cursor(job.id, r.end);
    tx.commit();
    s.finish_job(job.id, JobStatus::kDone);
    finish_shard_store(p, "annotate");
    b.shards.push_back(p);
  }
  return b;
}

void merge(benchmark::State& state, bool samples) {
  const int frames = static_cast<int>(state.range(0)), shards = static_cast<int>(state.range(1));
  static std::map<std::tuple<int, int, bool>, Built> built;
  auto it = built.find({frames, shards, samples});
  if (it == built.end()) it = built.emplace(std::make_tuple(frames, shards, samples), build(frames, shards, samples)).first;
  const fs::path out = it->second.dir / "merged.db";
  for (auto _ : state) {
    const MergeSummary m = merge_shard_stores(out, it->second.shards);
    benchmark::DoNotOptimize(m.rows.size());
  }
  state.counters["frames_per_s"] =
      benchmark::Counter(static_cast<double>(frames) * state.iterations(), benchmark::Counter::kIsRate);
}
void BM_Merge(benchmark::State& state) { merge(state, false); }
void BM_MergeSamples(benchmark::State& state) { merge(state, true); }
BENCHMARK(BM_MergeSamples)->Args({5000, 1})->Args({5000, 4})->Args({5000, 16})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Merge)
    ->Args({5000, 1})
    ->Args({5000, 2})
    ->Args({5000, 4})
    ->Args({5000, 8})
    ->Args({5000, 16})
    ->Args({20000, 4})
    ->Args({20000, 16})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
