#pragma once
// The studio's marker-less mocap system (Captury-like): the actor's skeleton
// exported as a BVH file the way such a system writes it — its own joint
// names and hierarchy, rooted at the hips, its own units, axes and frame rate,
// with joint noise and a clock that is offset from the video's.
//
// Hierarchy (names as Captury/MotionBuilder-style exporters spell them):
//   Hips (6 channels: Xposition Yposition Zposition + rotations)
//     Spine > Spine1 > Spine2 > Neck > Head > End Site
//     Spine1 > LeftShoulder > LeftArm > LeftForeArm > LeftHand > End Site
//     Spine1 > RightShoulder > RightArm > RightForeArm > RightHand > End Site
//     LeftUpLeg > LeftLeg > LeftFoot > LeftToeBase > End Site   (and Right…)
// Every joint but the root has 3 rotation channels in `rotation_order`
// (default "ZXY": Zrotation Xrotation Yrotation, R = Rz·Rx·Ry).
// Where the body's label points are (core/skeleton.h labels):
//   head = halfway between Head and its End Site, neck = Neck, shoulders = LeftArm/RightArm,
//   elbows = LeftForeArm/RightForeArm, wrists = LeftHand/RightHand,
//   hands = the End Site of LeftHand/RightHand, hips = LeftUpLeg/RightUpLeg,
//   knees = LeftLeg/RightLeg, ankles = LeftFoot/RightFoot,
//   feet = LeftToeBase/RightToeBase.
// The BVH is rigid: every joint's rotation is the world rotation (relative to
// rest) of the body segment it carries, computed from the body's world joint
// frames, so OFFSETs are constant and FK of the file reproduces the body's
// joints exactly when noise_sigma_m = 0 (up to the printed precision).
//
// Mocap world (the file's frame): Y up, the studio's axes permuted
//   x_mocap = y_world, y_mocap = z_world, z_mocap = x_world,
// same origin, in `metres_per_unit` units (default millimetres). In the rest
// pose the actor faces +Z. A mocap system's world is seldom the studio's:
// `world_yaw_deg` and `world_shift_m` move it (default: not at all), so that
//   x_world = Rz(world_yaw_deg) · (axes⁻¹ · x_mocap) + world_shift_m,
// which truth/mocap.json's world_from_mocap states and `egocap register-mocap`
// has to find.
//
// Clock (annotate's convention, `egocap annotate --mocap-offset`):
//   t_mocap = t_video + mocap_offset_s,
// where mocap frame k is at mocap time k / frame_rate_hz and video frame i at
// video time i / video rate; so mocap frame k was captured at video time
// k / frame_rate_hz − mocap_offset_s. mocap_offset_s ≥ 0: the mocap starts
// first. The file covers the whole video.
//
// Noise: each joint's (and End Site's) position gets independent Gaussian
// noise, sigma `noise_sigma_m` per axis, per frame; the root takes its noisy
// position and every other joint is re-aimed (minimal swing, twist kept) at
// its child's noisy position, so bone lengths stay fixed — the file stays a
// valid rigid skeleton, as a real exporter's is.

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "synth/motion.h"
#include "tracker/body_model.h"

namespace egocap::synth {

struct MocapOptions {
  double frame_rate_hz = 50.0;
  double metres_per_unit = 0.001;  ///< file unit (0.001 = millimetres, 0.01 = centimetres)
  std::string units_name = "mm";
  double noise_sigma_m = 0.015;
  double mocap_offset_s = 0.137;   ///< t_mocap = t_video + mocap_offset_s, seconds (>= 0)
  std::string rotation_order = "ZXY";  ///< "ZXY" or "XYZ"
  double world_yaw_deg = 0;        ///< the mocap world turned about the studio's vertical (z), degrees
  Vec3 world_shift_m = Vec3::Zero();  ///< the mocap world's origin in the studio, metres
};

struct MocapExport {
  std::string bvh_text;
  int num_frames = 0;
  /// truth/mocap.json content (schemas/truth-mocap.schema.json).
  nlohmann::json truth;
};

/// Samples the motion at the mocap's clock over video times [0, video_duration_s]
/// (plus a few frames either side) and formats the BVH. Noise from
/// stream(seed, "mocap-noise", frame).
MocapExport export_mocap_bvh(const tracker::BodyModel& body, const Motion& motion, double video_duration_s,
                             const MocapOptions& options, uint64_t seed);

/// The BVH node at each label, core label order, End Sites named "<joint>.end"
/// (annotate's reader's convention); the head is the midpoint of "Head" and
/// "Head.end" (its entry here is "Head").
const std::array<std::string, kNumLabels>& mocap_label_sources();

}  // namespace egocap::synth
