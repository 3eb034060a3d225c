// Export benchmarks (issue 26: "100 000 images' labels in <= 1 minute on this
// machine (images linked, not copied), shards at the disk's write speed"):
//   BM_ExportCoco3d/100000     COCO with cameras, keypoints_3d and rig poses
//   BM_ExportYoloPose/100000   YOLO-pose: 100 000 label files and image links
//   BM_ExportHdf5/100000       one HDF5 file per sequence (2 sequences here)
//   BM_ExportShards/1000       1000 images of 1 MB into 256 MiB tar shards,
//                              against BM_SequentialWrite (the same bytes
//                              read from the same files and written into one
//                              file with 1 MB fwrite calls); both timed up to
//                              sync(), so that MB_per_s is the disk's, not the
//                              page cache's. Read the medians of >= 3
//                              repetitions (bench/exports.sh): on this
//                              virtual machine a process's first 1 GB write
//                              often costs 2-3x the kernel time of the next
//                              (in the page-cache copy), for either
//                              benchmark, so one repetition is not a figure.
// The store: 50 000 frames x 2 fisheye cameras (synth's lens, the tracker's
// rig), each frame with 18 mocap joints and a rig pose, the 2D labels their
// projections; written directly (setup not timed). Image files exist only for
// the shards (links may dangle: the labels are what is measured).
// Run: build/bench/bench_exports --benchmark_counters_tabular=true
#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <random>

#include "core/camera_io.h"
#include "exports/hdf5_export.h"
#include "exports/shards.h"
#include "exports/yolo_pose.h"
#include "storage/coco_export.h"
#include "storage/store.h"
#include "synth/lens.h"
#include "tracker/body_model.h"

using namespace egocap;

namespace {

namespace fs = std::filesystem;

fs::path bench_dir() { return fs::temp_directory_path() / "egocap_bench_exports"; }

/// A store of `frames` frames x 2 cameras in 2 sequences (train and validation
/// subjects), with image files of `image_bytes` bytes when > 0.
fs::path make_store(int64_t frames, int64_t image_bytes) {
  const fs::path dir = bench_dir() / fmt::format("store_{}_{}", frames, image_bytes);
  if (fs::exists(dir / "done")) return dir;
  fs::remove_all(dir);
  fs::create_directories(dir);
  auto st = storage::Store::open(dir / "labels.db");
  const auto sid = st.upsert_session({"bench", dir.string(), nlohmann::json::object()});
  const OCamCamera lens = synth::make_fisheye_lens({});
  std::vector<storage::CameraId> cams;
  std::vector<Rigid3> rig_from_cam;
  for (const bool left : {true, false}) {
    rig_from_cam.push_back(tracker::default_rig_from_camera(left));
    cams.push_back(st.upsert_camera({sid, left ? "fisheye_left" : "fisheye_right", storage::CameraKind::kFisheye,
                                     camera_model_to_json(lens), std::nullopt, rig_from_cam.back()}));
  }
  std::mt19937 rng(1);
  std::normal_distribution<double> jitter(0, 0.2);
  std::string bytes(static_cast<size_t>(std::max<int64_t>(image_bytes, 0)), '\0');
  for (auto& c : bytes) c = static_cast<char>(rng());
  for (int s = 0; s < 2; ++s) {
    const auto subj = st.upsert_subject({sid, fmt::format("s{:02d}", s + 1), s ? storage::Split::kValidation : storage::Split::kTrain});
    const int64_t n = frames / 2;
    const auto seq = st.upsert_sequence({sid, subj, fmt::format("walk{}", s), storage::SequenceKind::kCapture, 30.0, n});
    for (int64_t b = 0; b < n; b += 5000) {
      storage::Transaction tx = st.transaction();
      std::vector<storage::FrameRow> fr;
      for (int64_t i = b; i < std::min(n, b + 5000); ++i) fr.push_back({seq, i, i / 30.0});
      const auto ids = st.upsert_frames(fr);
      std::vector<storage::FrameImageRow> imgs;
      std::vector<storage::Label2dRow> rows;
      std::vector<storage::RigPoseRow> poses;
      std::vector<storage::MocapJointRow> joints;
      for (size_t k = 0; k < ids.size(); ++k) {
        // The rig 1.6 m up, the body below it (a point cloud in front of the cameras' fields of view).
        const Rigid3 world_from_rig(Eigen::Quaterniond(Eigen::AngleAxisd(0.001 * (b + k), Vec3::UnitZ())),
                                    Vec3(0.001 * (b + k), 0, 1.6));
        storage::RigPoseRow p;
        p.frame = ids[k];
        p.world_from_rig = world_from_rig;
        poses.push_back(p);
        std::array<Vec3, kNumLabels> world;
        for (int l = 0; l < kNumLabels; ++l) {
          world[l] = world_from_rig * Vec3(jitter(rng), 0.3 + jitter(rng), -0.2 - 1.2 * l / kNumLabels);
          joints.push_back({ids[k], static_cast<Label>(l), world[l], "bench"});
        }
        for (int c = 0; c < 2; ++c) {
          const std::string rel = fmt::format("img/{}/{}/{:06d}.png", s, c, b + k);
          imgs.push_back({ids[k], cams[c], rel, storage::ImageStatus::kOk});
          if (image_bytes > 0) {
            fs::create_directories((dir / rel).parent_path());
            std::FILE* f = std::fopen((dir / rel).c_str(), "wb");
            std::fwrite(bytes.data(), 1, bytes.size(), f);
            std::fclose(f);
          }
          const Rigid3 cam_from_world = (world_from_rig * rig_from_cam[c]).inverse();
          for (int l = 0; l < kNumLabels; ++l) {
            const auto uv = lens.project(cam_from_world * world[l]);
            rows.push_back({ids[k], cams[c], std::nullopt, static_cast<Label>(l), uv ? *uv : Vec2(NAN, NAN),
                            uv ? Visibility::kVisible : Visibility::kNotLabelled, 0});
          }
        }
      }
      st.upsert_frame_images(imgs);
      st.upsert_rig_poses(poses);
      st.upsert_mocap_joints(joints);
      st.upsert_labels_2d(rows);
      tx.commit();
    }
  }
  std::FILE* f = std::fopen((dir / "done").c_str(), "wb");
  std::fclose(f);
  return dir;
}

storage::Store open_store(const fs::path& dir) {
  storage::OpenOptions ro;
  ro.read_only = true;
  return storage::Store::open(dir / "labels.db", ro);
}

void BM_ExportCoco3d(benchmark::State& state) {
  const fs::path dir = make_store(state.range(0) / 2, 0);
  auto st = open_store(dir);
  for (auto _ : state) {
    storage::CocoExportOptions o;
    o.out_dir = bench_dir() / "coco";
    o.images = storage::CocoImageMode::kLink;
    o.validate = false;
    o.check_images = false;  // the images are paths only: the labels are measured
    o.quiet = true;
    const auto s = storage::export_coco(st, o);
    state.counters["images"] = static_cast<double>(s.images);
  }
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_ExportCoco3d)->Arg(100000)->Iterations(1)->Unit(benchmark::kSecond);

void BM_ExportYoloPose(benchmark::State& state) {
  const fs::path dir = make_store(state.range(0) / 2, 0);
  auto st = open_store(dir);
  fs::remove_all(bench_dir() / "yolo");
  for (auto _ : state) {
    exports::YoloPoseOptions o;
    o.out_dir = bench_dir() / "yolo";
    o.quiet = true;
    const auto s = exports::export_yolo_pose(st, o);
    state.counters["images"] = static_cast<double>(s.images);
    state.counters["links"] = static_cast<double>(s.images_written);
  }
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_ExportYoloPose)->Arg(100000)->Iterations(1)->Unit(benchmark::kSecond);

void BM_ExportHdf5(benchmark::State& state) {
  const fs::path dir = make_store(state.range(0) / 2, 0);
  auto st = open_store(dir);
  for (auto _ : state) {
    exports::Hdf5ExportOptions o;
    o.out_dir = bench_dir() / "h5";
    o.quiet = true;
    const auto s = exports::export_hdf5(st, o);
    state.counters["records"] = static_cast<double>(s.records);
    uint64_t bytes = 0;
    for (const auto& f : s.files) bytes += fs::file_size(f);
    state.counters["MB"] = bytes / 1e6;
  }
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_ExportHdf5)->Arg(100000)->Iterations(1)->Unit(benchmark::kSecond);

constexpr int64_t kShardImageBytes = 1 << 20;

/// Reads every source image once (untimed), so that both write benchmarks
/// read them from the page cache and time the writing only.
void warm_sources(const fs::path& dir) {
  std::string buf(kShardImageBytes, '\0');
  for (const auto& e : fs::recursive_directory_iterator(dir / "img")) {
    if (!e.is_regular_file()) continue;
    std::FILE* in = std::fopen(e.path().c_str(), "rb");
    while (std::fread(buf.data(), 1, buf.size(), in) > 0) {
    }
    std::fclose(in);
  }
}

void BM_ExportShards(benchmark::State& state) {
  const fs::path dir = make_store(state.range(0) / 2, kShardImageBytes);
  auto st = open_store(dir);
  for (auto _ : state) {
    fs::remove_all(bench_dir() / "shards");
    warm_sources(dir);
    ::sync();
    exports::ShardOptions o;
    o.out_dir = bench_dir() / "shards";
    o.shard_bytes = 256ull << 20;
    o.quiet = true;
    const auto t0 = std::chrono::steady_clock::now();
    const auto s = exports::export_shards(st, o);
    ::sync();  // on the disk, not in the page cache: what the disk's speed means
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    state.counters["MB_per_s"] = s.bytes_written / 1e6 / seconds;
    state.counters["shards"] = static_cast<double>(s.shards_written);
  }
  fs::remove_all(bench_dir() / "shards");
  state.SetBytesProcessed(state.iterations() * state.range(0) * kShardImageBytes);
}
BENCHMARK(BM_ExportShards)->Arg(1000)->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

/// The same bytes as BM_ExportShards, read from the same files and written
/// into one file in 1 MB fwrite calls.
void BM_SequentialWrite(benchmark::State& state) {
  const fs::path dir = make_store(state.range(0) / 2, kShardImageBytes);
  std::string buf(kShardImageBytes, '\0');
  for (auto _ : state) {
    fs::remove(bench_dir() / "sequential.bin");
    warm_sources(dir);
    ::sync();
    const auto t0 = std::chrono::steady_clock::now();
    std::FILE* out = std::fopen((bench_dir() / "sequential.bin").c_str(), "wb");
    uint64_t bytes = 0;
    for (const auto& e : fs::recursive_directory_iterator(dir / "img")) {
      if (!e.is_regular_file()) continue;
      std::FILE* in = std::fopen(e.path().c_str(), "rb");
      const size_t n = std::fread(buf.data(), 1, buf.size(), in);
      std::fclose(in);
      bytes += std::fwrite(buf.data(), 1, n, out);
    }
    std::fclose(out);
    ::sync();
    state.counters["MB_per_s"] = bytes / 1e6 / std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  fs::remove(bench_dir() / "sequential.bin");
  state.SetBytesProcessed(state.iterations() * state.range(0) * kShardImageBytes);
}
BENCHMARK(BM_SequentialWrite)->Arg(1000)->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
