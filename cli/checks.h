#pragma once
// Value checks for numeric options. CLI11's own (CLI::Range, CLI::PositiveNumber)
// print their bounds with std::to_string, so an open bound comes out as the
// 309-digit DBL_MAX ("Value 0 not in range 0.000000 to 1797693..."). These say
// in words what was expected and repeat what was given; CLI11 puts the option's
// name in front, e.g.
//   --girth: expected a number > 0, got '-1'

#include <cstdint>

#include <CLI/CLI.hpp>

namespace egocap::cli {

/// A real number > 0 (for a double option).
CLI::Validator positive_number();
/// A whole number >= 1 (for an integer option).
CLI::Validator positive_integer();
/// A whole number in [min, max], both included (for an integer option).
CLI::Validator integer_in(int64_t min, int64_t max);

}  // namespace egocap::cli
