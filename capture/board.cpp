#include "capture/board.h"

#include <cmath>
#include <limits>
#include <cstdlib>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>

#include <apriltag/apriltag.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag25h9.h>
#include <apriltag/tag36h11.h>

#include "core/error.h"
#include "core/json_io.h"

namespace egocap::capture {
using nlohmann::json;

namespace {

struct FamilyFns {
  apriltag_family_t* (*create)();
  void (*destroy)(apriltag_family_t*);
};

std::optional<FamilyFns> family_fns(const std::string& name) {
  if (name == "tag36h11") return FamilyFns{tag36h11_create, tag36h11_destroy};
  if (name == "tag25h9") return FamilyFns{tag25h9_create, tag25h9_destroy};
  if (name == "tag16h5") return FamilyFns{tag16h5_create, tag16h5_destroy};
  return std::nullopt;
}

// Owns one family object for the scope of a call (create/destroy pair of AprilTag 3).
struct FamilyHandle {
  explicit FamilyHandle(const FamilyFns& f) : fns(f), fam(f.create()) {}
  ~FamilyHandle() { fns.destroy(fam); }
  FamilyHandle(const FamilyHandle&) = delete;
  FamilyHandle& operator=(const FamilyHandle&) = delete;
  FamilyFns fns;
  apriltag_family_t* fam;
};

double num_field(const json& j, const char* key, double dflt, const std::string& where) {
  if (!j.contains(key)) return dflt;
  if (!j[key].is_number()) throw_input_error(where, "field /{}: expected a number, got {}", key, j[key].dump());
  return j[key].get<double>();
}
int int_field(const json& j, const char* key, int dflt, const std::string& where) {
  if (!j.contains(key)) return dflt;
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

/// Rows, columns and inner corners a side of any board (a 10 000-tag side is no printable board).
constexpr int kMaxBoardCells = 10000;

}  // namespace

TagFamilyInfo tag_family_info(const std::string& family, const std::string& where) {
  const auto fns = family_fns(family);
  if (!fns) throw_input_error(where, "field /family: unsupported tag family '{}' (expected tag36h11, tag25h9 or tag16h5)", family);
  FamilyHandle h(*fns);
  TagFamilyInfo info;
  info.ncodes = static_cast<int>(h.fam->ncodes);
  info.width_at_border = h.fam->width_at_border;
  info.total_width = h.fam->total_width;
  // The classic families draw a one-bit black border inside width_at_border.
  info.border_bits = 1;
  return info;
}

Board Board::from_spec(const BoardSpec& spec, const std::string& where) {
  Board b;
  b.spec_ = spec;
  if (spec.type == BoardType::aprilgrid) {
    const TagFamilyInfo info = tag_family_info(spec.family, where);
    // At most kMaxBoardCells a side: products of rows and cols stay far inside an int.
    if (spec.rows < 1 || spec.rows > kMaxBoardCells)
      throw_input_error(where, "field /rows: must be 1..{}, got {}", kMaxBoardCells, spec.rows);
    if (spec.cols < 1 || spec.cols > kMaxBoardCells)
      throw_input_error(where, "field /cols: must be 1..{}, got {}", kMaxBoardCells, spec.cols);
    if (!(spec.tag_size_m > 0) || !std::isfinite(spec.tag_size_m))
      throw_input_error(where, "field /tag_size_m: must be > 0 metres, got {}", spec.tag_size_m);
    if (!(spec.tag_spacing_m > 0) || !std::isfinite(spec.tag_spacing_m))
      throw_input_error(where, "field /tag_spacing_m: must be > 0 metres (separated tags), got {}",
                        spec.tag_spacing_m);
    if (spec.first_id < 0) throw_input_error(where, "field /first_id: must be >= 0, got {}", spec.first_id);
    if (spec.first_id + spec.rows * spec.cols > info.ncodes)
      throw_input_error(where, "{} rows x {} cols from first_id {} need tags up to id {}, but {} has only {} tags",
                        spec.rows, spec.cols, spec.first_id, spec.first_id + spec.rows * spec.cols - 1,
                        spec.family, info.ncodes);
    if (spec.border_bits != 1 && spec.border_bits != 2)
      throw_input_error(where,
                        "field /border_bits: expected 1 (AprilTag 3's tags) or 2 (Kalibr's AprilGrid), got {}",
                        spec.border_bits);
    const int extra = spec.border_bits - 1;  // bits added to each side of the black border
    const int black_bits = info.width_at_border + 2 * extra;
    const double bit = spec.tag_size_m / black_bits;
    if (spec.tag_spacing_m < bit * (1 - 1e-9))
      throw_input_error(where,
                        "field /tag_spacing_m: {} m is less than one tag bit ({} m = tag_size_m / {}): "
                        "touching tags leave no white between them",
                        spec.tag_spacing_m, bit, black_bits);
    const double margin = spec.margin_m < 0 ? spec.tag_size_m : spec.margin_m;
    if (margin < bit * (1 - 1e-9))
      throw_input_error(where, "field /margin_m: {} m is less than one tag bit ({} m): the outer tags need a white border",
                        margin, bit);
    b.spec_.margin_m = margin;
    const int tw = info.total_width + 2 * extra;
    b.total_width_ = tw;
    b.width_at_border_ = black_bits;
    const double pitch = spec.tag_size_m + spec.tag_spacing_m;
    const double squares = spec.corner_squares ? spec.tag_spacing_m : 0.0;
    const Vec2 extent(spec.cols * pitch - spec.tag_spacing_m, spec.rows * pitch - spec.tag_spacing_m);
    b.min_xy_ = Vec2(-margin - squares, -margin - squares);
    b.max_xy_ = extent + Vec2(margin + squares, margin + squares);
    // Bit images of every tag, as printed: AprilTag 3's image, its black
    // border widened by `extra` bits (the data bits keep their place inside).
    FamilyHandle h(*family_fns(spec.family));
    const int n = spec.rows * spec.cols;
    const int off0 = (info.total_width - info.width_at_border) / 2;  // the white ring
    b.tag_bits_.assign(static_cast<size_t>(n) * tw * tw, 1);
    for (int t = 0; t < n; ++t) {
      image_u8_t* im = apriltag_to_image(h.fam, spec.first_id + t);  // we own im
      uint8_t* dst = &b.tag_bits_[static_cast<size_t>(t) * tw * tw];
      for (int y = off0; y < off0 + black_bits; ++y)
        for (int x = off0; x < off0 + black_bits; ++x) dst[y * tw + x] = 0;  // the (widened) black square
      for (int y = off0; y < off0 + info.width_at_border; ++y)
        for (int x = off0; x < off0 + info.width_at_border; ++x)
          dst[(y + extra) * tw + x + extra] = im->buf[y * im->stride + x] > 127 ? 1 : 0;
      // image_u8_destroy is not exported by Debian's libapriltag; it frees buf, then the struct.
      std::free(im->buf);
      std::free(im);
    }
    // Corners in AprilTag order per tag (see header), by tag id.
    const double s = spec.tag_size_m;
    for (int t = 0; t < n; ++t) {
      const int r = spec.first_tag == FirstTag::top_left ? t / spec.cols : spec.rows - 1 - t / spec.cols;
      const int c = t % spec.cols;
      const double x0 = c * pitch, y0 = r * pitch;
      const std::array<Vec3, 4> pts = {Vec3(x0, y0 + s, 0), Vec3(x0 + s, y0 + s, 0), Vec3(x0 + s, y0, 0),
                                       Vec3(x0, y0, 0)};
      for (int k = 0; k < 4; ++k) {
        b.corner_ids_.push_back(t * 4 + k);
        b.corner_points_.push_back(pts[k]);
      }
    }
  } else {
    if (spec.inner_cols < 2 || spec.inner_cols > kMaxBoardCells)
      throw_input_error(where, "field /inner_cols: must be 2..{}, got {}", kMaxBoardCells, spec.inner_cols);
    if (spec.inner_rows < 2 || spec.inner_rows > kMaxBoardCells)
      throw_input_error(where, "field /inner_rows: must be 2..{}, got {}", kMaxBoardCells, spec.inner_rows);
    if (!(spec.square_size_m > 0) || !std::isfinite(spec.square_size_m))
      throw_input_error(where, "field /square_size_m: must be > 0 metres, got {}", spec.square_size_m);
    const double s = spec.square_size_m;
    const double margin = spec.margin_m < 0 ? s : spec.margin_m;
    b.spec_.margin_m = margin;
    b.min_xy_ = Vec2(-s - margin, -s - margin);
    b.max_xy_ = Vec2(spec.inner_cols * s + margin, spec.inner_rows * s + margin);
    for (int r = 0; r < spec.inner_rows; ++r)
      for (int c = 0; c < spec.inner_cols; ++c) {
        b.corner_ids_.push_back(r * spec.inner_cols + c);
        b.corner_points_.emplace_back(c * s, r * s, 0);
      }
  }
  return b;
}

Board Board::from_json(const json& j, const std::string& where) {
  if (!j.is_object() || !j.contains("type") || !j["type"].is_string())
    throw_input_error(where, "field /type: missing (expected \"aprilgrid\" or \"checkerboard\")");
  const std::string type = j["type"].get<std::string>();
  BoardSpec s;
  std::vector<const char*> required;
  if (type == "aprilgrid") {
    s.type = BoardType::aprilgrid;
    required = {"rows", "cols", "tag_size_m", "tag_spacing_m"};
  } else if (type == "checkerboard") {
    s.type = BoardType::checkerboard;
    required = {"inner_cols", "inner_rows", "square_size_m"};
  } else {
    throw_input_error(where, "field /type: unknown board type '{}' (expected aprilgrid or checkerboard)", type);
  }
  for (const char* k : required)
    if (!j.contains(k)) throw_input_error(where, "field /{}: missing (required for a {})", k, type);
  if (j.contains("family")) {
    if (!j["family"].is_string()) throw_input_error(where, "field /family: expected a string");
    s.family = j["family"].get<std::string>();
  }
  s.rows = int_field(j, "rows", 0, where);
  s.cols = int_field(j, "cols", 0, where);
  s.tag_size_m = num_field(j, "tag_size_m", 0, where);
  s.tag_spacing_m = num_field(j, "tag_spacing_m", 0, where);
  s.first_id = int_field(j, "first_id", 0, where);
  s.border_bits = int_field(j, "border_bits", 1, where);
  if (j.contains("first_tag")) {
    const json& f = j["first_tag"];
    if (!f.is_string() || (f != "top_left" && f != "bottom_left"))
      throw_input_error(where, "field /first_tag: expected \"top_left\" or \"bottom_left\" (Kalibr), got {}", f.dump());
    s.first_tag = f == "top_left" ? FirstTag::top_left : FirstTag::bottom_left;
  }
  if (j.contains("corner_squares")) {
    if (!j["corner_squares"].is_boolean())
      throw_input_error(where, "field /corner_squares: expected true or false, got {}", j["corner_squares"].dump());
    s.corner_squares = j["corner_squares"].get<bool>();
  }
  s.inner_cols = int_field(j, "inner_cols", 0, where);
  s.inner_rows = int_field(j, "inner_rows", 0, where);
  s.square_size_m = num_field(j, "square_size_m", 0, where);
  s.margin_m = num_field(j, "margin_m", -1, where);
  if (j.contains("margin_m") && s.margin_m < 0)
    throw_input_error(where, "field /margin_m: must be >= 0 metres, got {}", s.margin_m);
  Board b = from_spec(s, where);  // geometry first: clearer messages than the schema's
  validate_json(j, "board", where);
  return b;
}

Board Board::from_kalibr_yaml(const std::string& text, const std::string& where) {
  // Kalibr's target files are flat "key: value  # comment" lines.
  std::map<std::string, std::string> kv;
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
    kv[trim(line.substr(0, colon))] = trim(line.substr(colon + 1));
  }
  const auto get = [&](const char* key) -> const std::string& {
    const auto it = kv.find(key);
    if (it == kv.end() || it->second.empty()) throw_input_error(where, "field {}: missing (Kalibr target file)", key);
    return it->second;
  };
  const auto number = [&](const char* key) {
    const std::string& v = get(key);
    char* end = nullptr;
    const double x = std::strtod(v.c_str(), &end);
    if (end == v.c_str() || *end != '\0' || !std::isfinite(x))
      throw_input_error(where, "field {}: expected a number, got '{}'", key, v);
    return x;
  };
  const auto integer = [&](const char* key) {
    const double x = number(key);
    if (x != std::floor(x) || std::abs(x) > 1e6) throw_input_error(where, "field {}: expected an integer, got {}", key, x);
    return static_cast<int>(x);
  };
  const std::string& type = get("target_type");
  BoardSpec s;
  if (type == "aprilgrid") {
    // Kalibr's GridCalibrationTargetAprilgrid: tag36h11 with a 2-bit black
    // border, tag 0 bottom-left, black squares at the gap crossings.
    s.type = BoardType::aprilgrid;
    s.family = "tag36h11";
    s.cols = integer("tagCols");
    s.rows = integer("tagRows");
    s.tag_size_m = number("tagSize");
    const double ratio = number("tagSpacing");
    if (!(ratio > 0)) throw_input_error(where, "field tagSpacing: expected a ratio > 0 of tagSize, got {}", ratio);
    s.tag_spacing_m = ratio * s.tag_size_m;
    s.border_bits = 2;
    s.first_tag = FirstTag::bottom_left;
    s.corner_squares = true;
  } else if (type == "checkerboard") {
    s.type = BoardType::checkerboard;
    s.inner_cols = integer("targetCols");
    s.inner_rows = integer("targetRows");
    const double row = number("rowSpacingMeters"), col = number("colSpacingMeters");
    if (std::abs(row - col) > 1e-9 * std::max(std::abs(row), std::abs(col)))
      throw_input_error(where,
                        "fields rowSpacingMeters {} and colSpacingMeters {} differ: only square squares are supported",
                        row, col);
    s.square_size_m = row;
  } else {
    throw_input_error(where, "field target_type: '{}' is not supported (expected aprilgrid or checkerboard)", type);
  }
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
  const BoardSpec& s = board.spec();
  throw_input_error(where,
                    "{} needs a board whose origin corner can be told apart, but the checkerboard's inner_cols {} x "
                    "inner_rows {} are both {}: it looks the same after a half turn, so views and frames could "
                    "disagree on its corner order. Use one odd and one even count (e.g. 9 x 6), or an AprilGrid; "
                    "symmetric boards are fine for fisheye and static-camera intrinsics",
                    purpose, s.inner_cols, s.inner_rows, s.inner_cols % 2 ? "odd" : "even");
}

json Board::to_json() const {
  json j;
  if (spec_.type == BoardType::aprilgrid) {
    j = {{"type", "aprilgrid"},           {"family", spec_.family},
         {"rows", spec_.rows},            {"cols", spec_.cols},
         {"tag_size_m", spec_.tag_size_m}, {"tag_spacing_m", spec_.tag_spacing_m},
         {"first_id", spec_.first_id},    {"border_bits", spec_.border_bits},
         {"first_tag", spec_.first_tag == FirstTag::top_left ? "top_left" : "bottom_left"},
         {"corner_squares", spec_.corner_squares},
         {"margin_m", spec_.margin_m}};
  } else {
    j = {{"type", "checkerboard"},
         {"inner_cols", spec_.inner_cols},
         {"inner_rows", spec_.inner_rows},
         {"square_size_m", spec_.square_size_m},
         {"margin_m", spec_.margin_m}};
  }
  return j;
}

void Board::save(const std::filesystem::path& path) const { write_json_file(path, to_json()); }

std::optional<Vec3> Board::corner_point(int corner_id) const {
  if (corner_id < 0 || corner_id >= static_cast<int>(corner_points_.size())) return std::nullopt;
  return corner_points_[static_cast<size_t>(corner_id)];
}

std::optional<std::array<int, 4>> Board::tag_corner_ids(int tag_id) const {
  if (spec_.type != BoardType::aprilgrid) return std::nullopt;
  const int t = tag_id - spec_.first_id;
  if (t < 0 || t >= num_tags()) return std::nullopt;
  return std::array<int, 4>{t * 4, t * 4 + 1, t * 4 + 2, t * 4 + 3};
}

Vec3 Board::centre_m() const {
  if (spec_.type == BoardType::aprilgrid) {
    const double pitch = spec_.tag_size_m + spec_.tag_spacing_m;
    return Vec3((spec_.cols * pitch - spec_.tag_spacing_m) / 2, (spec_.rows * pitch - spec_.tag_spacing_m) / 2, 0);
  }
  return Vec3((spec_.inner_cols - 1) * spec_.square_size_m / 2, (spec_.inner_rows - 1) * spec_.square_size_m / 2, 0);
}

double Board::feature_size_m() const {
  if (spec_.type == BoardType::aprilgrid) return spec_.tag_size_m / width_at_border_;
  return spec_.square_size_m;
}

double Board::albedo(const Vec2& xy) const {
  if (!on_board(xy)) return kOffBoard;
  if (spec_.type == BoardType::checkerboard) {
    const double s = spec_.square_size_m;
    const int sx = static_cast<int>(std::floor(xy.x() / s));
    const int sy = static_cast<int>(std::floor(xy.y() / s));
    if (sx < -1 || sx > spec_.inner_cols - 1 || sy < -1 || sy > spec_.inner_rows - 1) return 1.0;
    return ((sx + sy) & 1) == 0 ? 0.0 : 1.0;
  }
  const double pitch = spec_.tag_size_m + spec_.tag_spacing_m;
  if (spec_.corner_squares) {
    // Squares [c·p − g, c·p) × [r·p − g, r·p), c = 0..cols, r = 0..rows.
    const double g = spec_.tag_spacing_m;
    const double ux = xy.x() + g, uy = xy.y() + g;
    const int cc = static_cast<int>(std::floor(ux / pitch)), rr = static_cast<int>(std::floor(uy / pitch));
    if (cc >= 0 && cc <= spec_.cols && rr >= 0 && rr <= spec_.rows && ux - cc * pitch < g && uy - rr * pitch < g)
      return 0.0;
  }
  const int c = static_cast<int>(std::floor(xy.x() / pitch));
  const int r = static_cast<int>(std::floor(xy.y() / pitch));
  if (c < 0 || c >= spec_.cols || r < 0 || r >= spec_.rows) return 1.0;
  const double lx = xy.x() - c * pitch, ly = xy.y() - r * pitch;
  const double s = spec_.tag_size_m;
  if (lx >= s || ly >= s) return 1.0;  // in the spacing
  const double bit = s / width_at_border_;
  const int off = (total_width_ - width_at_border_) / 2;
  const int bx = std::min(width_at_border_ - 1, static_cast<int>(lx / bit)) + off;
  const int by = std::min(width_at_border_ - 1, static_cast<int>(ly / bit)) + off;
  // tag_bits_ is by tag index (id - first_id); grid row r holds indices from
  // the top (top_left) or from the bottom (bottom_left).
  const int row_index = spec_.first_tag == FirstTag::top_left ? r : spec_.rows - 1 - r;
  const size_t t = static_cast<size_t>(row_index * spec_.cols + c);
  return tag_bits_[(t * total_width_ + by) * total_width_ + bx];
}

}  // namespace egocap::capture
