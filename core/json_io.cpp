#include "core/json_io.h"

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>

#include <valijson/adapters/nlohmann_json_adapter.hpp>
#include <valijson/schema.hpp>
#include <valijson/schema_parser.hpp>
#include <valijson/validator.hpp>

#include "core/error.h"

namespace egocap {

nlohmann::json read_json_file(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw_input_error(path.string(), "cannot open file");
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::parse_error& e) {
    throw_input_error(path.string(), "invalid JSON at byte {}: {}", e.byte, e.what());
  } catch (const nlohmann::json::exception& e) {
    // Not a syntax error but still the file's fault: a number beyond double's
    // range ("1e999": out_of_range.406), too deep a nesting.
    throw_input_error(path.string(), "invalid JSON: {}", e.what());
  }
}

void write_file_atomic(const std::filesystem::path& path, const void* data, size_t size) {
  if (path.has_parent_path()) {
    std::error_code dir_ec;
    std::filesystem::create_directories(path.parent_path(), dir_ec);
    if (dir_ec)
      throw JobError(fmt::format("{}: cannot create the folder '{}': {}", path.string(), path.parent_path().string(),
                                 dir_ec.message()));
  }
  const std::filesystem::path tmp = path.parent_path() / ("." + path.filename().string() + ".tmp");
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) throw JobError(fmt::format("{}: cannot write '{}': {}", path.string(), tmp.string(), std::strerror(errno)));
  int err = 0;
  if (size > 0 && std::fwrite(data, 1, size, f) != size) err = errno;
  if (std::fflush(f) != 0 && !err) err = errno;
  if (std::fclose(f) != 0 && !err) err = errno;
  std::error_code ec;
  if (!err) std::filesystem::rename(tmp, path, ec);
  if (err || ec) {
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    if (err) throw JobError(fmt::format("{}: writing failed: {} (disk full?)", path.string(), std::strerror(err)));
    throw JobError(fmt::format("{}: cannot move '{}' into place: {}", path.string(), tmp.string(), ec.message()));
  }
}

void write_text_file_atomic(const std::filesystem::path& path, const std::string& text) {
  write_file_atomic(path, text.data(), text.size());
}

void write_json_file(const std::filesystem::path& path, const nlohmann::json& j) {
  write_text_file_atomic(path, j.dump(2) + "\n");
}

std::filesystem::path schema_dir() {
  if (const char* env = std::getenv("EGOCAP_SCHEMA_DIR"); env && *env) return env;
  return kBuiltInSchemaDir;
}

namespace {

struct CompiledSchema {
  nlohmann::json document;  // the adapter refers into it; keep it alive
  valijson::Schema schema;
};

const valijson::Schema& compiled_schema(const std::string& name) {
  static std::mutex mutex;
  static std::map<std::string, std::unique_ptr<CompiledSchema>> cache;
  std::lock_guard lock(mutex);
  auto& slot = cache[name];
  if (!slot) {
    const auto path = schema_dir() / (name + ".schema.json");
    auto compiled = std::make_unique<CompiledSchema>();
    compiled->document = read_json_file(path);
    valijson::SchemaParser parser;
    valijson::adapters::NlohmannJsonAdapter adapter(compiled->document);
    parser.populateSchema(adapter, compiled->schema);
    slot = std::move(compiled);
  }
  return slot->schema;
}

}  // namespace

void validate_json(const nlohmann::json& j, const std::string& schema_name, const std::string& where) {
  const valijson::Schema& schema = compiled_schema(schema_name);
  valijson::Validator validator;
  valijson::ValidationResults results;
  valijson::adapters::NlohmannJsonAdapter target(j);
  if (validator.validate(schema, target, &results)) return;
  // valijson reports from the outermost context inwards; the deepest error
  // that is not a combinator summary ("failed to validate against ...") is the
  // one a user can act on.
  valijson::ValidationResults::Error error, deepest;
  size_t depth = 0;
  bool have = false;
  while (results.popError(error)) {
    const bool summary = error.description.find("Failed to validate against") != std::string::npos;
    if (!have || (!summary && error.context.size() > depth)) {
      depth = summary ? 0 : error.context.size();
      deepest = error;
      have = true;
    }
  }
  std::string field;
  for (const auto& part : deepest.context) {
    if (part == "<root>") continue;
    std::string p = part;
    if (p.size() >= 2 && p.front() == '[' && p.back() == ']') p = p.substr(1, p.size() - 2);
    if (p.size() >= 2 && p.front() == '"' && p.back() == '"') p = p.substr(1, p.size() - 2);
    field += "/" + p;
  }
  if (field.empty()) field = "/";
  throw_input_error(where, "field {}: {} (schema {})", field, deepest.description, schema_name);
}

}  // namespace egocap
