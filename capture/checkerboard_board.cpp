// The checkerboard layout (BoardType::checkerboard; capture/board.h says
// where each corner and square lies): its board-file fields, their checks, and
// its printed pattern. Its detector is capture/checkerboard_detector.cpp.

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "capture/board_pattern.h"
#include "core/error.h"

namespace egocap::capture {
using nlohmann::json;

namespace {
// Named so that a unity build (EGOCAP_UNITY) can hold every board type in one file.
namespace checkerboard_board {

class CheckerboardPattern final : public BoardPattern {
 public:
  CheckerboardPattern(const BoardSpec& spec, const std::string& where) : spec_(spec) {
    if (spec.inner_cols < 2 || spec.inner_cols > kMaxBoardCells)
      throw_input_error(where, "field /inner_cols: must be 2..{}, got {}", kMaxBoardCells, spec.inner_cols);
    if (spec.inner_rows < 2 || spec.inner_rows > kMaxBoardCells)
      throw_input_error(where, "field /inner_rows: must be 2..{}, got {}", kMaxBoardCells, spec.inner_rows);
    if (!(spec.square_size_m > 0) || !std::isfinite(spec.square_size_m))
      throw_input_error(where, "field /square_size_m: must be > 0 metres, got {}", spec.square_size_m);
    const double s = spec.square_size_m;
    margin_m_ = spec.margin_m < 0 ? s : spec.margin_m;
    min_xy_ = Vec2(-s - margin_m_, -s - margin_m_);
    max_xy_ = Vec2(spec.inner_cols * s + margin_m_, spec.inner_rows * s + margin_m_);
    for (int r = 0; r < spec.inner_rows; ++r)
      for (int c = 0; c < spec.inner_cols; ++c) corner_points_.emplace_back(c * s, r * s, 0);
  }

  double margin_m() const { return margin_m_; }

  double albedo_on_board(const Vec2& xy) const override {
    const double s = spec_.square_size_m;
    const int sx = static_cast<int>(std::floor(xy.x() / s));
    const int sy = static_cast<int>(std::floor(xy.y() / s));
    if (sx < -1 || sx > spec_.inner_cols - 1 || sy < -1 || sy > spec_.inner_rows - 1) return 1.0;
    return ((sx + sy) & 1) == 0 ? 0.0 : 1.0;
  }
  Vec3 centre_m() const override {
    return Vec3((spec_.inner_cols - 1) * spec_.square_size_m / 2, (spec_.inner_rows - 1) * spec_.square_size_m / 2, 0);
  }
  double feature_size_m() const override { return spec_.square_size_m; }
  std::string origin_ambiguity() const override {
    if (spec_.inner_cols % 2 != spec_.inner_rows % 2) return {};
    return fmt::format("the checkerboard's inner_cols {} x inner_rows {} are both {}: it looks the same after a half turn",
                       spec_.inner_cols, spec_.inner_rows, spec_.inner_cols % 2 ? "odd" : "even");
  }

 private:
  BoardSpec spec_;
  double margin_m_ = 0;
};

void read_json(const json& j, BoardSpec& s, const std::string& where) {
  for (const char* k : {"inner_cols", "inner_rows", "square_size_m"})
    if (!j.contains(k)) throw_input_error(where, "field /{}: missing (required for a checkerboard)", k);
  s.inner_cols = json_int_field(j, "inner_cols", 0, where);
  s.inner_rows = json_int_field(j, "inner_rows", 0, where);
  s.square_size_m = json_number_field(j, "square_size_m", 0, where);
}

void read_kalibr(const KalibrTarget& k, BoardSpec& s) {
  s.inner_cols = k.integer("targetCols");
  s.inner_rows = k.integer("targetRows");
  const double row = k.number("rowSpacingMeters"), col = k.number("colSpacingMeters");
  if (std::abs(row - col) > 1e-9 * std::max(std::abs(row), std::abs(col)))
    throw_input_error(k.where,
                      "fields rowSpacingMeters {} and colSpacingMeters {} differ: only square squares are supported",
                      row, col);
  s.square_size_m = row;
}

json write_json(const BoardSpec& s) {
  return {{"inner_cols", s.inner_cols}, {"inner_rows", s.inner_rows}, {"square_size_m", s.square_size_m}};
}

std::shared_ptr<const BoardPattern> make_pattern(const BoardSpec& spec, const std::string& where, double* margin_m) {
  auto pattern = std::make_shared<const CheckerboardPattern>(spec, where);
  *margin_m = pattern->margin_m();
  return pattern;
}

}  // namespace checkerboard_board
}  // namespace

const BoardLayout& checkerboard_layout() {
  static const BoardLayout layout{checkerboard_board::read_json, checkerboard_board::read_kalibr,
                                  checkerboard_board::write_json, checkerboard_board::make_pattern};
  return layout;
}

}  // namespace egocap::capture
