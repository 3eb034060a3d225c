#pragma once
// The `egocap` command table. Each cli/cmd_<module>.cpp registers its
// subcommands with a static EGOCAP_REGISTER_COMMANDS(order, fn) so that stages
// can add commands without editing a shared file. `order` sorts --help.
//
// A command handler parses, checks, calls one library entry point, writes.
// It reports failures by throwing egocap::InputError (exit 2) or
// egocap::JobError (exit 1); main() maps them and prints one line.

#include <functional>
#include <string>

#include <CLI/CLI.hpp>

namespace egocap::cli {

using RegisterFn = std::function<void(CLI::App& root)>;

struct CommandRegistrar {
  CommandRegistrar(int order, RegisterFn fn);
};

/// Returns the subcommand `name` of `parent`, creating it (with `description`)
/// if it does not exist yet — lets two modules share a group like `calibrate`.
CLI::App* subcommand(CLI::App& parent, const std::string& name, const std::string& description);

/// Options every command accepts (--log-level, --quiet) live on the root; a
/// command can read whether progress output is wanted here.
bool quiet();

}  // namespace egocap::cli

#define EGOCAP_CONCAT_INNER(a, b) a##b
#define EGOCAP_CONCAT(a, b) EGOCAP_CONCAT_INNER(a, b)
#define EGOCAP_REGISTER_COMMANDS(order, fn) \
  static const ::egocap::cli::CommandRegistrar EGOCAP_CONCAT(egocap_registrar_, __COUNTER__)(order, fn)
