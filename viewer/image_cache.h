#pragma once
// A bounded least-recently-used cache of encoded images (the viewer's scaled
// JPEGs and PNGs), keyed by a string the caller builds from store ids and the
// requested width. Bounded by the bytes it holds: inserting past the bound
// evicts the least recently used entries first. An entry larger than the
// whole bound is returned to the caller but not kept.
//
// Threading: every member may be called from any thread (one mutex); values
// are shared, immutable strings, so a reader keeps its bytes while another
// thread evicts the entry.

#include <cstddef>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>

namespace egocap::viewer {

class ImageCache {
 public:
  using Bytes = std::shared_ptr<const std::string>;

  explicit ImageCache(size_t max_bytes) : max_bytes_(max_bytes) {}

  /// The entry, marked most recently used; null when absent.
  Bytes get(const std::string& key);
  /// Stores `value` under `key` (replacing an older value) and evicts what the
  /// bound needs.
  void put(const std::string& key, Bytes value);

  size_t bytes() const;
  size_t size() const;
  size_t max_bytes() const { return max_bytes_; }

 private:
  struct Entry {
    std::string key;
    Bytes value;
  };
  void evict_locked();

  const size_t max_bytes_;
  mutable std::mutex mutex_;
  std::list<Entry> order_;  // front = most recently used
  std::unordered_map<std::string, std::list<Entry>::iterator> index_;
  size_t bytes_ = 0;
};

}  // namespace egocap::viewer
