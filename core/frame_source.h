#pragma once
// Frames of a recording: what a stored frame path means, and how its pixels
// are read. Every room that reads a frame it finds in the store (annotate,
// augment, the exports, the viewer, validate, capture) reads it here.
//
// A frame is either
//   - a still: one image file (core/image_io.h decodes it; PNGs of the fast
//     kinds through core/png_codec.h's read_image_fast), or
//   - frame n of a video, stored as "<video file>#<n>": n is 0-based (the
//     first frame the video decodes to is #0), written in decimal without
//     sign or padding by format_frame_path.
//
// The rule for '#' (a still's name may contain one): a path is a video frame
// only when it does not itself name an existing file and the part before its
// last '#' does (a regular file). Then the part after that '#' must be a
// non-negative decimal integer that fits an int (InputError otherwise). Any
// other path is a still, whether or not it exists ("a#1.png" is a still; so is
// "clip.mp4#3" when clip.mp4 does not exist — reading it then says so).
//
// Pixels come back as the codec gives them: a still grey (1 channel) or BGR(A),
// 8 or 16 bit; a video frame 8-bit BGR, as cv::VideoCapture decodes it (a
// lossy codec's pixels differ from the stills it was made from).
//
// Cost: read_frame on a video frame opens the video and seeks (the backend
// decodes from the key frame before it: ~the group of pictures); a reader of
// many consecutive frames of one video uses FrameSource, which reads them in
// order without seeking.
//
// Threading: the free functions may be called from any thread; a FrameSource
// is used by one thread at a time.

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>

namespace cv {
class VideoCapture;
}

namespace egocap {

/// What became of reading a frame. Neither failure is fatal to a job.
enum class FrameStatus {
  kOk,
  kMissing,     ///< no such file, or a frame past the video's end
  kUnreadable,  ///< the file exists but does not decode (or the video does not open)
};
std::string_view to_string(FrameStatus status);

/// A stored frame path, taken apart (parse_frame_path).
struct FramePath {
  std::filesystem::path file;      ///< the still, or the video
  std::optional<int> video_frame;  ///< 0-based frame of `file` when it is a video frame
};

/// "<video>#<frame>": the stored path of frame `frame` (0-based) of `video`.
/// InputError naming the video when frame < 0.
std::string format_frame_path(const std::filesystem::path& video, int frame);

/// The still or video frame a stored path names, by the rule above (it looks
/// at the filesystem). InputError naming the path when the part before its
/// last '#' is an existing file and the part after is not a non-negative
/// decimal integer that fits an int.
FramePath parse_frame_path(const std::filesystem::path& stored);

/// Whether the file behind a stored frame path exists (a regular file): after a
/// failed read, kUnreadable when it does, kMissing when not. No decoding.
bool frame_file_exists(const std::filesystem::path& stored);

/// The pixels of a stored frame path: a still through read_image_fast (the
/// fast PNG path), a video frame by seeking to it. InputError naming the path
/// when the file is missing, does not decode, or the video has no such frame.
cv::Mat read_frame(const std::filesystem::path& stored);
/// As read_frame, decoding into `image`: a still through read_image_into (a
/// PNG or JPEG reuses its buffer when its size and type fit), a video frame
/// through cv::VideoCapture::read into it. For the viewer.
void read_frame_into(const std::filesystem::path& stored, cv::Mat& image);

/// What a video's container states about it (cv::VideoCapture's properties).
struct VideoInfo {
  int frames = 0;             ///< frame count (0 when the container does not state it)
  double frame_rate_hz = 0;   ///< frames per second (0 when not stated)
  int width = 0, height = 0;  ///< frame size, pixels
};

/// The container's figures for `file`; InputError naming the file when it does
/// not open as a video. No frame is decoded.
VideoInfo probe_video(const std::filesystem::path& file);

/// The frames of one camera view of one sequence, read in any order, fastest in
/// order: an image sequence (a printf pattern such as ".../%06d.png", frame f
/// being the file of index first_index + f) or a video (frame f is the f-th
/// decoded frame). A video stays open between reads; reading frame f after f-1
/// decodes one frame, any other order seeks. Move-only.
class FrameSource {
 public:
  static FrameSource image_sequence(std::filesystem::path pattern, int first_index = 0);
  static FrameSource video(std::filesystem::path file);
  FrameSource(FrameSource&&) noexcept;
  FrameSource& operator=(FrameSource&&) noexcept;
  ~FrameSource();

  bool is_video() const { return is_video_; }
  /// The pattern or the video file, as given.
  const std::filesystem::path& path() const { return path_; }
  /// The stored path of frame `frame` (0-based): the image file of an image
  /// sequence, format_frame_path(video, frame) for a video. InputError for frame < 0.
  std::string path_of(int frame) const;
  /// Existence only, no decoding (what ingest records): an image file that is
  /// a non-empty regular file; a video frame below the video's frame count
  /// (as the container states it; 0 when the video does not open).
  FrameStatus probe(int frame);
  /// Frame `frame` (0-based); an empty Mat with `status` set when not ok and
  /// `message` (when given) saying why, naming the file and frame.
  cv::Mat read(int frame, FrameStatus* status, std::string* message = nullptr);
  /// As read, decoding into `image`, whose buffer is reused when its size and
  /// type fit (a still through read_image_into, a video frame through
  /// cv::VideoCapture::read): a 1280x1024 frame decoded into a fresh buffer
  /// pays the page faults of 4 MB every time, ~20 % of track-rig on a video
  /// session. Returns status == kOk; otherwise `image` is released (empty).
  bool read_into(int frame, cv::Mat& image, FrameStatus* status, std::string* message = nullptr);

 private:
  FrameSource(std::filesystem::path path, bool is_video, int first_index);

  std::filesystem::path path_;
  bool is_video_ = false;
  int first_index_ = 0;
  std::unique_ptr<cv::VideoCapture> video_;  ///< opened on the first read
  int next_video_frame_ = 0;                 ///< the frame video_->read gives next
  int video_frames_ = -1;                    ///< the container's frame count, once probed
};

/// Reads stored frame paths (stills and "<video>#<n>") in whatever order a
/// stage walks the store, keeping one FrameSource open per video: the frames
/// of a video read in increasing order decode one after the other (a small
/// forward gap is read through), where read_frame opens the video and seeks
/// from the key frame before every time (a 1280x1024 mp4v frame: ~1 ms in
/// order, ~20-40 ms by seek). Stills read as read_frame reads them. At most
/// kMaxOpenVideos stay open (the least recently read is closed first). One
/// thread at a time.
class StoredFrameReader {
 public:
  static constexpr size_t kMaxOpenVideos = 16;
  /// The pixels, as read_frame gives them; InputError naming the stored path
  /// when the file is missing, does not decode, or the video has no such frame.
  cv::Mat read(const std::filesystem::path& stored);

 private:
  struct OpenVideo {
    std::filesystem::path file;
    FrameSource source;
    uint64_t last_use = 0;
  };
  std::vector<OpenVideo> videos_;
  uint64_t uses_ = 0;
};

}  // namespace egocap
