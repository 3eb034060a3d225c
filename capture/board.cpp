#include "capture/board.h"

// What every board type shares: reading a board file up to its type, the
// corner and extent queries, the JSON form. What each type does its own way is
// its layout (capture/board_pattern.h) and its entry (capture/board_type.h).

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <sstream>

#include "capture/board_pattern.h"
#include "capture/board_type.h"
#include "core/error.h"
#include "core/json_io.h"

namespace egocap::capture {
using nlohmann::json;

double json_number_field(const json& j, const char* key, double fallback, const std::string& where) {
  if (!j.contains(key)) return fallback;
  if (!j[key].is_number()) throw_input_error(where, "field /{}: expected a number, got {}", key, j[key].dump());
  return j[key].get<double>();
}

int json_int_field(const json& j, const char* key, int fallback, const std::string& where) {
  if (!j.contains(key)) return fallback;
  if (!j[key].is_number_integer())
    throw_input_error(where, "field /{}: expected an integer, got {}", key, j[key].dump());
  // get<int>() would wrap a larger integer silently (4444444442 -> 1494771482).
  const json& v = j[key];
  const bool fits = v.is_number_unsigned() ? v.get<uint64_t>() <= uint64_t(std::numeric_limits<int>::max())
                                           : v.get<int64_t>() >= std::numeric_limits<int>::min() &&
                                                 v.get<int64_t>() <= std::numeric_limits<int>::max();
  if (!fits) throw_input_error(where, "field /{}: {} does not fit a 32-bit integer", key, v.dump());
  return v.get<int>();
}

const std::string& KalibrTarget::text(const char* key) const {
  const auto it = fields.find(key);
  if (it == fields.end() || it->second.empty()) throw_input_error(where, "field {}: missing (Kalibr target file)", key);
  return it->second;
}

double KalibrTarget::number(const char* key) const {
  const std::string& v = text(key);
  char* end = nullptr;
  const double x = std::strtod(v.c_str(), &end);
  if (end == v.c_str() || *end != '\0' || !std::isfinite(x))
    throw_input_error(where, "field {}: expected a number, got '{}'", key, v);
  return x;
}

int KalibrTarget::integer(const char* key) const {
  const double x = number(key);
  if (x != std::floor(x) || std::abs(x) > 1e6) throw_input_error(where, "field {}: expected an integer, got {}", key, x);
  return static_cast<int>(x);
}

Board Board::from_spec(const BoardSpec& spec, const std::string& where) {
  Board b;
  b.spec_ = spec;
  b.pattern_ = board_type_info(spec.type).layout->make_pattern(spec, where, &b.spec_.margin_m);
  b.corner_points_ = b.pattern_->corner_points();
  b.corner_ids_.resize(b.corner_points_.size());
  for (size_t i = 0; i < b.corner_ids_.size(); ++i) b.corner_ids_[i] = static_cast<int>(i);
  b.min_xy_ = b.pattern_->min_xy_m();
  b.max_xy_ = b.pattern_->max_xy_m();
  b.origin_ambiguity_ = b.pattern_->origin_ambiguity();
  return b;
}

Board Board::from_json(const json& j, const std::string& where) {
  if (!j.is_object() || !j.contains("type") || !j["type"].is_string())
    throw_input_error(where, "field /type: missing (expected {})", board_type_names());
  const std::string type = j["type"].get<std::string>();
  const BoardTypeInfo* info = find_board_type(type);
  if (!info) throw_input_error(where, "field /type: unknown board type '{}' (expected {})", type, board_type_names());
  BoardSpec s;
  s.type = info->type;
  info->layout->read_json(j, s, where);
  s.margin_m = json_number_field(j, "margin_m", -1, where);
  if (j.contains("margin_m") && s.margin_m < 0)
    throw_input_error(where, "field /margin_m: must be >= 0 metres, got {}", s.margin_m);
  Board b = from_spec(s, where);  // geometry first: clearer messages than the schema's
  validate_json(j, "board", where);
  return b;
}

Board Board::from_kalibr_yaml(const std::string& text, const std::string& where) {
  // Kalibr's target files are flat "key: value  # comment" lines.
  KalibrTarget target;
  target.where = where;
  std::istringstream in(text);
  std::string line;
  const auto trim = [](std::string v) {
    const auto b = v.find_first_not_of(" \t\r\n"), e = v.find_last_not_of(" \t\r\n");
    v = b == std::string::npos ? std::string() : v.substr(b, e - b + 1);
    if (v.size() >= 2 && (v.front() == '\'' || v.front() == '"') && v.back() == v.front()) v = v.substr(1, v.size() - 2);
    return v;
  };
  while (std::getline(in, line)) {
    const auto hash = line.find('#');
    if (hash != std::string::npos) line = line.substr(0, hash);
    const auto colon = line.find(':');
    if (colon == std::string::npos) continue;
    target.fields[trim(line.substr(0, colon))] = trim(line.substr(colon + 1));
  }
  const std::string& type = target.text("target_type");
  const BoardTypeInfo* info = find_board_type(type);
  if (!info || !info->layout->read_kalibr)
    throw_input_error(where, "field target_type: '{}' is not supported (expected {})", type, board_type_names());
  BoardSpec s;
  s.type = info->type;
  info->layout->read_kalibr(target, s);
  return from_spec(s, where);
}

Board Board::load(const std::filesystem::path& path) {
  const std::string ext = path.extension().string();
  if (ext == ".yaml" || ext == ".yml") {
    std::ifstream f(path, std::ios::binary);
    if (!f) throw_input_error(path.string(), "cannot read the board file");
    std::ostringstream ss;
    ss << f.rdbuf();
    return from_kalibr_yaml(ss.str(), path.string());
  }
  return from_json(read_json_file(path), path.string());
}

void require_unambiguous_origin(const Board& board, const std::string& where, const std::string& purpose) {
  if (!board.symmetric()) return;
  throw_input_error(where,
                    "{} needs a board whose origin corner can be told apart, but {}, so views and frames could "
                    "disagree on its corner order. Use one odd and one even count (e.g. 9 x 6), or an AprilGrid; "
                    "symmetric boards are fine for fisheye and static-camera intrinsics",
                    purpose, board.origin_ambiguity());
}

json Board::to_json() const {
  json j = board_type_info(spec_.type).layout->write_json(spec_);
  j["type"] = board_type_info(spec_.type).name;
  j["margin_m"] = spec_.margin_m;
  return j;
}

void Board::save(const std::filesystem::path& path) const { write_json_file(path, to_json()); }

std::optional<Vec3> Board::corner_point(int corner_id) const {
  if (corner_id < 0 || corner_id >= static_cast<int>(corner_points_.size())) return std::nullopt;
  return corner_points_[static_cast<size_t>(corner_id)];
}

int Board::num_tags() const { return pattern_ ? pattern_->num_tags() : 0; }
int Board::tag_black_bits() const { return pattern_ ? pattern_->tag_black_bits() : 0; }

std::optional<std::array<int, 4>> Board::tag_corner_ids(int tag_id) const {
  return pattern_ ? pattern_->tag_corner_ids(tag_id) : std::nullopt;
}

Vec3 Board::centre_m() const { return pattern_ ? pattern_->centre_m() : Vec3::Zero(); }
double Board::feature_size_m() const { return pattern_ ? pattern_->feature_size_m() : 0.0; }

double Board::albedo(const Vec2& xy) const { return on_board(xy) ? pattern_->albedo_on_board(xy) : kOffBoard; }

}  // namespace egocap::capture
