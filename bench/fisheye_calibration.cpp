// Fisheye (OCamCalib) calibration time for 30 images at 1280×1024:
// checkerboard detection (2 threads) and the solve (linear estimate, centre
// search, Ceres refinement, inverse polynomial).
//
// The images are rendered here, before timing, from the studio's 180° lens
// (synth/lens.h: equidistant/equisolid blend, off-centre, slight affine) seeing a 10 × 7 inner-corner
// checkerboard (40 mm squares) in 30 poses spread over the field of view,
// 2×2 supersampled, with mild noise. Counters: detected images, RMS, model error
// against the truth over the observed field of view.
//
//   taskset -c 0,1 bench_fisheye_calibration --benchmark_min_time=0.01   (2 cores, one run of each)

#include <random>

#include <benchmark/benchmark.h>
#include <fmt/format.h>
#include <opencv2/core.hpp>

#include "capture/board.h"
#include "capture/fisheye_images.h"
#include "capture/ocam_calibration.h"
#include "synth/lens.h"

namespace {
using namespace egocap;
using namespace egocap::capture;

/// The studio's lens (synth/lens.h): the one `egocap synth` puts on the rig.
OCamCamera true_fisheye() { return synth::make_fisheye_lens(synth::FisheyeLensOptions{}); }

Board bench_board() {
  BoardSpec spec;
  spec.type = BoardType::checkerboard;
  spec.inner_cols = 10;
  spec.inner_rows = 7;
  spec.square_size_m = 0.04;
  return Board::from_spec(spec);
}

/// Renders one view: every pixel's ray (core unproject) meets the board plane.
cv::Mat render(const OCamCamera& cam, const Board& board, const Rigid3& cam_from_board, std::mt19937& rng) {
  const Rigid3 board_from_cam = cam_from_board.inverse();
  const Vec3 normal_in_cam = cam_from_board.rotation_matrix().col(2);
  const double plane_d = normal_in_cam.dot(cam_from_board.translation);
  cv::Mat img(cam.height, cam.width, CV_8UC1);
  std::normal_distribution<double> noise(0.0, 2.0);
  const int ss = 2;
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      double sum = 0;
      for (int i = 0; i < ss; ++i)
        for (int j = 0; j < ss; ++j) {
          const Vec2 px(u - 0.5 + (j + 0.5) / ss, v - 0.5 + (i + 0.5) / ss);
          const auto ray = cam.unproject(px);
          double albedo = 0.35;  // background grey
          if (ray) {
            const double denom = normal_in_cam.dot(*ray);
            if (std::abs(denom) > 1e-9) {
              const double s = plane_d / denom;
              if (s > 0) {
                const Vec3 p = board_from_cam * (*ray * s);
                const double a = board.albedo(p.head<2>());
                if (a >= 0) albedo = a;
              }
            }
          } else {
            albedo = 0.0;  // outside the lens' image circle
          }
          sum += albedo;
        }
      const double value = 20 + 210 * sum / (ss * ss) + noise(rng);
      img.at<uint8_t>(v, u) = cv::saturate_cast<uint8_t>(value);
    }
  }
  return img;
}

struct Dataset {
  OCamCamera truth;
  Board board = bench_board();
  std::vector<CalibrationFrame> frames;
};

const Dataset& dataset() {
  static const Dataset ds = [] {
    Dataset d;
    d.truth = true_fisheye();
    std::mt19937 rng(2024);
    std::uniform_real_distribution<double> uni(0.0, 1.0);
    const Vec3 centre = d.board.centre_m();
    const auto& pts = d.board.corner_points();
    while (d.frames.size() < 30) {
      const int i = static_cast<int>(d.frames.size());
      const double alpha = deg_to_rad(70.0 * std::sqrt((i % 10 + uni(rng)) / 10.0));
      const double phi = 2 * kPi * uni(rng);
      const Vec3 dir(std::sin(alpha) * std::cos(phi), std::sin(alpha) * std::sin(phi), std::cos(alpha));
      const Vec3 z = dir;
      const Vec3 x = z.unitOrthogonal();
      const Mat3 facing = (Mat3() << x, z.cross(x), z).finished();
      const double tilt = deg_to_rad(10.0 + 30.0 * uni(rng));
      const double ta = 2 * kPi * uni(rng);
      const Vec3 axis = facing * Vec3(std::cos(ta), std::sin(ta), 0);
      const Mat3 R = Eigen::AngleAxisd(tilt, axis).toRotationMatrix() * facing *
                     Eigen::AngleAxisd(2 * kPi * uni(rng), Vec3::UnitZ()).toRotationMatrix();
      const Rigid3 cam_from_board(R, dir * (0.45 + 0.35 * uni(rng)) - R * centre);
      bool all_visible = true;  // the classic detector needs the whole board
      for (const Vec3& P : pts) {
        const Vec3 p = cam_from_board * P;
        const auto uv = d.truth.project(p);
        if (!uv || uv->x() < 20 || uv->y() < 20 || uv->x() > d.truth.width - 20 || uv->y() > d.truth.height - 20)
          all_visible = false;
      }
      if (!all_visible) continue;
      d.frames.push_back({fmt::format("render{:02d}", i), render(d.truth, d.board, cam_from_board, rng)});
    }
    return d;
  }();
  return ds;
}

double model_error_px(const OCamCamera& truth, const OCamCamera& est, double max_angle) {
  double worst = 0;
  for (double a = 0; a <= max_angle; a += deg_to_rad(0.5))
    for (double phi = 0; phi < 2 * kPi; phi += deg_to_rad(2.0)) {
      const Vec3 ray(std::sin(a) * std::cos(phi), std::sin(a) * std::sin(phi), std::cos(a));
      const auto t = truth.project(ray);
      const auto e = est.project(ray);
      if (t && e) worst = std::max(worst, (*t - *e).norm());
    }
  return worst;
}

void BM_FisheyeCalibration30Images(benchmark::State& state) {
  const Dataset& d = dataset();
  OCamCalibrationOptions opt;
  opt.num_threads = 2;
  FisheyeDetectionOptions det;
  det.num_threads = 2;
  FisheyeCalibrationResult run;
  for (auto _ : state) {
    run = calibrate_fisheye_frames(d.frames, d.board, opt, det);
    benchmark::DoNotOptimize(run.result.camera.pol.data());
  }
  const auto& rep = run.result;
  state.counters["detect_s"] = run.detection_time_s;
  state.counters["solve_s"] = rep.solve_time_s;
  state.counters["detected"] = run.num_detected;
  state.counters["used"] = rep.num_used_images;
  state.counters["rms_px"] = rep.rms_px;
  state.counters["fov_deg"] = rad_to_deg(rep.observed_max_angle_rad);
  state.counters["model_err_px"] = model_error_px(d.truth, run.result.camera, rep.observed_max_angle_rad);
}
BENCHMARK(BM_FisheyeCalibration30Images)->Unit(benchmark::kMillisecond)->UseRealTime();

// The solve alone on the detected corners (no image work).
void BM_FisheyeSolveOnly30Images(benchmark::State& state) {
  const Dataset& d = dataset();
  std::vector<BoardObservation> obs;
  for (const auto& f : d.frames) obs.push_back(detect_calibration_board(f, d.board));
  OCamCalibrationOptions opt;
  opt.num_threads = 2;
  for (auto _ : state) {
    auto res = calibrate_ocam(obs, d.truth.width, d.truth.height, opt);
    benchmark::DoNotOptimize(res.camera.pol.data());
  }
}
BENCHMARK(BM_FisheyeSolveOnly30Images)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
