#include "capture/track.h"

#include <thread>

#include <opencv2/imgcodecs.hpp>

#include "capture/rig.h"
#include "core/error.h"
#include "core/image_io.h"

namespace egocap {
namespace fs = std::filesystem;

std::string to_string(FrameImageStatus s) {
  switch (s) {
    case FrameImageStatus::ok: return "ok";
    case FrameImageStatus::missing: return "missing";
    case FrameImageStatus::unreadable: return "unreadable";
  }
  return "missing";
}

FrameReader::FrameReader(ViewSource source) : source_(std::move(source)) {}

std::string FrameReader::path_of(int frame) const {
  if (source_.images) return source_.frame_path(frame).string();
  return source_.video->string() + "#" + std::to_string(frame);
}

FrameImageStatus FrameReader::probe(int frame) {
  if (source_.images) {
    const fs::path p = source_.frame_path(frame);
    std::error_code ec;
    return fs::is_regular_file(p, ec) && fs::file_size(p, ec) > 0 ? FrameImageStatus::ok : FrameImageStatus::missing;
  }
  if (video_frames_ < 0) {
    cv::VideoCapture cap(source_.video->string());
    video_frames_ = cap.isOpened() ? static_cast<int>(cap.get(cv::CAP_PROP_FRAME_COUNT)) : 0;
  }
  return frame < video_frames_ ? FrameImageStatus::ok : FrameImageStatus::missing;
}

cv::Mat FrameReader::read(int frame, FrameImageStatus* status, std::string* message) {
  const auto fail = [&](FrameImageStatus s, const std::string& m) {
    *status = s;
    if (message) *message = m;
    return cv::Mat();
  };
  if (source_.images) {
    const fs::path p = source_.frame_path(frame);
    if (!fs::is_regular_file(p)) return fail(FrameImageStatus::missing, p.string() + ": no such file");
    try {
      cv::Mat m = read_image(p);
      if (m.empty()) return fail(FrameImageStatus::unreadable, p.string() + ": empty image");
      *status = FrameImageStatus::ok;
      return m;
    } catch (const std::exception& e) {
      return fail(FrameImageStatus::unreadable, e.what());
    }
  }
  if (!video_) {
    video_ = std::make_unique<cv::VideoCapture>(source_.video->string());
    next_video_frame_ = 0;
  }
  if (!video_->isOpened()) return fail(FrameImageStatus::unreadable, source_.video->string() + ": cannot open video");
  if (frame != next_video_frame_) {
    video_->set(cv::CAP_PROP_POS_FRAMES, frame);
    next_video_frame_ = frame;
  }
  cv::Mat m;
  const bool ok = video_->read(m);
  ++next_video_frame_;
  if (!ok || m.empty())
    return fail(FrameImageStatus::missing, fmt::format("{}: no frame {}", source_.video->string(), frame));
  *status = FrameImageStatus::ok;
  return m;
}

Rigid3 session_board_from_rig(const Session& session) {
  if (!session.rig) return Rigid3::identity();
  return load_rig(*session.rig).board_from_rig();
}

RigTracker::RigTracker(const Session& session, const std::string& sequence, TrackOptions options)
    : board_(Board::load(session.board)), options_(options) {
  const SessionSequence* seq = session.find_sequence(sequence);
  if (!seq) throw_input_error(session.root.string(), "no sequence '{}' in the session", sequence);
  num_frames_ = seq->num_frames;
  for (const auto& [cam, src] : seq->static_views) {
    const SessionStaticCamera* c = session.find_static_camera(cam);
    if (!c)
      throw_input_error(session.root.string(), "sequence '{}': view '{}' has no calibration in /static_cameras",
                        sequence, cam);
    views_.push_back(load_static_view(cam, c->calibration));
    readers_.emplace_back(src);
    detectors_.emplace_back(board_, options_.detector);
  }
  if (views_.empty()) throw_input_error(session.root.string(), "sequence '{}' has no static views", sequence);
  board_from_rig_ = session_board_from_rig(session);
}

std::vector<ViewObservations> detect_parallel(std::vector<BoardDetector>& detectors,
                                              const std::vector<cv::Mat>& images, int threads) {
  std::vector<ViewObservations> obs(images.size());
  const size_t n_threads = static_cast<size_t>(std::max(1, threads));
  const auto work = [&](size_t start) {
    for (size_t v = start; v < images.size(); v += n_threads) {
      obs[v].view = static_cast<int>(v);
      if (!images[v].empty()) obs[v].corners = detectors[v].detect(images[v]).corners;
    }
  };
  std::vector<std::thread> pool;
  for (size_t t = 1; t < n_threads; ++t) pool.emplace_back(work, t);
  work(0);
  for (auto& t : pool) t.join();
  return obs;
}

std::vector<ViewObservations> RigTracker::detect_views(const std::vector<cv::Mat>& images) {
  return detect_parallel(detectors_, images, 2);
}

TrackedFrame RigTracker::track(int frame) {
  TrackedFrame out;
  std::vector<cv::Mat> images(views_.size());
  for (size_t v = 0; v < views_.size(); ++v) {
    FrameImageStatus st = FrameImageStatus::ok;
    std::string msg;
    images[v] = readers_[v].read(frame, &st, &msg);
    out.image_status[views_[v].name] = st;
    if (st != FrameImageStatus::ok) out.image_message[views_[v].name] = msg;
  }
  std::vector<ViewObservations> obs = detect_views(images);
  for (size_t v = 0; v < views_.size(); ++v) out.corners_seen[views_[v].name] = static_cast<int>(obs[v].corners.size());
  std::erase_if(obs, [](const ViewObservations& o) { return o.corners.empty(); });
  out.pose = solve_board_pose(board_, views_, obs, board_from_rig_, options_.pose);
  out.pose.frame = frame;
  return out;
}

}  // namespace egocap
