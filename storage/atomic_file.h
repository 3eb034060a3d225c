#pragma once
// A file written under a temporary name and renamed into place: what every
// exporter uses so that a failed write (a full disk, a read-only folder)
// leaves the previous file, or none, and never a partial file under the final
// name.
//
// The temporary is "<final name>.tmp" in the same folder (rename is atomic
// only within one filesystem). Errors: JobError naming the final file and the
// system's reason ("No space left on device", "Read-only file system", ...).
// Not fsync'ed: a crash may lose the data but never leaves a partial file
// under the final name.
//
// Who owns what: the AtomicFile owns its FILE*; destroying it without close()
// (an exception unwound it) removes the temporary.

#include <cstdio>
#include <filesystem>
#include <string>
#include <string_view>

namespace egocap::storage {

class AtomicFile {
 public:
  /// Opens "<path>.tmp" for writing; JobError when it cannot be created.
  explicit AtomicFile(std::filesystem::path path);
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  ~AtomicFile();

  void put(std::string_view bytes);
  /// Flushes what was put to the temporary (JobError on failure), e.g. to read it back.
  void flush();
  /// Flushes, closes and renames the temporary onto the final name.
  void close();
  const std::filesystem::path& path() const { return path_; }
  const std::filesystem::path& temporary() const { return tmp_; }

 private:
  [[noreturn]] void fail(int err);
  std::filesystem::path path_, tmp_;
  std::FILE* f_ = nullptr;
  bool closed_ = false;
};

/// Renames a finished temporary onto its final name (JobError naming both on
/// failure), for writers that produce the temporary themselves (HDF5, tar).
void publish_temporary(const std::filesystem::path& tmp, const std::filesystem::path& path);

}  // namespace egocap::storage
