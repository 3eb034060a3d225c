// egocap db info|migrate --db FILE

#include <iostream>

#include "cli/registry.h"
#include "core/log.h"
#include "storage/store.h"

namespace {

void register_db(CLI::App& root) {
  CLI::App* db = egocap::cli::subcommand(root, "db", "The label store (SQLite): schema version, row counts, migrations");
  db->require_subcommand(1);

  static std::string db_path;  // CLI11 binds options to storage that outlives parse()
  static bool as_json = false;

  CLI::App* info = db->add_subcommand("info", "Print the schema version and the row count of every table");
  info->add_option("--db", db_path, "the label store file")->required();
  info->add_flag("--json", as_json, "print JSON instead of text");
  info->callback([] {
    egocap::storage::OpenOptions opt;
    opt.read_only = true;  // inspecting must not change the file (no migration)
    const auto store = egocap::storage::Store::open(db_path, opt);
    const auto i = store.info();
    if (as_json)
      std::cout << egocap::storage::info_to_json(i).dump(2) << "\n";
    else
      std::cout << egocap::storage::format_info(i);
  });

  CLI::App* migrate = db->add_subcommand("migrate", "Create the store or bring its schema to the latest version");
  migrate->add_option("--db", db_path, "the label store file (created if missing)")->required();
  migrate->callback([] {
    egocap::storage::OpenOptions opt;
    opt.migrate = false;  // open without migrating to report what changes
    opt.read_only = true;
    int before = 0;
    if (std::filesystem::exists(db_path)) before = egocap::storage::Store::open(db_path, opt).schema_version();
    auto store = egocap::storage::Store::open(db_path);  // migrates
    const int after = store.schema_version();
    if (after == before)
      spdlog::info("{}: schema already at version {}", db_path, after);
    else
      spdlog::info("{}: migrated schema version {} -> {}", db_path, before, after);
  });
}

}  // namespace

EGOCAP_REGISTER_COMMANDS(80, register_db);
