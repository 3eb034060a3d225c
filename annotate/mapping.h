#pragma once
// From a mocap skeleton's names to EgoCap's 18 labels (core/skeleton.h).
//
// A mapping file (schemas/mocap-mapping.schema.json) gives, for every label,
// one of:
//   {"point": "LeftForeArm"}                 a joint, or an End Site written
//                                            "<parent>.end" (annotate/bvh.h)
//   {"from": "Head", "toward": "Head.end", "fraction": 0.5}
//                                            the point a fraction of the way
//                                            from one point toward another
//   {"point": "LeftFoot", "offset_m": [0, -0.05, 0.12]}
//                                            a fixed offset (metres) in the
//                                            joint's own frame (BVH only: a CSV
//                                            of positions has no joint frames)
// Optionally, "body_joints" gives torso joints the 18 labels lack, in the same
// three forms, for the occlusion body (annotate/occlusion.h TorsoJoints):
//   "body_joints": {"spine_upper": {"point": "Spine2"},   the chest joint
//                   "spine_lower": {"point": "Spine1"},   the waist joint
//                   "pelvis":      {"point": "Hips"}}     any subset of these
// (core/skeleton.h kJointNames). A mapping without it places the torso from
// the labels, as before.
// Built-in mappings live in schemas/mappings/<name>.json: "captury" (Captury /
// Mixamo-like: Hips, Spine, LeftArm, LeftForeArm, LeftHand, LeftUpLeg, ...),
// "cmu" (CMU cgspeed BVH: LHipJoint, LeftUpLeg, ..., LeftHandIndex1), "vicon"
// (Plug-in Gait segment names: LFemur, LTibia, LFoot, LToes, LHumerus, ...), and
// "egocap" (the workbench's own joint names, as the software studio writes them).

#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "annotate/mocap.h"
#include "core/geometry.h"
#include "core/skeleton.h"

namespace egocap::annotate {

struct LabelSource {
  enum class Kind { kPoint, kBetween, kOffset };
  Kind kind = Kind::kPoint;
  std::string a;             ///< the point (kPoint, kOffset) or the start (kBetween)
  std::string b;             ///< kBetween: the end
  double fraction = 0;       ///< kBetween: 0 at a, 1 at b
  Vec3 offset_m = Vec3::Zero();  ///< kOffset: in a's frame
};

/// The torso joints a mapping's "body_joints" may name, in this order.
inline constexpr std::array<Joint, 3> kMappingBodyJoints = {Joint::kSpineUpper, Joint::kSpineLower, Joint::kPelvis};

struct MocapMapping {
  std::string name;
  std::string source;  ///< file it came from (for errors)
  std::array<LabelSource, kNumLabels> labels;
  /// kMappingBodyJoints order; unset = the mapping does not give that joint.
  std::array<std::optional<LabelSource>, kMappingBodyJoints.size()> body_joints;
};

/// Parses and validates a mapping (schema + every label present once).
MocapMapping mapping_from_json(const nlohmann::json& j, const std::string& where);
nlohmann::json mapping_to_json(const MocapMapping& m);
/// A built-in name ("captury", "cmu", "vicon", "egocap") or a path to a JSON file.
MocapMapping load_mapping(const std::string& name_or_path);
/// Names of the built-in mappings found in schemas/mappings/.
std::vector<std::string> builtin_mapping_names();

/// A mapping bound to one clip: point indices instead of names.
struct ResolvedMapping {
  struct Entry {
    LabelSource::Kind kind;
    int a = -1, b = -1;
    double fraction = 0;
    Vec3 offset_m = Vec3::Zero();
  };
  std::array<Entry, kNumLabels> labels;
  std::array<std::optional<Entry>, kMappingBodyJoints.size()> body_joints;
  /// Body joints of the mapping the clip cannot give (left unset), one line each.
  std::vector<std::string> skipped_body_joints;
};

/// Binds `m` to `clip`. InputError naming the mapping, the label and the missing
/// name (with the clip's file) when the clip lacks a point a label uses, or when
/// an offset needs joint orientations the clip does not have. Body joints are
/// optional extras: one the clip cannot give is left unset (the occlusion body
/// then places it from the labels) and listed in skipped_body_joints.
ResolvedMapping resolve_mapping(const MocapMapping& m, const MocapClip& clip);

/// Two labels the mapping puts on one point: a mapping error (a joint with
/// OFFSET 0 0 0 named for a hand gives the wrist twice).
struct CoincidentLabels {
  Label a, b;                 ///< a < b in label order
  double max_distance_m = 0;  ///< the largest distance between them over the frames checked
  int frames = 0;             ///< frames checked
};
/// The label pairs that lie within `within_m` of each other in every one of up to
/// `max_frames` stored samples spread over the clip (all samples when it has
/// fewer). Distances are the mocap's own (metres), unchanged by the axes.
std::vector<CoincidentLabels> coincident_labels(const ResolvedMapping& m, const MocapClip& clip, double within_m = 1e-3,
                                                int max_frames = 200);

/// The 18 label points (same frame and units as `world_from_point`).
std::array<Vec3, kNumLabels> label_points(const ResolvedMapping& m, const std::vector<Rigid3>& world_from_point);
/// The body joints the mapping gives (kMappingBodyJoints order; unset where it gives none).
std::array<std::optional<Vec3>, kMappingBodyJoints.size()> body_joint_points(const ResolvedMapping& m,
                                                                             const std::vector<Rigid3>& world_from_point);

}  // namespace egocap::annotate
