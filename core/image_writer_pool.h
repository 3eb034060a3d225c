#pragma once
// Images encoded and written on worker threads while the caller goes on
// decoding the next ones: what an export that writes one image per record
// (a video frame, a mirrored view) needs to use more than one core.
//
// put() hands over an image (the pool keeps its own reference: the caller may
// drop or reuse its cv::Mat header, not write into its pixels) and a path;
// a worker writes it with write_image_fast (atomic: temporary, then rename).
// At most `depth` images wait, so memory stays bounded (put() blocks). The
// first failure (a full disk: JobError naming the file) stops the pool: the
// next put() or finish() rethrows it, and images not yet written are dropped —
// their files do not appear, as with a failed synchronous write.
//
// finish() waits for every image put so far; call it before publishing
// anything that names the images (an index file). The destructor finishes
// too, but swallows a failure: call finish() to learn of it.

#include <condition_variable>
#include <deque>
#include <exception>
#include <filesystem>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

namespace egocap {

class ImageWriterPool {
 public:
  /// `threads` workers (0: one per hardware thread), at most `depth` images waiting.
  explicit ImageWriterPool(int threads = 0, size_t depth = 8);
  ImageWriterPool(const ImageWriterPool&) = delete;
  ImageWriterPool& operator=(const ImageWriterPool&) = delete;
  ~ImageWriterPool();

  void put(std::filesystem::path path, cv::Mat image);
  void finish();

 private:
  void work();
  void rethrow_failure();

  std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<std::pair<std::filesystem::path, cv::Mat>> queue_;
  size_t depth_;
  int busy_ = 0;
  bool stopping_ = false;
  std::exception_ptr failure_;
  std::vector<std::thread> workers_;
};

}  // namespace egocap
