#pragma once
// Sessions from `egocap synth` for capture's end-to-end tests, rendered once
// per egocap binary and reused (rendering dominates the test time).
//
// synth_session() runs EGOCAP_CLI synth into
// EGOCAP_TEST_TMP/capture_synth/<board>-seed<seed>-f<frames>-c<calib>-<res>
// unless that folder holds a stamp naming the same arguments and the same
// renderer sources (size and mtime of synth/, tracker/, core/ and
// capture/board.* under EGOCAP_SOURCE_DIR: what the images depend on), under a
// file lock (cached_synth_session). EGOCAP_CAPTURE_SYNTH_DIR, when set, is
// searched first for a folder of that name (sessions rendered by hand with the
// same options).

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <fmt/format.h>
#include <gtest/gtest.h>

namespace egocap::test {

/// Frames and resolution of the end-to-end capture sessions. The studio's
/// 1280x1024 is needed: at 640x512 the rig board's tags are ~1 px per bit
/// and no view decodes them. A rendered frame costs ~7 s of 2-core time
/// (8 static + 2 fisheye views), ~28 s on a loaded machine.
inline constexpr int kE2eFrames = 3;
inline constexpr const char* kE2eResolution = "1280x1024";

/// Size and mtime of every file the rendered images depend on.
inline std::string renderer_sources_key() {
  namespace fs = std::filesystem;
  std::string key;
  const fs::path src(EGOCAP_SOURCE_DIR);
  std::vector<fs::path> files;
  std::error_code ec;
  for (const char* dir : {"synth", "tracker", "core"})
    for (const auto& e : fs::recursive_directory_iterator(src / dir, ec))
      if (e.is_regular_file(ec)) files.push_back(e.path());
  files.push_back(src / "capture/board.cpp");
  files.push_back(src / "capture/board.h");
  std::sort(files.begin(), files.end());
  for (const auto& f : files)
    key += fmt::format("{} {} {}\n", f.lexically_relative(src).string(), fs::file_size(f, ec),
                       fs::last_write_time(f, ec).time_since_epoch().count());
  return std::to_string(std::hash<std::string>{}(key));
}

inline std::string read_text(const std::filesystem::path& p) {
  std::ifstream f(p);
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

/// The folder of `egocap synth --out <folder> --force <options>`: first
/// EGOCAP_CAPTURE_SYNTH_DIR/<name> when it holds a session, else
/// EGOCAP_TEST_TMP/capture_synth/<name>, rendered unless its stamp names the
/// same options and renderer sources. The check and the render hold an
/// exclusive lock on capture_synth/<name>.lock: ctest runs test executables
/// in parallel (capture's and annotate's read the same sessions), and a second
/// render of a folder another process is reading would corrupt both.
inline std::filesystem::path cached_synth_session(const std::string& name, const std::string& options,
                                                  bool quiet = false) {
  namespace fs = std::filesystem;
  if (const char* dir = std::getenv("EGOCAP_CAPTURE_SYNTH_DIR"))
    if (fs::exists(fs::path(dir) / name / "session.json")) return fs::path(dir) / name;
  const fs::path cache = fs::path(EGOCAP_TEST_TMP) / "capture_synth";
  const fs::path root = cache / name;
  fs::create_directories(cache);
  const int lock_fd = ::open((cache / (name + ".lock")).c_str(), O_CREAT | O_RDWR, 0644);
  if (lock_fd >= 0) ::flock(lock_fd, LOCK_EX);
  struct Unlock {
    int fd;
    ~Unlock() {
      if (fd >= 0) ::close(fd);  // releases the lock
    }
  } unlock{lock_fd};
  const std::string args = fmt::format("synth --out '{}' --force {}", root.string(), options);
  const std::string stamp = fmt::format("{} {}\n", renderer_sources_key(), args);
  const fs::path stamp_file = cache / (name + ".stamp");
  if (fs::exists(root / "session.json") && read_text(stamp_file) == stamp) return root;
  const fs::path log = cache / (name + ".log");
  const std::string cmd = fmt::format("'{}' {}{} > '{}' 2>&1", EGOCAP_CLI, quiet ? "-q " : "", args, log.string());
  const int rc = std::system(cmd.c_str());
  if (rc != 0) {
    ADD_FAILURE() << "egocap synth failed (" << rc << "): " << cmd << "\n" << read_text(log);
    return root;
  }
  std::ofstream(stamp_file) << stamp;
  return root;
}

/// A capture session: <board>-seed<seed>-f<frames>-c<calib>-<res>, 8 static cameras.
inline std::filesystem::path synth_session(const std::string& board, uint64_t seed, int frames, int calib_frames,
                                           const std::string& resolution) {
  return cached_synth_session(
      fmt::format("{}-seed{}-f{}-c{}-{}", board, seed, frames, calib_frames, resolution),
      fmt::format("--board {} --seed {} --frames {} --calib-frames {} --resolution {} --threads 2", board, seed, frames,
                  calib_frames, resolution));
}

}  // namespace egocap::test
