#include "capture/track.h"

#include <algorithm>
#include <cmath>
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

cv::Rect predict_board_roi(const Board& board, const StaticView& view, const Rigid3& world_from_board,
                           double margin_frac, int margin_px) {
  const Rigid3 cam_from_board = view.cam_from_world * world_from_board;
  const cv::Rect image(0, 0, view.camera.width, view.camera.height);
  // Camera centre in the board frame: z < 0 is the printed side (board z points into it).
  if (cam_from_board.inverse().translation.z() >= 0) return {};
  const Vec2 lo = board.min_xy_m(), hi = board.max_xy_m();
  double u0 = 1e18, v0 = 1e18, u1 = -1e18, v1 = -1e18;
  for (const Vec2& c : {lo, Vec2(hi.x(), lo.y()), hi, Vec2(lo.x(), hi.y())}) {
    const Vec3 p = cam_from_board * Vec3(c.x(), c.y(), 0);
    const auto uv = p.z() > 0 ? view.camera.project(p) : std::nullopt;
    if (!uv) return image;
    u0 = std::min(u0, uv->x()), v0 = std::min(v0, uv->y()), u1 = std::max(u1, uv->x()), v1 = std::max(v1, uv->y());
  }
  const double mu = margin_frac * (u1 - u0) + margin_px, mv = margin_frac * (v1 - v0) + margin_px;
  const double x0 = std::clamp(u0 - mu, -1.0, image.width + 1.0), x1 = std::clamp(u1 + mu, -1.0, image.width + 1.0);
  const double y0 = std::clamp(v0 - mv, -1.0, image.height + 1.0), y1 = std::clamp(v1 + mv, -1.0, image.height + 1.0);
  const cv::Rect r(static_cast<int>(std::floor(x0)), static_cast<int>(std::floor(y0)),
                   static_cast<int>(std::ceil(x1 - x0)), static_cast<int>(std::ceil(y1 - y0)));
  return r & image;
}

std::vector<ViewObservations> detect_parallel(std::vector<BoardDetector>& detectors,
                                              const std::vector<cv::Mat>& images, int threads,
                                              const std::vector<cv::Rect>* rois) {
  std::vector<ViewObservations> obs(images.size());
  const size_t n_threads = static_cast<size_t>(std::max(1, threads));
  const auto work = [&](size_t start) {
    for (size_t v = start; v < images.size(); v += n_threads) {
      obs[v].view = static_cast<int>(v);
      if (images[v].empty()) continue;
      if (!rois) {
        obs[v].corners = detectors[v].detect(images[v]).corners;
      } else if (v < rois->size() && !(*rois)[v].empty()) {
        obs[v].corners = detectors[v].detect(images[v], (*rois)[v]).corners;
      }
    }
  };
  std::vector<std::thread> pool;
  for (size_t t = 1; t < n_threads; ++t) pool.emplace_back(work, t);
  work(0);
  for (auto& t : pool) t.join();
  return obs;
}

std::vector<ViewObservations> RigTracker::detect_views(const std::vector<cv::Mat>& images,
                                                       const std::vector<cv::Rect>* rois) {
  return detect_parallel(detectors_, images, 2, rois);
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
  const auto detect_and_solve = [&](const std::vector<cv::Rect>* rois) {
    std::vector<ViewObservations> obs = detect_views(images, rois);
    for (size_t v = 0; v < views_.size(); ++v) out.corners_seen[views_[v].name] = static_cast<int>(obs[v].corners.size());
    std::erase_if(obs, [](const ViewObservations& o) { return o.corners.empty(); });
    out.pose = solve_board_pose(board_, views_, obs, board_from_rig_, options_.pose);
    out.observations = std::move(obs);
  };
  const int age = frame - last_pose_frame_;
  const bool predict = options_.predict_roi && last_pose_frame_ >= 0 && age >= 1 && age <= options_.roi_max_age_frames;
  if (predict) {
    std::vector<cv::Rect> rois;
    for (const auto& v : views_)
      rois.push_back(predict_board_roi(board_, v, last_world_from_board_, options_.roi_margin_frac,
                                       options_.roi_margin_px));
    detect_and_solve(&rois);
    out.roi_search = out.pose.status != RigPoseStatus::missing;
  }
  if (!out.roi_search) detect_and_solve(nullptr);  // no prediction, or lost: full images
  if (out.pose.status == RigPoseStatus::ok || out.pose.status == RigPoseStatus::single_view) {
    last_world_from_board_ = out.pose.world_from_board;
    last_pose_frame_ = frame;
  }
  out.pose.frame = frame;
  return out;
}

}  // namespace egocap
