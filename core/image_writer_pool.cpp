#include "core/image_writer_pool.h"

#include <algorithm>

#include "core/png_codec.h"

namespace egocap {

ImageWriterPool::ImageWriterPool(int threads, size_t depth) : depth_(std::max<size_t>(1, depth)) {
  const int n = threads > 0 ? threads : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  for (int i = 0; i < n; ++i) workers_.emplace_back([this] { work(); });
}

ImageWriterPool::~ImageWriterPool() {
  try {
    finish();
  } catch (...) {
    // finish() is how a caller learns of a failure; a destructor must not throw.
  }
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  changed_.notify_all();
  for (auto& t : workers_) t.join();
}

void ImageWriterPool::rethrow_failure() {
  if (failure_) std::rethrow_exception(failure_);
}

void ImageWriterPool::put(std::filesystem::path path, cv::Mat image) {
  std::unique_lock lock(mutex_);
  changed_.wait(lock, [&] { return queue_.size() < depth_ || failure_; });
  rethrow_failure();
  queue_.emplace_back(std::move(path), std::move(image));
  lock.unlock();
  changed_.notify_all();
}

void ImageWriterPool::finish() {
  std::unique_lock lock(mutex_);
  changed_.wait(lock, [&] { return (queue_.empty() && busy_ == 0) || (failure_ && busy_ == 0); });
  queue_.clear();
  rethrow_failure();
}

void ImageWriterPool::work() {
  std::unique_lock lock(mutex_);
  for (;;) {
    changed_.wait(lock, [&] { return stopping_ || (!queue_.empty() && !failure_); });
    if (queue_.empty() || failure_) {
      if (stopping_) return;
      continue;
    }
    auto item = std::move(queue_.front());
    queue_.pop_front();
    ++busy_;
    lock.unlock();
    changed_.notify_all();  // room in the queue
    std::exception_ptr failed;
    try {
      write_image_fast(item.first, item.second);
    } catch (...) {
      failed = std::current_exception();
    }
    lock.lock();
    --busy_;
    if (failed && !failure_) failure_ = failed;
    changed_.notify_all();
  }
}

}  // namespace egocap
