#pragma once
// A reader of stored frame paths (core/frame_source.h: a still, or
// "<video>#<frame>") that keeps the last few images it read, for the stages
// that walk the store's records: a camera's own record and the mirrored record
// made from the same image come one after the other and want the same pixels.
// Without it the second read of a video frame is a seek back to the key frame
// and a decode from there (~20-40 ms for a 1280x1024 mp4v frame, against ~1 ms
// in order), and a still decodes twice.
//
// The images returned share their pixels with the kept copy: do not write
// into them (clone first). One thread at a time.

#include <cstddef>
#include <deque>
#include <filesystem>
#include <string>
#include <utility>

#include <opencv2/core.hpp>

#include "core/frame_source.h"

namespace egocap::storage {

class RecentFrameReader {
 public:
  /// Keeps the last `kept` images (≥ 1): four cover two cameras a frame apart.
  explicit RecentFrameReader(size_t kept = 4) : kept_(kept < 1 ? 1 : kept) {}

  /// The pixels of `stored`, as StoredFrameReader::read gives them (InputError
  /// naming the path when it does not decode; nothing is kept then).
  cv::Mat read(const std::filesystem::path& stored) {
    const std::string key = stored.string();
    for (const auto& [k, image] : recent_)
      if (k == key) return image;
    cv::Mat image = reader_.read(stored);
    if (recent_.size() >= kept_) recent_.pop_front();
    recent_.emplace_back(key, image);
    return image;
  }

  /// Whether `stored` is one of the kept images (a read would not decode).
  bool holds(const std::filesystem::path& stored) const {
    const std::string key = stored.string();
    for (const auto& entry : recent_)
      if (entry.first == key) return true;
    return false;
  }

 private:
  size_t kept_;
  StoredFrameReader reader_;
  std::deque<std::pair<std::string, cv::Mat>> recent_;
};

}  // namespace egocap::storage
