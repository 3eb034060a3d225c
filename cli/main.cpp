// egocap — the EgoCap Workbench command line.
// Exit codes: 0 ok, 1 the job failed, 2 bad usage or bad input.

#include <cstdio>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "cli/registry.h"
#include "core/error.h"
#include "core/log.h"
#include "core/progress.h"

namespace egocap::cli {
void set_quiet(bool q);
void register_all(CLI::App& root);

namespace {

// `egocap frobnicate` fails CLI11's "a subcommand is required" check (or, under
// a group such as `calibrate`, its "not expected" check) before anything says
// that the word is not a command. Returns the message naming it, if that is the
// failure: the deepest command given has subcommands and the first word left
// over is not an option.
std::optional<std::string> unknown_command(CLI::App& root, const CLI::ParseError& e) {
  if (!dynamic_cast<const CLI::RequiredError*>(&e) && !dynamic_cast<const CLI::ExtrasError*>(&e)) return std::nullopt;
  CLI::App* app = &root;
  std::string path = "egocap";
  while (!app->get_subcommands().empty()) {
    app = app->get_subcommands().front();
    path += " " + app->get_name();
  }
  const auto all = [](CLI::App*) { return true; };
  const std::vector<CLI::App*> commands = app->get_subcommands(all);
  const std::vector<std::string> left = root.remaining(true);
  if (commands.empty() || left.empty() || left.front().empty() || left.front()[0] == '-') return std::nullopt;
  std::string names;
  for (const CLI::App* c : commands) names += (names.empty() ? "" : ", ") + c->get_name();
  const std::string whose = app == &root ? "" : " of '" + path + "'";
  return "unknown command '" + path + " " + left.front() + "' (the commands" + whose + " are " + names + "; see '" +
         path + " --help')";
}

}  // namespace

int run(int argc, char** argv) {
  CLI::App app{"EgoCap Workbench: annotated egocentric fisheye training data from studio sessions"};
  app.set_version_flag("--version", std::string("egocap ") + EGOCAP_VERSION);
  std::string log_level = "info";
  bool quiet_flag = false;
  CLI::Option* log_level_option =
      app.add_option("--log-level", log_level, "trace, debug, info, warn, error or off")
          ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}));
  app.add_flag("-q,--quiet", quiet_flag, "no progress and no info lines (warnings and errors still print)");
  app.require_subcommand(1);
  app.fallthrough();
  app.parse_complete_callback([&] {
    // -q lowers the default level to warnings; an explicit --log-level wins.
    init_logging(quiet_flag && log_level_option->count() == 0 ? "warn" : log_level);
    set_quiet(quiet_flag);
    Progress::set_enabled(!quiet_flag);
  });
  register_all(app);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (const auto unknown = unknown_command(app, e)) {
      std::cerr << "egocap: error: " << *unknown << "\n";
      return 2;
    }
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
