#pragma once
// External motion capture as annotate consumes it: a clip of named points
// (joints and End Sites) sampled over time, from a BVH file (rotations + FK) or
// from a CSV of per-frame joint positions.
//
// CSV layout (what marker-less systems export as "joint positions"):
//   header row: a time column ("time", "time_s", "t" or "timestamp", seconds;
//   or "frame" together with CsvReadOptions::frame_rate_hz) and, for each
//   joint J, three columns "J_x", "J_y", "J_z" (also "J.x", "J:x", "J x";
//   case-insensitive suffix). Separator ',' or ';' or tab (from the header).
//   One row per sample, times strictly increasing, units per CsvReadOptions.
// Frames: everything a clip returns is in the mocap's own world frame, metres.
// The mocap clock starts wherever the file starts (t = 0 at the first BVH frame;
// the CSV's own time column); sync_labels (annotate/labels.h) maps video time onto it.

#include <filesystem>
#include <string>
#include <variant>
#include <vector>

#include "annotate/bvh.h"
#include "core/geometry.h"

namespace egocap::annotate {

struct PositionClip {
  std::string source;
  std::vector<std::string> names;   ///< one per joint
  std::vector<double> times_s;      ///< strictly increasing
  std::vector<Vec3> positions_m;    ///< frame-major: positions_m[f * names.size() + j]
};

struct CsvReadOptions {
  std::string units = "m";        ///< m, cm, mm, in, cmu or metres per unit (no "auto")
  double frame_rate_hz = 0;       ///< only for a "frame" column instead of a time column
};
PositionClip read_position_csv(const std::filesystem::path& path, const CsvReadOptions& options = {});
PositionClip parse_position_csv(const std::string& text, const std::string& source, const CsvReadOptions& options = {});

struct MocapReadOptions {
  std::string format = "auto";  ///< "bvh", "csv" or "auto" (by extension)
  std::string units = "auto";   ///< BVH: see BvhReadOptions; CSV: "auto" means metres
  BvhPositionPolicy position_policy = BvhPositionPolicy::kReplaceOffset;
  double csv_frame_rate_hz = 0;
};

/// A clip of named points. Orientations exist for BVH only (identity for CSV).
class MocapClip {
 public:
  explicit MocapClip(Bvh bvh);
  explicit MocapClip(PositionClip clip);

  const std::string& source() const;
  const std::vector<std::string>& point_names() const { return names_; }
  /// Parent of each point in the mocap tree (-1 for roots and for all CSV points).
  const std::vector<int>& parents() const { return parents_; }
  int find(const std::string& name) const;  ///< -1 when absent
  bool has_orientations() const { return std::holds_alternative<Bvh>(data_); }
  double start_s() const;
  double end_s() const;
  /// Mean sample interval, seconds.
  double sample_interval_s() const;
  int num_samples() const;
  /// Mocap time of stored sample i, seconds (BVH: i · Frame Time).
  double sample_time_s(int i) const;

  /// world_from_point for every point at mocap time t (BVH: slerp of joint rotations
  /// + linear position channels, then FK; CSV: linear positions). InputError when t
  /// is outside [start_s, end_s].
  std::vector<Rigid3> sample(double t_s) const;
  /// The same at a stored sample (no interpolation).
  std::vector<Rigid3> sample_index(int i) const;

  const Bvh* bvh() const { return std::get_if<Bvh>(&data_); }

 private:
  std::variant<Bvh, PositionClip> data_;
  std::vector<std::string> names_;
  std::vector<int> parents_;
};

MocapClip load_mocap(const std::filesystem::path& path, const MocapReadOptions& options = {});

}  // namespace egocap::annotate
