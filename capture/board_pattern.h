#pragma once
// A board type's layout: what its spec fields mean on paper. Each type has one
// unit (capture/aprilgrid_board.cpp, capture/checkerboard_board.cpp) that reads
// its fields from a board file (the project's JSON, Kalibr's target YAML),
// writes them back, validates them and builds its BoardPattern: the corners,
// the extent and the printed albedo. Board (capture/board.h) is the one
// caller; everything else asks Board.
//
// Frames and units are capture/board.h's: board frame, metres, corner ids dense
// from 0.

#include <array>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "capture/board.h"
#include "core/geometry.h"

namespace egocap::capture {

/// The printed pattern of one validated board. Immutable, shared by the
/// copies of a Board; albedo is called per render sample from many threads.
class BoardPattern {
 public:
  virtual ~BoardPattern() = default;

  /// Board-frame corner points (z = 0) by corner id 0 .. n-1.
  const std::vector<Vec3>& corner_points() const { return corner_points_; }
  /// Physical extent (margin included), board frame, metres.
  Vec2 min_xy_m() const { return min_xy_; }
  Vec2 max_xy_m() const { return max_xy_; }

  /// Albedo (0 black ink … 1 white paper) at a point inside the extent.
  virtual double albedo_on_board(const Vec2& xy_m) const = 0;
  /// Centre of the pattern (board frame).
  virtual Vec3 centre_m() const = 0;
  /// Smallest printed feature (tag bit or square), metres.
  virtual double feature_size_m() const = 0;
  /// Why the origin corner cannot be told from an image (a checkerboard that
  /// looks the same after a half turn); empty when it can.
  virtual std::string origin_ambiguity() const { return {}; }
  /// Tags (AprilGrid): their count, the bits across a tag's black square, the
  /// four corner ids of a tag id. None for boards without tags.
  virtual int num_tags() const { return 0; }
  virtual int tag_black_bits() const { return 0; }
  virtual std::optional<std::array<int, 4>> tag_corner_ids(int /*tag_id*/) const { return std::nullopt; }

 protected:
  std::vector<Vec3> corner_points_;
  Vec2 min_xy_ = Vec2::Zero(), max_xy_ = Vec2::Zero();
};

/// The flat `key: value` fields of a Kalibr target file, with typed getters
/// whose InputErrors name the key ("<where>: field tagSize: ...").
struct KalibrTarget {
  std::map<std::string, std::string> fields;
  std::string where;
  const std::string& text(const char* key) const;
  double number(const char* key) const;
  int integer(const char* key) const;
};

/// One type's layout, reached through its BoardTypeInfo (capture/board_type.h).
struct BoardLayout {
  /// Reads the type's fields of a board JSON object into `spec` (type and
  /// margin_m are read by the caller); InputError naming the field.
  void (*read_json)(const nlohmann::json& j, BoardSpec& spec, const std::string& where) = nullptr;
  /// Kalibr's fields for this target_type; nullptr when Kalibr has no such target.
  void (*read_kalibr)(const KalibrTarget& target, BoardSpec& spec) = nullptr;
  /// The type's fields as the board JSON writes them (margin_m and type added by the caller).
  nlohmann::json (*write_json)(const BoardSpec& spec) = nullptr;
  /// Validates `spec` (InputError "<where>: field /…: …" for impossible
  /// geometry) and builds the pattern. `margin_m`: the resolved margin, which
  /// the caller stores back into the spec.
  std::shared_ptr<const BoardPattern> (*make_pattern)(const BoardSpec& spec, const std::string& where,
                                                      double* margin_m) = nullptr;
};

const BoardLayout& aprilgrid_layout();     // capture/aprilgrid_board.cpp
const BoardLayout& checkerboard_layout();  // capture/checkerboard_board.cpp

/// Board JSON field readers shared by the layouts: absent -> `fallback`;
/// InputError naming the field for a wrong type or an integer beyond 32 bits.
double json_number_field(const nlohmann::json& j, const char* key, double fallback, const std::string& where);
int json_int_field(const nlohmann::json& j, const char* key, int fallback, const std::string& where);

/// Rows, columns and inner corners a side of any board (a 10 000-tag side is no
/// printable board); products of two sides stay far inside an int.
inline constexpr int kMaxBoardCells = 10000;

}  // namespace egocap::capture
