#pragma once
// Progress of a long job. On a terminal: a bar redrawn in place on stderr.
// Otherwise (CI logs, pipes): a plain line every `line_interval_s` seconds and
// at the end, e.g. "track-rig: 120/600 frames (20%), 14.2 frames/s, eta 34 s".
// Thread-safe: workers may call advance() concurrently.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <mutex>
#include <string>

namespace egocap {

class Progress {
 public:
  /// `total` work items called `unit` ("frames", "samples"); `quiet` prints nothing.
  Progress(std::string task, int64_t total, std::string unit = "items", bool quiet = false);
  ~Progress();  ///< finishes the line if finish() was not called
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void advance(int64_t n = 1);
  void finish();
  int64_t done() const { return done_.load(); }

  /// Global switch used by the CLI's --quiet and by tests.
  static void set_enabled(bool enabled);

 private:
  void draw(bool final);

  std::string task_, unit_;
  int64_t total_;
  std::atomic<int64_t> done_{0};
  bool quiet_, tty_, finished_ = false;
  std::chrono::steady_clock::time_point start_, last_draw_;
  std::mutex mutex_;
};

}  // namespace egocap
