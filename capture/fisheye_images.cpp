#include "capture/fisheye_images.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <thread>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "capture/board_type.h"
#include "core/error.h"
#include "core/frame_source.h"
#include "core/image_io.h"

namespace egocap::capture {
namespace fs = std::filesystem;

namespace {

cv::Mat to_gray(const cv::Mat& img) {
  if (img.channels() == 1) return img;
  cv::Mat g;
  cv::cvtColor(img, g, img.channels() == 4 ? cv::COLOR_BGRA2GRAY : cv::COLOR_BGR2GRAY);
  return g;
}

}  // namespace

std::vector<CalibrationFrame> read_calibration_frames(const fs::path& source, int video_stride) {
  if (video_stride < 1) throw_input_error(source.string(), "video stride: expected >= 1, got {}", video_stride);
  std::vector<CalibrationFrame> frames;
  if (!fs::exists(source)) throw_input_error(source.string(), "no such file or folder (expected images or a video)");
  if (fs::is_directory(source)) {
    std::vector<fs::path> files;
    for (const auto& entry : fs::directory_iterator(source))
      if (entry.is_regular_file() && is_still_image_file(entry.path())) files.push_back(entry.path());
    std::sort(files.begin(), files.end());
    for (const auto& f : files) {
      frames.push_back({f.filename().string(), read_image_opencv(f, cv::IMREAD_GRAYSCALE)});
    }
    if (frames.empty())
      throw_input_error(source.string(), "folder holds no images (.png .jpg .jpeg .bmp .tif .tiff)");
  } else {
    FrameSource video = FrameSource::video(source);
    FrameStatus status = FrameStatus::kOk;
    for (int i = 0;; ++i) {
      const cv::Mat img = video.read(i, &status);  // in order: no seeking
      if (status == FrameStatus::kUnreadable)
        throw_input_error(source.string(), "cannot open as a video (and it is not a folder)");
      if (status != FrameStatus::kOk) break;
      if (i % video_stride) continue;
      frames.push_back({format_frame_path(source.filename(), i), to_gray(img).clone()});
    }
    if (frames.empty()) throw_input_error(source.string(), "video has no frames");
  }
  for (const auto& f : frames)
    if (f.gray.size() != frames.front().gray.size())
      throw_input_error(f.name, "image is {}x{} but {} is {}x{}: one camera's images must share a size",
                        f.gray.cols, f.gray.rows, frames.front().name, frames.front().gray.cols,
                        frames.front().gray.rows);
  return frames;
}

BoardObservation detect_calibration_board(const CalibrationFrame& frame, const Board& board,
                                          const FisheyeDetectionOptions& options) {
  BoardObservation obs;
  obs.image_name = frame.name;
  const BoardTypeInfo& type = board_type_info(board.type());
  for (const CornerObservation& c : type.detect_fisheye_calibration(frame.gray, board, options.try_sb)) {
    const auto point = board.corner_point(c.corner_id);
    if (!point) continue;
    obs.corners_px.push_back(c.uv_px);
    obs.points_in_board.push_back(*point);
  }
  return obs;
}

FisheyeCalibrationResult calibrate_fisheye_frames(const std::vector<CalibrationFrame>& frames, const Board& board,
                                               const OCamCalibrationOptions& options,
                                               const FisheyeDetectionOptions& detection) {
  options.validate();
  detection.validate();
  if (frames.empty()) throw_input_error("fisheye calibration", "no images given");
  FisheyeCalibrationResult run;
  run.num_frames = static_cast<int>(frames.size());
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<BoardObservation> obs(frames.size());
  std::atomic<size_t> next{0};
  auto worker = [&] {
    for (size_t i = next++; i < frames.size(); i = next++) obs[i] = detect_calibration_board(frames[i], board, detection);
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < detection.num_threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  run.detection_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  for (const auto& o : obs) run.num_detected += o.corners_px.empty() ? 0 : 1;
  if (run.num_detected == 0)
    throw_input_error("fisheye calibration",
                      "the board ({}) was not found in any of the {} images: check that the board file matches the "
                      "printed target (checkerboards: inner corner counts, not squares; AprilTag grids: family, "
                      "first id, layout) and that the board is visible in some images",
                      board_type_info(board.type()).describe(board),
                      frames.size());
  try {
    run.result = calibrate_ocam(obs, frames.front().gray.cols, frames.front().gray.rows, options);
  } catch (const InputError& e) {
    throw InputError(fmt::format("{} (board found in {} of {} images)", e.what(), run.num_detected, frames.size()));
  }
  for (size_t i = 0; i < obs.size(); ++i) {
    if (!obs[i].corners_px.empty()) continue;
    auto& ir = run.result.images[i];
    ir.rejection = "board not found";
    ir.detail = "the detector found no complete board";
  }
  // What the lens lights: the polynomials' valid range is the observed corners
  // plus a margin, not where the lens ends; the calibration images show that.
  ImageCircleMeter meter;
  for (const auto& f : frames) meter.add(f.gray, f.name);
  run.image_circle = meter.measure();
  if (run.image_circle.circle) {
    run.result.camera.image_circle = run.image_circle.circle;
    run.image_circle_angles = image_circle_angles(run.result.camera, *run.image_circle.circle);
  }
  return run;
}

void FisheyeDetectionOptions::validate(const std::string& where) const {
  if (num_threads < 1) throw_input_error(where, "num_threads: expected >= 1, got {}", num_threads);
}

nlohmann::json FisheyeCalibrationResult::to_json() const {
  nlohmann::json j = result.to_json();
  j["detection_time_s"] = detection_time_s;
  j["image_circle"] = image_circle_json();
  return j;
}

std::string FisheyeCalibrationResult::brief() const {
  return fmt::format("rms_px {:.4f} used_images {} of {} observed_fov_deg {:.2f}", result.rms_px,
                     result.num_used_images, result.images.size(), rad_to_deg(result.observed_max_angle_rad));
}

nlohmann::json FisheyeCalibrationResult::image_circle_json() const {
  nlohmann::json j = image_circle.to_json();
  if (image_circle_angles) {
    j["rim_angle_deg"] = {rad_to_deg(image_circle_angles->min_rad), rad_to_deg(image_circle_angles->max_rad)};
    j["rim_points_beyond_valid_fov"] = image_circle_angles->beyond_valid_fov;
  }
  return j;
}

}  // namespace egocap::capture
