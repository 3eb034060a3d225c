#include "cli/checks.h"

#include <cmath>
#include <limits>
#include <string>

#include <fmt/format.h>

namespace egocap::cli {
namespace {

std::string got(const std::string& input) { return fmt::format("got '{}'", input); }

}  // namespace

CLI::Validator positive_number() {
  return CLI::Validator(
      [](std::string& input) -> std::string {
        double value = 0;
        if (!CLI::detail::lexical_cast(input, value) || !std::isfinite(value) || !(value > 0))
          return "expected a number > 0, " + got(input);
        return {};
      },
      "> 0", "POSITIVE");
}

CLI::Validator positive_integer() { return integer_in(1, std::numeric_limits<int>::max()); }

CLI::Validator integer_in(int64_t min, int64_t max) {
  // An open upper bound (the type's largest value) is not worth printing.
  const std::string expected = max == std::numeric_limits<int>::max() || max == std::numeric_limits<int64_t>::max()
                                   ? fmt::format("a whole number >= {}", min)
                                   : fmt::format("a whole number from {} to {}", min, max);
  return CLI::Validator(
      [min, max, expected](std::string& input) -> std::string {
        int64_t value = 0;
        if (!CLI::detail::lexical_cast(input, value) || value < min || value > max)
          return "expected " + expected + ", " + got(input);
        return {};
      },
      max == std::numeric_limits<int>::max() ? fmt::format(">= {}", min) : fmt::format("{}..{}", min, max),
      "INTEGER_RANGE");
}

}  // namespace egocap::cli
