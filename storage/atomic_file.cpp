#include "storage/atomic_file.h"

#include <cerrno>
#include <cstring>

#include <fmt/format.h>

#include "core/error.h"

namespace egocap::storage {

AtomicFile::AtomicFile(std::filesystem::path path) : path_(std::move(path)), tmp_(path_.string() + ".tmp") {
  f_ = std::fopen(tmp_.c_str(), "wb");
  if (!f_) throw JobError(fmt::format("{}: cannot write: {}", tmp_.string(), std::strerror(errno)));
}

AtomicFile::~AtomicFile() {
  if (f_) std::fclose(f_);
  std::error_code ec;
  if (!closed_) std::filesystem::remove(tmp_, ec);
}

void AtomicFile::put(std::string_view s) {
  if (std::fwrite(s.data(), 1, s.size(), f_) != s.size()) fail(errno);
}

void AtomicFile::flush() {
  if (std::fflush(f_) != 0) fail(errno);
}

void AtomicFile::close() {
  int err = std::fflush(f_) == 0 ? 0 : errno;
  if (std::fclose(f_) != 0 && !err) err = errno;
  f_ = nullptr;
  if (err) fail(err);
  publish_temporary(tmp_, path_);
  closed_ = true;
}

void AtomicFile::fail(int err) {
  throw JobError(fmt::format("{}: writing failed: {} (disk full?)", path_.string(), std::strerror(err)));
}

void publish_temporary(const std::filesystem::path& tmp, const std::filesystem::path& path) {
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::error_code ignore;
    std::filesystem::remove(tmp, ignore);
    throw JobError(fmt::format("{}: cannot move {} into place: {}", path.string(), tmp.string(), ec.message()));
  }
}

}  // namespace egocap::storage
