#pragma once
// A shell command run by a test, its stdout and stderr read together (the
// CLI end-to-end tests: an exit code and the message a user would see).

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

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

}  // namespace egocap::test
