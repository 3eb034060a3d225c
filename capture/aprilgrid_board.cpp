// The AprilGrid layout (BoardType::aprilgrid; capture/board.h says where each
// tag, corner and bit lies): its board-file fields, their checks, and its
// printed pattern. Its detector is capture/aprilgrid_detector.cpp.

#include <algorithm>
#include <cmath>
#include <cstdlib>

#include "capture/apriltag_family.h"
#include "capture/board_pattern.h"
#include "core/error.h"

namespace egocap::capture {
using nlohmann::json;

namespace {
// Named so that a unity build (EGOCAP_UNITY) can hold every board type in one file.
namespace aprilgrid_board {

class AprilGridPattern final : public BoardPattern {
 public:
  AprilGridPattern(const BoardSpec& spec, const std::string& where) : spec_(spec) {
    const AprilTagFamily family(spec.family, where);
    const int ncodes = static_cast<int>(family->ncodes);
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
    if (spec.first_id + spec.rows * spec.cols > ncodes)
      throw_input_error(where, "{} rows x {} cols from first_id {} need tags up to id {}, but {} has only {} tags",
                        spec.rows, spec.cols, spec.first_id, spec.first_id + spec.rows * spec.cols - 1,
                        spec.family, ncodes);
    if (spec.border_bits != 1 && spec.border_bits != 2)
      throw_input_error(where,
                        "field /border_bits: expected 1 (AprilTag 3's tags) or 2 (Kalibr's AprilGrid), got {}",
                        spec.border_bits);
    // The classic families draw a one-bit black border inside width_at_border;
    // border_bits 2 widens it by one bit on each side.
    const int extra = spec.border_bits - 1;
    const int black_bits = family->width_at_border + 2 * extra;
    const double bit = spec.tag_size_m / black_bits;
    if (spec.tag_spacing_m < bit * (1 - 1e-9))
      throw_input_error(where,
                        "field /tag_spacing_m: {} m is less than one tag bit ({} m = tag_size_m / {}): "
                        "touching tags leave no white between them",
                        spec.tag_spacing_m, bit, black_bits);
    margin_m_ = spec.margin_m < 0 ? spec.tag_size_m : spec.margin_m;
    if (margin_m_ < bit * (1 - 1e-9))
      throw_input_error(where, "field /margin_m: {} m is less than one tag bit ({} m): the outer tags need a white border",
                        margin_m_, bit);
    total_width_ = family->total_width + 2 * extra;
    width_at_border_ = black_bits;
    pitch_ = spec.tag_size_m + spec.tag_spacing_m;
    const double squares = spec.corner_squares ? spec.tag_spacing_m : 0.0;
    const Vec2 extent(spec.cols * pitch_ - spec.tag_spacing_m, spec.rows * pitch_ - spec.tag_spacing_m);
    min_xy_ = Vec2(-margin_m_ - squares, -margin_m_ - squares);
    max_xy_ = extent + Vec2(margin_m_ + squares, margin_m_ + squares);
    draw_tags(family, extra);
    // Corners in AprilTag order per tag (see capture/board.h), by tag id.
    const double s = spec.tag_size_m;
    const int n = spec.rows * spec.cols;
    for (int t = 0; t < n; ++t) {
      const int r = spec.first_tag == FirstTag::top_left ? t / spec.cols : spec.rows - 1 - t / spec.cols;
      const int c = t % spec.cols;
      const double x0 = c * pitch_, y0 = r * pitch_;
      const std::array<Vec3, 4> pts = {Vec3(x0, y0 + s, 0), Vec3(x0 + s, y0 + s, 0), Vec3(x0 + s, y0, 0),
                                       Vec3(x0, y0, 0)};
      for (const Vec3& p : pts) corner_points_.push_back(p);
    }
  }

  double margin_m() const { return margin_m_; }

  double albedo_on_board(const Vec2& xy) const override {
    if (spec_.corner_squares) {
      // Squares [c·p − g, c·p) × [r·p − g, r·p), c = 0..cols, r = 0..rows.
      const double g = spec_.tag_spacing_m;
      const double ux = xy.x() + g, uy = xy.y() + g;
      const int cc = static_cast<int>(std::floor(ux / pitch_)), rr = static_cast<int>(std::floor(uy / pitch_));
      if (cc >= 0 && cc <= spec_.cols && rr >= 0 && rr <= spec_.rows && ux - cc * pitch_ < g && uy - rr * pitch_ < g)
        return 0.0;
    }
    const int c = static_cast<int>(std::floor(xy.x() / pitch_));
    const int r = static_cast<int>(std::floor(xy.y() / pitch_));
    if (c < 0 || c >= spec_.cols || r < 0 || r >= spec_.rows) return 1.0;
    const double lx = xy.x() - c * pitch_, ly = xy.y() - r * pitch_;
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

  Vec3 centre_m() const override {
    return Vec3((spec_.cols * pitch_ - spec_.tag_spacing_m) / 2, (spec_.rows * pitch_ - spec_.tag_spacing_m) / 2, 0);
  }
  double feature_size_m() const override { return spec_.tag_size_m / width_at_border_; }
  int num_tags() const override { return spec_.rows * spec_.cols; }
  int tag_black_bits() const override { return width_at_border_; }
  std::optional<std::array<int, 4>> tag_corner_ids(int tag_id) const override {
    const int t = tag_id - spec_.first_id;
    if (t < 0 || t >= num_tags()) return std::nullopt;
    return std::array<int, 4>{t * 4, t * 4 + 1, t * 4 + 2, t * 4 + 3};
  }

 private:
  // Bit images of every tag, as printed: AprilTag 3's image, its black border
  // widened by `extra` bits (the data bits keep their place inside).
  void draw_tags(const AprilTagFamily& family, int extra) {
    const int tw = total_width_;
    const int n = spec_.rows * spec_.cols;
    const int off0 = (family->total_width - family->width_at_border) / 2;  // the white ring
    tag_bits_.assign(static_cast<size_t>(n) * tw * tw, 1);
    for (int t = 0; t < n; ++t) {
      image_u8_t* im = apriltag_to_image(family.get(), spec_.first_id + t);  // we own im
      uint8_t* dst = &tag_bits_[static_cast<size_t>(t) * tw * tw];
      for (int y = off0; y < off0 + width_at_border_; ++y)
        for (int x = off0; x < off0 + width_at_border_; ++x) dst[y * tw + x] = 0;  // the (widened) black square
      for (int y = off0; y < off0 + static_cast<int>(family->width_at_border); ++y)
        for (int x = off0; x < off0 + static_cast<int>(family->width_at_border); ++x)
          dst[(y + extra) * tw + x + extra] = im->buf[y * im->stride + x] > 127 ? 1 : 0;
      // image_u8_destroy is not exported by Debian's libapriltag; it frees buf, then the struct.
      std::free(im->buf);
      std::free(im);
    }
  }

  BoardSpec spec_;
  double margin_m_ = 0, pitch_ = 0;
  // Per tag, its bit image as printed (total_width_² bytes, 0 black / 1 white,
  // white quiet-zone ring included). width_at_border_: bits across the black
  // square (the family's width_at_border + 2·(border_bits − 1)).
  int total_width_ = 0, width_at_border_ = 0;
  std::vector<uint8_t> tag_bits_;
};

void read_json(const json& j, BoardSpec& s, const std::string& where) {
  for (const char* k : {"rows", "cols", "tag_size_m", "tag_spacing_m"})
    if (!j.contains(k)) throw_input_error(where, "field /{}: missing (required for a aprilgrid)", k);
  if (j.contains("family")) {
    if (!j["family"].is_string()) throw_input_error(where, "field /family: expected a string");
    s.family = j["family"].get<std::string>();
  }
  s.rows = json_int_field(j, "rows", 0, where);
  s.cols = json_int_field(j, "cols", 0, where);
  s.tag_size_m = json_number_field(j, "tag_size_m", 0, where);
  s.tag_spacing_m = json_number_field(j, "tag_spacing_m", 0, where);
  s.first_id = json_int_field(j, "first_id", 0, where);
  s.border_bits = json_int_field(j, "border_bits", 1, where);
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
}

// Kalibr's GridCalibrationTargetAprilgrid: tag36h11 with a 2-bit black border,
// tag 0 bottom-left, black squares at the gap crossings.
void read_kalibr(const KalibrTarget& k, BoardSpec& s) {
  s.family = "tag36h11";
  s.cols = k.integer("tagCols");
  s.rows = k.integer("tagRows");
  s.tag_size_m = k.number("tagSize");
  const double ratio = k.number("tagSpacing");
  if (!(ratio > 0)) throw_input_error(k.where, "field tagSpacing: expected a ratio > 0 of tagSize, got {}", ratio);
  s.tag_spacing_m = ratio * s.tag_size_m;
  s.border_bits = 2;
  s.first_tag = FirstTag::bottom_left;
  s.corner_squares = true;
}

json write_json(const BoardSpec& s) {
  return {{"family", s.family},
          {"rows", s.rows},
          {"cols", s.cols},
          {"tag_size_m", s.tag_size_m},
          {"tag_spacing_m", s.tag_spacing_m},
          {"first_id", s.first_id},
          {"border_bits", s.border_bits},
          {"first_tag", s.first_tag == FirstTag::top_left ? "top_left" : "bottom_left"},
          {"corner_squares", s.corner_squares}};
}

std::shared_ptr<const BoardPattern> make_pattern(const BoardSpec& spec, const std::string& where, double* margin_m) {
  auto pattern = std::make_shared<const AprilGridPattern>(spec, where);
  *margin_m = pattern->margin_m();
  return pattern;
}

}  // namespace aprilgrid_board
}  // namespace

const BoardLayout& aprilgrid_layout() {
  static const BoardLayout layout{aprilgrid_board::read_json, aprilgrid_board::read_kalibr,
                                  aprilgrid_board::write_json, aprilgrid_board::make_pattern};
  return layout;
}

}  // namespace egocap::capture
