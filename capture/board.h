#pragma once
// Planar boards: AprilTag grids and checkerboards (schemas/board.schema.json).
//
// Board frame (both kinds): seen from the front (the printed side), x runs
// right along the columns, y runs down along the rows, z = x × y points into
// the board (away from a viewer of the front). Metres. The origin is the
// top-left corner of the pattern:
//   aprilgrid     the outer black corner of the tag at row 0, column 0;
//   checkerboard  inner corner 0 (the saddle between the four top-left squares).
// Every pattern corner therefore has x >= 0, y >= 0, z = 0.
//
// AprilGrid layout: the tag at (row r, column c) has id first_id + r·cols + c
// and its black square spans x ∈ [c·p, c·p + s], y ∈ [r·p, r·p + s] with
// s = tag_size_m (edge of the black square, the family's width_at_border bits)
// and pitch p = tag_size_m + tag_spacing_m. The tag image is printed unrotated
// and unmirrored: bit image column ↔ +x, bit image row ↔ +y (as
// apriltag_to_image draws it). Separated tags (spacing ≥ one bit) keep each
// tag's white quiet zone intact so the AprilTag 3 detector finds them (Kalibr's
// touching grids defeat it, FIELD-NOTES).
// Corner ids: corner k of tag t is id (t - first_id)·4 + k, in AprilTag 3's
// order (its `p[k]`, counter-clockwise on screen with y down):
//   k = 0: (x_min, y_max)  bottom-left
//   k = 1: (x_max, y_max)  bottom-right
//   k = 2: (x_max, y_min)  top-right
//   k = 3: (x_min, y_min)  top-left
//
// Checkerboard layout: inner_cols × inner_rows inner corners, id = r·inner_cols + c
// at (c·s, r·s). Squares are indexed by sx = floor(x/s), sy = floor(y/s) ∈
// [-1, inner_cols-1] × [-1, inner_rows-1]; square (sx, sy) is black when
// sx + sy is even (the top-left outer square is black). With one count odd and
// the other even the pattern is not symmetric under a half turn, which lets
// detection tell the origin corner apart; symmetric layouts are refused.
//
// Albedo: 0 = black ink, 1 = white paper, for the pattern plus a white margin
// (default one square / one tag) around it. Points off the physical board give
// kOffBoard (negative). Exact point samples with hard edges: callers that
// render supersample.

#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/geometry.h"

namespace egocap {

enum class BoardType { aprilgrid, checkerboard };

/// Everything a board file says. Fields not used by a type are ignored.
struct BoardSpec {
  BoardType type = BoardType::aprilgrid;
  // aprilgrid
  std::string family = "tag36h11";
  int rows = 0, cols = 0;
  double tag_size_m = 0, tag_spacing_m = 0;
  int first_id = 0;
  int border_bits = 1;
  // checkerboard
  int inner_cols = 0, inner_rows = 0;
  double square_size_m = 0;
  // both: white margin around the pattern; negative = default (one tag / square)
  double margin_m = -1;
};

/// Albedo value for points that are not on the physical board.
inline constexpr double kOffBoard = -1.0;

class Board {
 public:
  /// Validates and builds. InputError "<where>: ..." naming the field for
  /// impossible geometry: non-positive sizes or counts, spacing below one tag
  /// bit, more tags than the family has, a rotationally symmetric checkerboard
  /// (both inner counts odd or both even), an unknown family.
  static Board from_spec(const BoardSpec& spec, const std::string& where = "board");
  static Board from_json(const nlohmann::json& j, const std::string& where);
  /// Reads and validates a board file (schema + geometry checks).
  static Board load(const std::filesystem::path& path);

  nlohmann::json to_json() const;
  void save(const std::filesystem::path& path) const;

  const BoardSpec& spec() const { return spec_; }
  BoardType type() const { return spec_.type; }

  /// Number of corners and their ids (ascending) and board-frame points (z = 0).
  int num_corners() const { return static_cast<int>(corner_ids_.size()); }
  const std::vector<int>& corner_ids() const { return corner_ids_; }
  const std::vector<Vec3>& corner_points() const { return corner_points_; }
  /// Board-frame point of a corner id; nullopt for an id not on this board.
  std::optional<Vec3> corner_point(int corner_id) const;
  /// Largest corner id + 1 (ids are dense: 0 .. max_corner_id()-1).
  int max_corner_id() const { return static_cast<int>(corner_points_.size()); }

  /// AprilGrid: number of tags, tag id of grid cell (r, c), and the four corner
  /// ids of a tag id (nullopt when the tag is not on this board).
  int num_tags() const { return spec_.type == BoardType::aprilgrid ? spec_.rows * spec_.cols : 0; }
  std::optional<std::array<int, 4>> tag_corner_ids(int tag_id) const;

  /// Physical board extent in the board frame (margin included), metres.
  Vec2 min_xy_m() const { return min_xy_; }
  Vec2 max_xy_m() const { return max_xy_; }
  Vec2 size_m() const { return max_xy_ - min_xy_; }
  /// Centre of the pattern (board frame).
  Vec3 centre_m() const;

  /// Albedo at a board-plane point (metres): 0 black … 1 white on the board,
  /// kOffBoard outside it. O(1), thread-safe, no allocation.
  double albedo(const Vec2& xy_m) const;
  bool on_board(const Vec2& xy_m) const {
    return xy_m.x() >= min_xy_.x() && xy_m.x() < max_xy_.x() && xy_m.y() >= min_xy_.y() &&
           xy_m.y() < max_xy_.y();
  }

  /// Smallest printed feature (tag bit or square), metres — sets render resolution.
  double feature_size_m() const;

 private:
  BoardSpec spec_;
  std::vector<int> corner_ids_;
  std::vector<Vec3> corner_points_;
  Vec2 min_xy_ = Vec2::Zero(), max_xy_ = Vec2::Zero();
  // AprilGrid: per tag, the family's bit image (total_width² bytes, 0 black /
  // 1 white, white quiet-zone ring included) as apriltag_to_image renders it.
  int total_width_ = 0, width_at_border_ = 0;
  std::vector<uint8_t> tag_bits_;
};

/// Family facts without a detector: ncodes, width_at_border, total_width.
struct TagFamilyInfo {
  int ncodes = 0, width_at_border = 0, total_width = 0, border_bits = 0;
};
/// InputError for an unsupported family name.
TagFamilyInfo tag_family_info(const std::string& family, const std::string& where);

}  // namespace egocap
