// Annotate benchmarks:
//   BM_ProjectLabels            labels/s, projection alone (world -> rig -> fisheye -> pixel)
//   BM_ProjectLabelsOcclusion   labels/s, with the occlusion body fitted per frame and the ray test
//   BM_ExportCoco/100000        COCO export of 100 k frames x 2 cameras (18 labels each), rows
//                               generated directly into a temporary store (setup not timed)
// Run: build/bench/bench_annotate --benchmark_counters_tabular=true
#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include <filesystem>
#include <random>

#include "storage/coco_export.h"
#include "annotate/labels.h"
#include "annotate/occlusion.h"
#include "core/camera_io.h"
#include "storage/store.h"
#include "synth/lens.h"
#include "synth/motion.h"
#include "tracker/body_model.h"

using namespace egocap;
using namespace egocap::annotate;
using egocap::storage::CocoExportOptions;
using egocap::storage::CocoImageMode;
using egocap::storage::export_coco;

namespace {

struct Frames {
  std::vector<Labels3d> labels;
  std::vector<Rigid3> world_from_rig;
};

const Frames& frames() {
  static const Frames f = [] {
    Frames out;
    tracker::BodyModel body;
    auto motion = synth::make_builtin_motion("walk", body);
    for (int i = 0; i < 256; ++i) {
      const auto s = motion(i / 30.0);
      out.labels.push_back(body.forward(s.world_from_head, s.pose).labels_in_world);
      out.world_from_rig.push_back(s.world_from_head * tracker::default_head_from_rig());
    }
    return out;
  }();
  return f;
}

RigCamera camera() { return {"fisheye_left", synth::make_fisheye_lens({}), tracker::default_rig_from_camera(true)}; }

void BM_ProjectLabels(benchmark::State& state) {
  const auto& f = frames();
  const RigCamera cam = camera();
  size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(project_labels(f.labels[i], f.world_from_rig[i], cam, nullptr));
    i = (i + 1) % f.labels.size();
  }
  state.SetItemsProcessed(state.iterations() * kNumLabels);
}
BENCHMARK(BM_ProjectLabels);

void BM_ProjectLabelsOcclusion(benchmark::State& state) {
  const auto& f = frames();
  const RigCamera cam = camera();
  tracker::BodyModel model;
  size_t i = 0;
  for (auto _ : state) {
    const OcclusionBody body(model, f.labels[i]);
    benchmark::DoNotOptimize(project_labels(f.labels[i], f.world_from_rig[i], cam, &body));
    i = (i + 1) % f.labels.size();
  }
  state.SetItemsProcessed(state.iterations() * kNumLabels);
}
BENCHMARK(BM_ProjectLabelsOcclusion);

void BM_ExportCoco(benchmark::State& state) {
  const int64_t n = state.range(0);
  const auto dir = std::filesystem::temp_directory_path() / "egocap_bench_annotate";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  {
    auto st = storage::Store::open(dir / "labels.db");
    const auto sid = st.upsert_session({"bench", dir.string(), nlohmann::json::object()});
    const auto subj = st.upsert_subject({sid, "s01", storage::Split::kTrain});
    const OCamCamera lens = synth::make_fisheye_lens({});
    std::vector<storage::CameraId> cams;
    for (const char* name : {"fisheye_left", "fisheye_right"})
      cams.push_back(st.upsert_camera({sid, name, storage::CameraKind::kFisheye, camera_model_to_json(lens),
                                       std::nullopt, Rigid3::identity()}));
    const auto seq = st.upsert_sequence({sid, subj, "walk", storage::SequenceKind::kCapture, 30.0, n});
    std::mt19937 rng(1);
    std::uniform_real_distribution<double> u(0, 1000);
    for (int64_t b = 0; b < n; b += 10000) {
      storage::Transaction tx = st.transaction();
      std::vector<storage::FrameRow> fr;
      for (int64_t i = b; i < std::min(n, b + 10000); ++i) fr.push_back({seq, i, i / 30.0});
      const auto ids = st.upsert_frames(fr);
      std::vector<storage::FrameImageRow> imgs;
      std::vector<storage::Label2dRow> rows;
      for (size_t k = 0; k < ids.size(); ++k)
        for (int c = 0; c < 2; ++c) {
          imgs.push_back({ids[k], cams[c], fmt::format("img/{}/{:06d}.png", c, b + k), storage::ImageStatus::kOk});
          for (int l = 0; l < kNumLabels; ++l)
            rows.push_back({ids[k], cams[c], std::nullopt, static_cast<Label>(l), Vec2(u(rng), u(rng)),
                            static_cast<Visibility>(1 + l % 2), 0});
        }
      st.upsert_frame_images(imgs);
      st.upsert_labels_2d(rows);
      tx.commit();
    }
  }
  storage::OpenOptions ro;
  ro.read_only = true;
  auto st = storage::Store::open(dir / "labels.db", ro);
  for (auto _ : state) {
    CocoExportOptions o;
    o.out_dir = dir / "coco";
    o.images = CocoImageMode::kNone;
    o.validate = false;
    o.check_images = false;  // the benchmark's images are paths only (the JSON writing is measured)
    o.quiet = true;
    const auto s = export_coco(st, o);
    state.counters["images"] = static_cast<double>(s.images);
  }
  state.SetItemsProcessed(state.iterations() * n * 2);
  std::filesystem::remove_all(dir);
}
BENCHMARK(BM_ExportCoco)->Arg(100000)->Iterations(1)->Unit(benchmark::kSecond);

}  // namespace

BENCHMARK_MAIN();
