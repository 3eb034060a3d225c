#include "core/log.h"

#include <spdlog/sinks/stdout_color_sinks.h>

namespace egocap {

void init_logging(const std::string& level) {
  auto logger = spdlog::stderr_color_mt("egocap");
  logger->set_pattern("[%^%l%$] %v");
  logger->set_level(spdlog::level::from_str(level));
  spdlog::set_default_logger(logger);
}

}  // namespace egocap
