#include "cli/registry.h"

#include <algorithm>
#include <vector>

namespace egocap::cli {
namespace {
struct Entry {
  int order;
  RegisterFn fn;
};
std::vector<Entry>& entries() {
  static std::vector<Entry> list;  // filled by static registrars before main()
  return list;
}
bool g_quiet = false;
}  // namespace

CommandRegistrar::CommandRegistrar(int order, RegisterFn fn) { entries().push_back({order, std::move(fn)}); }

CLI::App* subcommand(CLI::App& parent, const std::string& name, const std::string& description) {
  for (CLI::App* sub : parent.get_subcommands([](CLI::App*) { return true; }))
    if (sub->get_name() == name) return sub;
  CLI::App* sub = parent.add_subcommand(name, description);
  sub->require_subcommand(0, 1);
  return sub;
}

bool quiet() { return g_quiet; }

// Defined here rather than in main.cpp so that the registry's statics and the
// dispatcher live in one translation unit.
void set_quiet(bool q) { g_quiet = q; }
void register_all(CLI::App& root) {
  auto& list = entries();
  std::stable_sort(list.begin(), list.end(), [](const Entry& a, const Entry& b) { return a.order < b.order; });
  for (const Entry& e : list) e.fn(root);
}

}  // namespace egocap::cli
