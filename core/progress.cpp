#include "core/progress.h"

#include <unistd.h>

#include <cstdio>

#include <fmt/format.h>

namespace egocap {
namespace {
std::atomic<bool> g_enabled{true};
constexpr double kLineIntervalS = 5.0;   // plain lines (logs)
constexpr double kBarIntervalS = 0.1;    // terminal redraws
}  // namespace

void Progress::set_enabled(bool enabled) { g_enabled = enabled; }

Progress::Progress(std::string task, int64_t total, std::string unit, bool quiet)
    : task_(std::move(task)), unit_(std::move(unit)), total_(total),
      quiet_(quiet || !g_enabled.load()), tty_(isatty(STDERR_FILENO) != 0),
      start_(std::chrono::steady_clock::now()), last_draw_(start_) {}

Progress::~Progress() {
  if (!finished_) finish();
}

void Progress::advance(int64_t n) {
  done_ += n;
  if (quiet_) return;
  const auto now = std::chrono::steady_clock::now();
  const double since = std::chrono::duration<double>(now - last_draw_).count();
  if (since < (tty_ ? kBarIntervalS : kLineIntervalS)) return;
  std::unique_lock lock(mutex_, std::try_to_lock);
  if (!lock.owns_lock()) return;
  last_draw_ = now;
  draw(false);
}

void Progress::finish() {
  std::lock_guard lock(mutex_);
  if (finished_) return;
  finished_ = true;
  if (!quiet_) draw(true);
}

void Progress::draw(bool final) {
  const int64_t done = done_.load();
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double rate = elapsed > 0 ? done / elapsed : 0.0;
  const double fraction = total_ > 0 ? std::min(1.0, double(done) / double(total_)) : 0.0;
  const double eta = rate > 0 && total_ > done ? (total_ - done) / rate : 0.0;
  std::string line;
  if (tty_) {
    constexpr int kWidth = 30;
    const int filled = static_cast<int>(fraction * kWidth);
    line = fmt::format("\r{} [{}{}] {}/{} {} ({:.0f}%) {:.1f} {}/s eta {:.0f} s\x1b[K", task_,
                       std::string(filled, '#'), std::string(kWidth - filled, '.'), done, total_,
                       unit_, 100 * fraction, rate, unit_, eta);
    if (final) line += "\n";
  } else {
    line = fmt::format("{}: {}/{} {} ({:.0f}%), {:.1f} {}/s{}\n", task_, done, total_, unit_,
                       100 * fraction, rate, unit_,
                       final ? fmt::format(", done in {:.1f} s", elapsed) : fmt::format(", eta {:.0f} s", eta));
  }
  std::fputs(line.c_str(), stderr);
  std::fflush(stderr);
}

}  // namespace egocap
