#pragma once
// Logging goes through spdlog's default logger, to stderr, so stdout stays
// clean for data (`egocap camera project` prints pixels there).

#include <spdlog/spdlog.h>

namespace egocap {

/// Sets up the default logger: stderr, "[level] message", at `level`
/// ("trace", "debug", "info", "warn", "error", "off").
void init_logging(const std::string& level = "info");

}  // namespace egocap
