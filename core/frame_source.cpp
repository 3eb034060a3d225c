#include "core/frame_source.h"

#include <algorithm>
#include <charconv>
#include <cstdio>
#include <system_error>

#include <fmt/format.h>
#include <opencv2/videoio.hpp>

#include "core/error.h"
#include "core/image_io.h"
#include "core/png_codec.h"

namespace egocap {
namespace fs = std::filesystem;

namespace {

bool is_file(const fs::path& p) {
  std::error_code ec;
  return fs::is_regular_file(p, ec);
}

/// Opens `video` and reads frame `frame` into `image` (seeking unless it is
/// the first); InputError naming the stored path when it cannot.
void read_video_frame(const fs::path& video, int frame, cv::Mat& image) {
  const std::string stored = format_frame_path(video, frame);
  cv::VideoCapture cap(video.string());
  if (!cap.isOpened()) throw_input_error(stored, "cannot open '{}' as a video", video.string());
  if (frame > 0) cap.set(cv::CAP_PROP_POS_FRAMES, frame);
  if (!cap.read(image) || image.empty())
    throw_input_error(stored, "the video has no frame {} (frames are counted from 0)", frame);
}

/// Before a still is decoded: a path with a '#' that names no file gets a
/// message saying what it could have meant (any other failure is the image
/// codec's, core/image_io.h, naming the file).
void check_still(const fs::path& stored) {
  const std::string s = stored.string();
  const auto hash = s.rfind('#');
  if (hash == std::string::npos || hash == 0 || is_file(stored)) return;
  throw_input_error(s, "no such file (neither a still nor a frame of an existing video '{}')", s.substr(0, hash));
}

}  // namespace

std::string_view to_string(FrameStatus status) {
  switch (status) {
    case FrameStatus::kOk: return "ok";
    case FrameStatus::kMissing: return "missing";
    case FrameStatus::kUnreadable: return "unreadable";
  }
  return "unknown";
}

std::string format_frame_path(const fs::path& video, int frame) {
  if (frame < 0) throw_input_error(video.string(), "frame {}: expected a frame number >= 0", frame);
  return video.string() + "#" + std::to_string(frame);
}

FramePath parse_frame_path(const fs::path& stored) {
  if (is_file(stored)) return {stored, std::nullopt};
  const std::string s = stored.string();
  const auto hash = s.rfind('#');
  if (hash == std::string::npos || hash == 0) return {stored, std::nullopt};
  const fs::path video = s.substr(0, hash);
  if (!is_file(video)) return {stored, std::nullopt};
  const std::string_view n(s.data() + hash + 1, s.size() - hash - 1);
  int frame = -1;
  const auto [end, ec] = std::from_chars(n.data(), n.data() + n.size(), frame);
  const bool digits_only = !n.empty() && n.find_first_not_of("0123456789") == std::string_view::npos;
  if (!digits_only || ec != std::errc() || end != n.data() + n.size())
    throw_input_error(s,
                      "expected '<video>#<frame>' with <frame> a non-negative integer below 2^31 (0 = the "
                      "video's first frame), got '#{}' after the video '{}'",
                      n, video.string());
  return {video, frame};
}

bool frame_file_exists(const fs::path& stored) {
  try {
    return is_file(parse_frame_path(stored).file);
  } catch (const InputError&) {
    return true;  // the video exists; its frame number is what is wrong
  }
}

cv::Mat read_frame(const fs::path& stored) {
  const FramePath f = parse_frame_path(stored);
  if (f.video_frame) {
    cv::Mat image;
    read_video_frame(f.file, *f.video_frame, image);
    return image;
  }
  check_still(f.file);
  return read_image_fast(f.file);
}

void read_frame_into(const fs::path& stored, cv::Mat& image) {
  const FramePath f = parse_frame_path(stored);
  if (f.video_frame) return read_video_frame(f.file, *f.video_frame, image);
  check_still(f.file);
  read_image_into(f.file, image);
}

// --- FrameSource -----------------------------------------------------------------

FrameSource::FrameSource(fs::path path, bool is_video, int first_index)
    : path_(std::move(path)), is_video_(is_video), first_index_(first_index) {}
FrameSource::FrameSource(FrameSource&&) noexcept = default;
FrameSource& FrameSource::operator=(FrameSource&&) noexcept = default;
FrameSource::~FrameSource() = default;

FrameSource FrameSource::image_sequence(fs::path pattern, int first_index) {
  return FrameSource(std::move(pattern), false, first_index);
}
FrameSource FrameSource::video(fs::path file) { return FrameSource(std::move(file), true, 0); }

std::string FrameSource::path_of(int frame) const {
  if (is_video_) return format_frame_path(path_, frame);
  if (frame < 0) throw_input_error(path_.string(), "frame {}: expected a frame number >= 0", frame);
  const std::string pat = path_.string();
  const int n = std::snprintf(nullptr, 0, pat.c_str(), first_index_ + frame);
  if (n < 0) throw_input_error(pat, "not a printf pattern of one integer (e.g. '%06d.png')");
  std::string out(static_cast<size_t>(n), '\0');
  std::snprintf(out.data(), out.size() + 1, pat.c_str(), first_index_ + frame);
  return out;
}

VideoInfo probe_video(const fs::path& file) {
  std::error_code ec;
  if (!fs::is_regular_file(file, ec)) throw_input_error(file.string(), "no such video file");
  cv::VideoCapture cap(file.string());
  if (!cap.isOpened()) throw_input_error(file.string(), "does not open as a video (OpenCV's video backends)");
  VideoInfo info;
  info.frames = std::max(0, static_cast<int>(cap.get(cv::CAP_PROP_FRAME_COUNT)));
  info.frame_rate_hz = std::max(0.0, cap.get(cv::CAP_PROP_FPS));
  info.width = static_cast<int>(cap.get(cv::CAP_PROP_FRAME_WIDTH));
  info.height = static_cast<int>(cap.get(cv::CAP_PROP_FRAME_HEIGHT));
  return info;
}

FrameStatus FrameSource::probe(int frame) {
  if (!is_video_) {
    const fs::path p = path_of(frame);
    std::error_code ec;
    return fs::is_regular_file(p, ec) && fs::file_size(p, ec) > 0 ? FrameStatus::kOk : FrameStatus::kMissing;
  }
  if (video_frames_ < 0) {
    cv::VideoCapture cap(path_.string());
    video_frames_ = cap.isOpened() ? static_cast<int>(cap.get(cv::CAP_PROP_FRAME_COUNT)) : 0;
  }
  return frame >= 0 && frame < video_frames_ ? FrameStatus::kOk : FrameStatus::kMissing;
}

cv::Mat FrameSource::read(int frame, FrameStatus* status, std::string* message) {
  cv::Mat m;
  read_into(frame, m, status, message);
  return m;
}

bool FrameSource::read_into(int frame, cv::Mat& image, FrameStatus* status, std::string* message) {
  const auto fail = [&](FrameStatus s, const std::string& m) {
    *status = s;
    if (message) *message = m;
    image.release();
    return false;
  };
  if (!is_video_) {
    const fs::path p = path_of(frame);
    if (!fs::is_regular_file(p)) return fail(FrameStatus::kMissing, p.string() + ": no such file");
    try {
      read_image_into(p, image);
      if (image.empty()) return fail(FrameStatus::kUnreadable, p.string() + ": empty image");
      *status = FrameStatus::kOk;
      return true;
    } catch (const std::exception& e) {
      return fail(FrameStatus::kUnreadable, e.what());
    }
  }
  if (!video_) {
    video_ = std::make_unique<cv::VideoCapture>(path_.string());
    next_video_frame_ = 0;
  }
  if (!video_->isOpened()) return fail(FrameStatus::kUnreadable, path_.string() + ": cannot open video");
  // A few frames ahead: decoding through them is cheaper than a seek, which
  // decodes from the key frame before (mp4v's default group is 12 frames).
  constexpr int kReadThroughFrames = 12;
  if (frame > next_video_frame_ && frame - next_video_frame_ <= kReadThroughFrames) {
    while (next_video_frame_ < frame && video_->grab()) ++next_video_frame_;
  }
  if (frame != next_video_frame_) {
    video_->set(cv::CAP_PROP_POS_FRAMES, frame);
    next_video_frame_ = frame;
  }
  const bool ok = video_->read(image);
  ++next_video_frame_;
  if (!ok || image.empty()) return fail(FrameStatus::kMissing, fmt::format("{}: no frame {}", path_.string(), frame));
  *status = FrameStatus::kOk;
  return true;
}

// --- StoredFrameReader -------------------------------------------------------------

cv::Mat StoredFrameReader::read(const fs::path& stored) {
  const FramePath f = parse_frame_path(stored);
  if (!f.video_frame) return read_frame(stored);
  ++uses_;
  auto it = std::find_if(videos_.begin(), videos_.end(), [&](const OpenVideo& v) { return v.file == f.file; });
  if (it == videos_.end()) {
    if (videos_.size() >= kMaxOpenVideos)
      videos_.erase(std::min_element(videos_.begin(), videos_.end(),
                                     [](const OpenVideo& a, const OpenVideo& b) { return a.last_use < b.last_use; }));
    videos_.push_back({f.file, FrameSource::video(f.file), 0});
    it = videos_.end() - 1;
  }
  it->last_use = uses_;
  cv::Mat image;
  FrameStatus status = FrameStatus::kOk;
  std::string message;
  if (!it->source.read_into(*f.video_frame, image, &status, &message)) {
    if (status == FrameStatus::kUnreadable)
      throw_input_error(stored.string(), "cannot open '{}' as a video", f.file.string());
    throw_input_error(stored.string(), "the video has no frame {} (frames are counted from 0)", *f.video_frame);
  }
  return image;
}

}  // namespace egocap
