// egocap — the EgoCap Workbench command line.
// Exit codes: 0 ok, 1 the job failed, 2 bad usage or bad input.

#include <cstdio>
#include <iostream>

#include <CLI/CLI.hpp>

#include "cli/registry.h"
#include "core/error.h"
#include "core/log.h"
#include "core/progress.h"

namespace egocap::cli {
void set_quiet(bool q);
void register_all(CLI::App& root);

int run(int argc, char** argv) {
  CLI::App app{"EgoCap Workbench: annotated egocentric fisheye training data from studio sessions"};
  app.set_version_flag("--version", std::string("egocap ") + EGOCAP_VERSION);
  std::string log_level = "info";
  bool quiet_flag = false;
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error or off")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}));
  app.add_flag("-q,--quiet", quiet_flag, "no progress output");
  app.require_subcommand(1);
  app.fallthrough();
  app.parse_complete_callback([&] {
    init_logging(log_level);
    set_quiet(quiet_flag);
    Progress::set_enabled(!quiet_flag);
  });
  register_all(app);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);  // prints help/version or the usage error
    return code == 0 ? 0 : 2;
  } catch (const egocap::Error& e) {
    std::cerr << "egocap: error: " << e.what() << "\n";
    return e.exit_code();
  } catch (const std::exception& e) {
    std::cerr << "egocap: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}

}  // namespace egocap::cli

int main(int argc, char** argv) { return egocap::cli::run(argc, argv); }
