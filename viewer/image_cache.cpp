#include "viewer/image_cache.h"

namespace egocap::viewer {

ImageCache::Bytes ImageCache::get(const std::string& key) {
  std::lock_guard lock(mutex_);
  const auto it = index_.find(key);
  if (it == index_.end()) return nullptr;
  order_.splice(order_.begin(), order_, it->second);
  return it->second->value;
}

void ImageCache::put(const std::string& key, Bytes value) {
  if (!value) return;
  std::lock_guard lock(mutex_);
  if (const auto it = index_.find(key); it != index_.end()) {
    bytes_ -= it->second->value->size();
    order_.erase(it->second);
    index_.erase(it);
  }
  if (value->size() > max_bytes_) return;
  bytes_ += value->size();
  order_.push_front(Entry{key, std::move(value)});
  index_.emplace(key, order_.begin());
  evict_locked();
}

void ImageCache::evict_locked() {
  while (bytes_ > max_bytes_ && !order_.empty()) {
    bytes_ -= order_.back().value->size();
    index_.erase(order_.back().key);
    order_.pop_back();
  }
}

size_t ImageCache::bytes() const {
  std::lock_guard lock(mutex_);
  return bytes_;
}

size_t ImageCache::size() const {
  std::lock_guard lock(mutex_);
  return order_.size();
}

}  // namespace egocap::viewer
