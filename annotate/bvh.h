#pragma once
// Biovision BVH motion files, as Captury, Vicon (Blade/Shogun), MotionBuilder and
// the CMU "cgspeed" conversions write them — and a writer for round trips and
// for the software studio.
//
// File layout (the parser accepts any whitespace/line breaks in the HIERARCHY,
// keywords case-insensitive; MOTION needs one frame per line):
//   HIERARCHY
//   ROOT <name> { OFFSET x y z  CHANNELS n <ch>...  JOINT <name> { ... }  End Site { OFFSET x y z } }
//   MOTION
//   Frames: N
//   Frame Time: dt            (seconds per frame)
//   <N lines of sum(n) numbers, in the order the CHANNELS lines appear>
// Channels: Xposition Yposition Zposition Xrotation Yrotation Zrotation, any
// subset in any order, on any joint. Rotations are degrees.
//
// Kinematics (the convention of Biovision, Blender and MotionBuilder):
//   parent_from_joint = T(translation) * R,  where
//   R = R_c1 * R_c2 * R_c3 for the rotation channels c1, c2, c3 in the order
//       the CHANNELS line lists them (e.g. "Zrotation Xrotation Yrotation" gives
//       Rz * Rx * Ry: the rotation order is per joint and read from the file),
//   translation = OFFSET when the joint has no position channels, otherwise
//       the position channel values (the "replace" policy, default: exporters
//       that put position channels on every joint write the absolute local
//       position there) or OFFSET + channel values ("add"). The two agree on
//       the usual root with OFFSET 0 0 0. A joint with only some position
//       channels takes the missing axes from OFFSET under "replace".
//   world_from_joint = world_from_parent * parent_from_joint; the root's
//       parent is the mocap world frame. End Sites are fixed points: OFFSET in
//       their parent's frame.
// Units: BVH does not state them. BvhReadOptions::units says how many metres
// one file unit is (`m`, `cm`, `mm`, `in`, `cmu` = 0.056444 for CMU's ASF
// units, or a number); `auto` guesses from the body's size — the largest
// distance between two of its nodes, in the rest pose or the first frame,
// whichever is larger; the body starts at the first node that branches, so a
// ground node above the hips (Bandai-Namco's `joint_Root`, metres away) does
// not count — and refuses when that is not a plausible human size (0.8-2.6 m)
// in m, cm or mm. Everything a
// Bvh holds after reading is in METRES (offsets, position channels); rotation
// channels stay in degrees as in the file.
//
// Every failure is an InputError "<file>: line L: <what>" (wrong number of
// values on a MOTION line, unknown channel, bad number, frame count mismatch,
// unbalanced braces...).

#include <filesystem>
#include <string>
#include <vector>

#include "core/geometry.h"

namespace egocap::annotate {

enum class BvhChannel : int { kXpos = 0, kYpos, kZpos, kXrot, kYrot, kZrot };

/// One node of the hierarchy: a joint (with channels) or an End Site (none).
struct BvhJoint {
  std::string name;       ///< End Sites are named "<parent name>.end"
  int parent = -1;        ///< index into Bvh::joints, -1 for a root
  Vec3 offset_m = Vec3::Zero();  ///< OFFSET, in the parent's frame, metres
  std::vector<BvhChannel> channels;  ///< in file order
  bool is_end_site = false;
  int first_channel = 0;  ///< column of channels[0] in a MOTION row
};

enum class BvhPositionPolicy { kReplaceOffset, kAddToOffset };

struct BvhReadOptions {
  /// Metres per file unit: "auto", "m", "cm", "mm", "in", "cmu", or a number ("0.01").
  std::string units = "auto";
  BvhPositionPolicy position_policy = BvhPositionPolicy::kReplaceOffset;
};

/// A parsed file. `motion` is row-major: frame f, column c = motion[f * num_channels + c];
/// position columns are in metres (scaled on read), rotation columns in degrees.
struct Bvh {
  std::string source;  ///< file name for error messages
  std::vector<BvhJoint> joints;  ///< parents come before children (file order)
  int num_channels = 0;
  int num_frames = 0;
  double frame_time_s = 0;
  double metres_per_unit = 1;  ///< the scale that was applied on read
  BvhPositionPolicy position_policy = BvhPositionPolicy::kReplaceOffset;
  std::vector<double> motion;

  double value(int frame, int column) const { return motion[static_cast<size_t>(frame) * num_channels + column]; }
  /// Index of the joint or End Site called `name`, -1 when there is none.
  int find(const std::string& name) const;
  /// Duration covered by the samples: (num_frames - 1) * frame_time_s.
  double duration_s() const { return num_frames > 1 ? (num_frames - 1) * frame_time_s : 0.0; }
};

/// Local transform of joint `j` (parent_from_joint, metres) from one row of channel
/// values (`row` points at the frame's first column).
Rigid3 bvh_local_transform(const Bvh& bvh, int j, const double* row);
/// The rotation a list of rotation channels with these angles (degrees) gives, in order.
Eigen::Quaterniond bvh_rotation(const std::vector<BvhChannel>& channels, const double* values_deg);

/// Forward kinematics of one frame: world_from_joint for every node (joints and
/// End Sites), in the mocap's own world frame, metres.
std::vector<Rigid3> bvh_forward_kinematics(const Bvh& bvh, int frame);
/// Same, from a caller-supplied row of channel values (positions in metres, degrees).
std::vector<Rigid3> bvh_forward_kinematics_row(const Bvh& bvh, const double* row);

/// Forward kinematics at any time t in [0, duration]: between two frames, each
/// joint's local rotation is slerped and position channels are interpolated
/// linearly, then FK runs (so bone lengths are kept, unlike interpolating
/// world positions). Throws InputError when t is outside the clip (± 1e-9 s).
std::vector<Rigid3> bvh_forward_kinematics_at(const Bvh& bvh, double t_s);

/// Parses a BVH file (see the header comment). InputError on any defect.
Bvh read_bvh(const std::filesystem::path& path, const BvhReadOptions& options = {});
/// Parses BVH text; `source` names it in errors.
Bvh parse_bvh(const std::string& text, const std::string& source, const BvhReadOptions& options = {});

/// Metres per unit for a units string ("m", "cm", "mm", "in", "cmu", or a number);
/// InputError naming `where` otherwise. "auto" is not accepted here.
double metres_per_unit_from_string(const std::string& units, const std::string& where);

struct BvhWriteOptions {
  double metres_per_unit = 1.0;  ///< file unit (0.01 writes centimetres)
  int precision = 9;             ///< significant digits of every number
};
/// Writes `bvh` (metres inside) as a BVH file in the given unit. Reading it back
/// with the same unit reproduces joints, channels and motion to `precision`.
std::string format_bvh(const Bvh& bvh, const BvhWriteOptions& options = {});
void write_bvh(const Bvh& bvh, const std::filesystem::path& path, const BvhWriteOptions& options = {});

/// Parses "Xposition" ... "Zrotation" (case-insensitive); false when unknown.
bool bvh_channel_from_string(const std::string& s, BvhChannel* out);
const char* bvh_channel_name(BvhChannel c);

}  // namespace egocap::annotate
