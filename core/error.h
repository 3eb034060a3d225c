#pragma once
// Errors a user can act on. Every message names the file, frame or field and
// what was expected. The CLI maps the two kinds onto exit codes:
//   InputError -> 2 (bad usage or bad input: the user must change something)
//   JobError   -> 1 (the job ran and failed: e.g. an optimisation diverged)
// Libraries throw these; they never call exit() or print.

#include <stdexcept>
#include <string>

#include <fmt/format.h>

namespace egocap {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
  virtual int exit_code() const = 0;
};

/// Bad input: a file that cannot be read or parsed, a field that is missing or
/// out of range, an option that makes no sense. Exit code 2.
class InputError : public Error {
 public:
  using Error::Error;
  int exit_code() const override { return 2; }
};

/// A job that ran on valid input and still failed. Exit code 1.
class JobError : public Error {
 public:
  using Error::Error;
  int exit_code() const override { return 1; }
};

/// Throws InputError("<where>: <what>") — the house format for bad input,
/// e.g. input_error("calib.txt", "line 4: expected 2 numbers (xc yc), got 1").
template <typename... Args>
[[noreturn]] void throw_input_error(const std::string& where, fmt::format_string<Args...> what,
                                    Args&&... args) {
  throw InputError(where + ": " + fmt::format(what, std::forward<Args>(args)...));
}

}  // namespace egocap
