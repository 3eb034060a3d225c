// Augmentation throughput at 640×512 (bench/augment.sh runs it beside the
// python3-opencv baseline bench/augment_baseline.py on the same inputs).
//
//   bench_augment --prepare DIR     writes the inputs: DIR/frames/*.png (1280×1024
//                                   synthetic green-screen fisheye frames) and
//                                   DIR/backgrounds/*.png (the procedural floors)
//   bench_augment --inputs DIR [--per-frame K] [--format png|jpg] [google-benchmark flags]
//
// BM_AugmentFiles: the whole job on files with 1 or 2 worker threads — decode,
//   key, decompose, K × (background, recolour, composite, gamma, scale/mirror),
//   encode + write as the batch does (core/png_codec.h: decode through
//   libdeflate's inflate; encode with the Sub filter and an RLE deflate coder,
//   zlib's level 1 Z_RLE as cv::imwrite; or JPEG quality 95 through core's writer).
//   Counters: samples/s, process CPU ms per sample, and per stage the worker
//   threads' CPU ms per sample (decode, prepare, render, encode+write) and the
//   shares of decode and encode+write in the workers' CPU time. One untimed
//   warm-up pass first (steady state, as in a long batch job).
// BM_AugmentInMemory: the same without decode and encode (inputs pre-decoded).
// BM_PrepareFrame / BM_RenderSample: the per-frame and per-sample stages, one thread.
// BM_ProceduralBackground/kind: one procedural floor canvas, one thread.

#include <benchmark/benchmark.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <string>
#include <thread>

#include <sys/resource.h>
#include <time.h>
#include <unistd.h>

#include <fmt/format.h>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>

#include "augment/batch.h"
#include "core/png_codec.h"
#include "augment/render.h"
#include "core/image_io.h"
#include "testing/green_screen_frame.h"

namespace {

namespace fs = std::filesystem;
using namespace egocap;
using namespace egocap::augment;

fs::path g_inputs;
int g_per_frame = 4;
std::string g_format = "png";

std::vector<fs::path> list_png(const fs::path& dir) {
  std::vector<fs::path> v;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".png") v.push_back(e.path());
  std::sort(v.begin(), v.end());
  return v;
}

void prepare_inputs(const fs::path& dir, int n_frames) {
  fs::create_directories(dir / "frames");
  fs::create_directories(dir / "backgrounds");
  for (int i = 0; i < n_frames; ++i) {
    const auto f = testing::render_synthetic_frame({1280, 1024}, 100 + i, 12, 15.0 * (i % 5) - 30, 2);
    write_image(dir / "frames" / fmt::format("{:06d}.png", i), f.image);
  }
  const BackgroundLibrary lib = BackgroundLibrary::procedural(2, 2026, canvas_side_for(640, 512));
  for (size_t i = 0; i < lib.size(); ++i)
    write_image(dir / "backgrounds" / fmt::format("{:02d}_{}.png", i, to_string(lib.ref(i).kind)), lib.canvas(i));
}

struct Job {
  std::vector<fs::path> frames;
  BackgroundLibrary library;
  AugmentSettings settings;
};

Job& job() {
  static Job j = [] {
    Job j;
    j.frames = list_png(g_inputs / "frames");
    j.library = BackgroundLibrary::from_folder(g_inputs / "backgrounds", canvas_side_for(640, 512));
    return j;
  }();
  return j;
}

// CPU seconds (user + system, all threads) of this process so far.
double process_cpu_s() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return double(u.ru_utime.tv_sec + u.ru_stime.tv_sec) + 1e-6 * double(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

// CPU seconds of the calling thread (independent of other load on the machine).
double thread_cpu_s() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

struct StageTimes {
  double decode = 0, prepare = 0, render = 0, encode = 0, total = 0;  // thread CPU seconds
};

// One pass over all frames with `threads` workers; returns worker-time shares.
StageTimes run_pass(int threads, bool with_io, const std::vector<cv::Mat>* decoded, const fs::path& out) {
  Job& j = job();
  std::atomic<size_t> next{0};
  std::mutex m;
  StageTimes all;
  auto worker = [&] {
    PreparedFrame frame;
    RenderBuffers buffers;
    cv::Mat image;
    StageTimes t;
    for (size_t i; (i = next.fetch_add(1)) < j.frames.size();) {
      double c0 = thread_cpu_s();
      SourceFrame src;
      src.image = with_io ? read_image_fast(j.frames[i]) : (*decoded)[i];
      double c1 = thread_cpu_s();
      t.decode += c1 - c0;
      prepare_frame(src, j.settings, frame);
      c0 = thread_cpu_s();
      t.prepare += c0 - c1;
      for (int k = 0; k < g_per_frame; ++k) {
        const SampleParams p = draw_sample_params(1, fmt::format("{}/{}", i, k), DrawOptions{}, j.library, j.settings.output);
        Keypoints labels;
        render_sample(frame, p, j.library.canvas(j.library.index_of(p.background)), j.settings, buffers, image, labels);
        c1 = thread_cpu_s();
        t.render += c1 - c0;
        if (with_io) write_image_fast(out / fmt::format("{:06d}_{}.{}", i, k, g_format), image);
        c0 = thread_cpu_s();
        t.encode += c0 - c1;
        benchmark::DoNotOptimize(image.data);
      }
    }
    t.total = t.decode + t.prepare + t.render + t.encode;
    std::lock_guard lock(m);
    all.decode += t.decode, all.prepare += t.prepare, all.render += t.render, all.encode += t.encode;
    all.total += t.total;
  };
  std::vector<std::thread> pool;
  for (int w = 1; w < threads; ++w) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  return all;
}

void BM_AugmentFiles(benchmark::State& state) {
  const int threads = static_cast<int>(state.range(0));
  cv::setNumThreads(1);
  job();  // backgrounds loaded before timing (the batch loads them once per job)
  const fs::path out = fs::temp_directory_path() / fmt::format("egocap_bench_augment_{}", ::getpid());
  fs::create_directories(out);
  // One untimed warm-up pass (first-touch page faults of the reused buffers,
  // lazy symbol binding, OpenCV's lazy initialisation): a batch job runs for
  // thousands of frames, so steady state is what it sees; the python baseline
  // gets the same warm-up pass (bench/augment.sh --warmup 1).
  run_pass(threads, true, nullptr, out);
  StageTimes sum;
  const double cpu0 = process_cpu_s();
  for (auto _ : state) {
    const StageTimes t = run_pass(threads, true, nullptr, out);
    sum.decode += t.decode, sum.prepare += t.prepare, sum.render += t.render, sum.encode += t.encode;
    sum.total += t.total;
  }
  const double samples = double(job().frames.size()) * g_per_frame;
  // process CPU time per sample: independent of how much of the machine the
  // scheduler gave us (other load), unlike samples/s
  state.counters["cpu_ms_per_sample"] = 1e3 * (process_cpu_s() - cpu0) / (samples * double(state.iterations()));
  state.counters["samples_per_s"] = benchmark::Counter(samples, benchmark::Counter::kIsIterationInvariantRate);
  const double per = 1e3 / (samples * double(state.iterations()));  // s → ms per sample
  state.counters["decode_ms"] = sum.decode * per;
  state.counters["prepare_ms"] = sum.prepare * per;
  state.counters["render_ms"] = sum.render * per;
  state.counters["encode_ms"] = sum.encode * per;
  state.counters["decode_share"] = sum.decode / sum.total;
  state.counters["encode_share"] = sum.encode / sum.total;
  fs::remove_all(out);
}
BENCHMARK(BM_AugmentFiles)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond)->MinTime(2.0);

void BM_AugmentInMemory(benchmark::State& state) {
  const int threads = static_cast<int>(state.range(0));
  cv::setNumThreads(1);
  std::vector<cv::Mat> decoded;
  for (const auto& f : job().frames) decoded.push_back(read_image_fast(f));
  run_pass(threads, false, &decoded, {});  // warm-up, as in BM_AugmentFiles
  for (auto _ : state) run_pass(threads, false, &decoded, {});
  const double samples = double(job().frames.size()) * g_per_frame;
  state.counters["samples_per_s"] = benchmark::Counter(samples, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_AugmentInMemory)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond)->MinTime(2.0);

void BM_PrepareFrame(benchmark::State& state) {
  cv::setNumThreads(1);
  SourceFrame src;
  src.image = read_image_fast(job().frames[0]);
  PreparedFrame frame;
  for (auto _ : state) prepare_frame(src, job().settings, frame);
}
BENCHMARK(BM_PrepareFrame)->Unit(benchmark::kMillisecond);

void BM_RenderSample(benchmark::State& state) {
  cv::setNumThreads(1);
  SourceFrame src;
  src.image = read_image_fast(job().frames[0]);
  PreparedFrame frame;
  prepare_frame(src, job().settings, frame);
  RenderBuffers buffers;
  cv::Mat image;
  Keypoints labels;
  int k = 0;
  for (auto _ : state) {
    const SampleParams p = draw_sample_params(1, std::to_string(k++ % 64), DrawOptions{}, job().library, {640, 512});
    render_sample(frame, p, job().library.canvas(job().library.index_of(p.background)), job().settings, buffers,
                  image, labels);
  }
}
BENCHMARK(BM_RenderSample)->Unit(benchmark::kMillisecond);

// One procedural floor canvas at the job's side (824 px for 640×512), one
// thread; arg = BackgroundKind. The default library builds 8 of each kind,
// lazily, the first time a sample draws it: a whole job's start-up share.
void BM_ProceduralBackground(benchmark::State& state) {
  cv::setNumThreads(1);
  const auto kind = static_cast<BackgroundKind>(state.range(0));
  state.SetLabel(std::string(to_string(kind)));
  const int side = canvas_side_for(640, 512);
  uint64_t seed = 1;
  for (auto _ : state) {
    const cv::Mat c = render_procedural_background(kind, seed++, side);
    benchmark::DoNotOptimize(c.data);
  }
}
BENCHMARK(BM_ProceduralBackground)->DenseRange(0, 4)->Unit(benchmark::kMillisecond);

// Codec costs, one thread: arg 0 = OpenCV (libpng + zlib, what the python
// baseline uses), 1 = core/png_codec.h (libdeflate inflate; RLE deflate coder). Decode: one source
// frame; encode: one rendered 640×512 sample (file size as a counter).
void BM_DecodeFrame(benchmark::State& state) {
  cv::setNumThreads(1);
  const fs::path f = job().frames[0];
  for (auto _ : state) {
    const cv::Mat m = state.range(0) ? read_image_fast(f) : cv::imread(f.string(), cv::IMREAD_UNCHANGED);
    benchmark::DoNotOptimize(m.data);
  }
}
BENCHMARK(BM_DecodeFrame)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

void BM_EncodeSamplePng(benchmark::State& state) {
  cv::setNumThreads(1);
  SourceFrame src;
  src.image = read_image_fast(job().frames[0]);
  PreparedFrame frame;
  prepare_frame(src, job().settings, frame);
  RenderBuffers buffers;
  cv::Mat image;
  Keypoints labels;
  const SampleParams p = draw_sample_params(1, "0/0", DrawOptions{}, job().library, {640, 512});
  render_sample(frame, p, job().library.canvas(job().library.index_of(p.background)), job().settings, buffers, image,
                labels);
  std::vector<uint8_t> bytes;
  for (auto _ : state) {
    if (state.range(0))
      encode_png_fast(image, bytes);
    else
      cv::imencode(".png", image, bytes);  // cv::imwrite's defaults: Sub filter, zlib level 1, Z_RLE
  }
  state.counters["bytes"] = double(bytes.size());
}
BENCHMARK(BM_EncodeSamplePng)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  std::vector<char*> rest = {argv[0]};
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--prepare") && i + 1 < argc) {
      prepare_inputs(argv[++i], 8);
      return 0;
    } else if (!std::strcmp(argv[i], "--inputs") && i + 1 < argc) {
      g_inputs = argv[++i];
    } else if (!std::strcmp(argv[i], "--per-frame") && i + 1 < argc) {
      g_per_frame = std::atoi(argv[++i]);
    } else if (!std::strcmp(argv[i], "--format") && i + 1 < argc) {
      g_format = argv[++i];
      if (g_format != "png" && g_format != "jpg") {
        std::fprintf(stderr, "--format: expected png or jpg, got '%s'\n", g_format.c_str());
        return 2;
      }
    } else {
      rest.push_back(argv[i]);
    }
  }
  if (g_inputs.empty()) {
    std::fprintf(stderr, "usage: bench_augment --prepare DIR | --inputs DIR [--per-frame K] [--format png|jpg] [benchmark flags]\n");
    return 2;
  }
  tune_allocator_for_batch();  // as the CLI's batch does (augment/batch.h)
  int n = static_cast<int>(rest.size());
  benchmark::Initialize(&n, rest.data());
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
