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
// AprilGrid layout: the tag in grid cell (row r, column c) has id
//   first_id + r·cols + c              first_tag = top_left (default)
//   first_id + (rows − 1 − r)·cols + c first_tag = bottom_left (Kalibr: tag 0
//                                       bottom-left, ids along x, rows going up)
// and its black square spans x ∈ [c·p, c·p + s], y ∈ [r·p, r·p + s] with
// s = tag_size_m (edge of the black square) and pitch p = tag_size_m +
// tag_spacing_m. The black square is width_at_border + 2·(border_bits − 1)
// bits wide: 8 for tag36h11 with AprilTag 3's 1-bit border, 10 with Kalibr's
// 2-bit border (the data bits keep their place inside, the extra ring is
// black). The tag image is printed unrotated and unmirrored: bit image column
// ↔ +x, bit image row ↔ +y (as apriltag_to_image draws it).
// corner_squares (Kalibr's target generator): a black square of side
// tag_spacing_m fills every crossing of the gaps, the outer ones included
// (x, y ∈ [c·p − g, c·p) for c = 0..cols, g = tag_spacing_m); it touches the
// four tags around it at their corners, so each tag corner is a saddle point
// (refined as one by detection). The margin then starts at the squares' outer edge.
// Detection (capture/detect.h): 1-bit borders with separated tags by AprilTag 3
// (Kalibr's grids defeat it: their touching black corner squares break the
// white quad border it looks for, apriltag issues #141, #328, #370); 2-bit borders by OpenCV's
// aruco.
// Corner ids: corner k of tag t is id (t - first_id)·4 + k, in AprilTag 3's
// order (its `p[k]`, counter-clockwise on screen with y down), which is also
// Kalibr's order for its tags (bottom-left, bottom-right, top-right, top-left
// as printed):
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
// detection tell the origin corner apart. A symmetric layout (both counts odd
// or both even, as OCamCalib's sample boards) looks the same after a half turn:
// it is accepted (symmetric() is true) and detection picks one of the two
// orders (corner 0 nearer the image's top-left). That costs nothing where each
// image has its own board pose (fisheye and static intrinsics); where the
// origin ties views or frames together (rig pose, hand–eye), the estimators
// refuse it through require_unambiguous_origin() with the reason.
//
// Albedo: 0 = black ink, 1 = white paper, for the pattern plus a white margin
// (default one square / one tag) around it. Points off the physical board give
// kOffBoard (negative). Exact point samples with hard edges: callers that
// render supersample.

#include <array>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/geometry.h"

namespace egocap::capture {

/// What each type does its own way — its layout (fields, checks, corners,
/// albedo: capture/board_pattern.h), its detector, fisheye calibration's
/// detection, guided refinement, its wireframe — is its entry in
/// capture/board_type.h; Board asks the entry.
enum class BoardType { aprilgrid, checkerboard };
/// Where tag first_id sits: top-left, ids along rows downwards (this project's
/// default), or bottom-left, rows going up (Kalibr's AprilGrid).
enum class FirstTag { top_left, bottom_left };

/// Everything a board file says. Fields not used by a type are ignored.
struct BoardSpec {
  BoardType type = BoardType::aprilgrid;
  // aprilgrid
  std::string family = "tag36h11";
  int rows = 0, cols = 0;
  double tag_size_m = 0, tag_spacing_m = 0;
  int first_id = 0;
  int border_bits = 1;  ///< 1 (AprilTag 3's layout) or 2 (Kalibr's)
  FirstTag first_tag = FirstTag::top_left;
  bool corner_squares = false;  ///< Kalibr's black squares at the gap crossings
  // checkerboard
  int inner_cols = 0, inner_rows = 0;
  double square_size_m = 0;
  // both: white margin around the pattern; negative = default (one tag / square)
  double margin_m = -1;
};

/// Albedo value for points that are not on the physical board.
inline constexpr double kOffBoard = -1.0;

class BoardPattern;  // capture/board_pattern.h: one type's printed layout

class Board {
 public:
  /// Validates and builds. InputError "<where>: ..." naming the field for
  /// impossible geometry: non-positive sizes or counts, spacing below one tag
  /// bit, more tags than the family has, border_bits other than 1 or 2, an
  /// unknown family.
  static Board from_spec(const BoardSpec& spec, const std::string& where = "board");
  static Board from_json(const nlohmann::json& j, const std::string& where);
  /// Kalibr's target YAML (flat `key: value` lines, `#` comments):
  ///   target_type: aprilgrid    tagCols, tagRows, tagSize (m, the black
  ///                             square's edge), tagSpacing (ratio to tagSize)
  ///                             → border_bits 2, first_tag bottom_left,
  ///                             corner_squares, tag36h11 from id 0;
  ///   target_type: checkerboard targetCols, targetRows (inner corners),
  ///                             rowSpacingMeters, colSpacingMeters (equal:
  ///                             square squares only).
  /// InputError "<where>: field <key>: ..." for a missing or bad field, an
  /// unsupported target_type (circlegrid).
  static Board from_kalibr_yaml(const std::string& text, const std::string& where);
  /// Reads and validates a board file: .yaml/.yml as Kalibr's target file,
  /// anything else as the project's JSON (schema + geometry checks).
  static Board load(const std::filesystem::path& path);

  nlohmann::json to_json() const;
  void save(const std::filesystem::path& path) const;

  const BoardSpec& spec() const { return spec_; }
  BoardType type() const { return spec_.type; }
  /// A board that looks the same after a half turn (a checkerboard with both
  /// inner counts odd or both even): its origin corner cannot be told from the
  /// image. origin_ambiguity() says why, for a message; empty when not.
  bool symmetric() const { return !origin_ambiguity_.empty(); }
  const std::string& origin_ambiguity() const { return origin_ambiguity_; }
  /// Bits across a tag's black square (aprilgrid; 0 for a checkerboard).
  int tag_black_bits() const;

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
  int num_tags() const;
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
  BoardSpec spec_;  ///< as validated, margin_m resolved
  std::shared_ptr<const BoardPattern> pattern_;  ///< the type's layout; null for a default-constructed Board
  // The pattern's corners and extent, kept here for the inline queries.
  std::vector<int> corner_ids_;
  std::vector<Vec3> corner_points_;
  Vec2 min_xy_ = Vec2::Zero(), max_xy_ = Vec2::Zero();
  std::string origin_ambiguity_;
};

/// InputError "<where>: <purpose> needs a board whose origin corner can be told
/// apart ..." for a symmetric checkerboard; nothing otherwise. For estimators
/// that tie several views or frames to one board frame (rig pose, hand–eye).
void require_unambiguous_origin(const Board& board, const std::string& where, const std::string& purpose);

}  // namespace egocap::capture
