#pragma once
// A shell command run by a test, its stdout and stderr read together (the
// CLI end-to-end tests: an exit code and the message a user would see).

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include <fmt/format.h>

#include "tests/test_paths.h"

namespace egocap::test {

struct ShellResult {
  int exit_code = -1;  ///< -1 when it did not exit normally (or could not start)
  std::string output;  ///< stdout and stderr, interleaved as written
};

inline ShellResult run_shell(const std::string& cmd) {
  ShellResult r;
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf{};
  size_t n = 0;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.output.append(buf.data(), n);
  const int status = pclose(p);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

/// `egocap -q <args>`, the CLI under test (the arguments are shell words,
/// quoted by the caller), its output read.
inline ShellResult run_egocap(const std::string& args) {
  return run_shell(fmt::format("'{}' -q {}", EGOCAP_CLI, args));
}

/// `egocap -q <args>` with its stdout and stderr appended to `log` (a test's
/// record of a long run); the exit status as std::system returns it.
inline int run_egocap_logged(const std::string& args, const std::filesystem::path& log) {
  return std::system(fmt::format("'{}' -q {} >> '{}' 2>&1", EGOCAP_CLI, args, log.string()).c_str());
}

/// Whether the run is CI's (CI=true, as .ci/run sets it): there, a test that
/// cannot run its check fails instead of skipping.
inline bool under_ci() {
  const char* ci = std::getenv("CI");
  return ci && std::string(ci) == "true";
}

}  // namespace egocap::test
