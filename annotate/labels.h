#pragma once
// From 3D label points to 2D fisheye labels: time sync, projection, visibility,
// mirroring.
//
// Chain (all rigid transforms a_from_b, metres):
//   x_in_cam = (world_from_rig · rig_from_camera)^-1 · world_from_mocap · x_in_mocap
//   (u, v)   = camera.project(x_in_cam)      (core OCamCamera: OpenCV pixels)
// world_from_rig comes from capture's rig trajectory (storage RigPoseRow),
// rig_from_camera from hand-eye calibration (storage CameraRow).
// Visibility (COCO):
//   0  no rig pose for the frame, no mocap for the frame, the point outside the
//      camera's valid field of view (project() refuses it), outside the image
//      (core in_image) or outside the lens's image circle when the model has
//      one (core in_image_circle: measured in the lens's frames, the black
//      border beyond it sees nothing); uv is NaN then;
//   1  inside the image but the ray from the camera centre to the label's
//      surface is blocked by the body (annotate/occlusion.h);
//   2  visible.
// Time: video frame i of a sequence is at t_video = i / frame_rate_hz; the
// mocap sample for it is taken at t_mocap = t_video + mocap_offset_s (the mocap
// clock reads mocap_offset_s when the video starts).

#include <array>
#include <cmath>
#include <limits>
#include <optional>
#include <vector>

#include "annotate/mapping.h"
#include "annotate/mocap.h"
#include "annotate/occlusion.h"
#include "core/camera.h"
#include "core/geometry.h"
#include "core/skeleton.h"

namespace egocap::annotate {

struct Label2d {
  Vec2 uv_px = Vec2::Constant(std::numeric_limits<double>::quiet_NaN());
  Visibility visibility = Visibility::kNotLabelled;
};
using Labels2d = std::array<Label2d, kNumLabels>;
using Labels3d = std::array<Vec3, kNumLabels>;

/// A calibrated fisheye camera on the rig.
struct RigCamera {
  std::string name;
  CameraModel model;
  Rigid3 rig_from_camera;
};

/// Projects the 18 world points into `camera` with the rig at `world_from_rig`.
/// `body` null skips the occlusion test (every in-image label is visible, 2).
Labels2d project_labels(const Labels3d& labels_in_world, const Rigid3& world_from_rig, const RigCamera& camera,
                        const OcclusionBody* body, const OcclusionOptions& occlusion = {});

/// All labels not labelled (uv NaN, visibility 0): a frame without rig pose or mocap.
Labels2d unlabelled();

/// Mirror image of labels in an image `width_px` wide: u' = (width − 1) − u (OpenCV
/// pixel centres), v' = v, and label l moves to kLabelFlip[l] (the subject's left
/// becomes the mirrored subject's right). Visibility is kept. Applying it twice
/// gives the input back.
Labels2d mirror_labels(const Labels2d& labels, int width_px);

/// world_from_mocap (a rotation) from an axes spec: for each studio axis x, y, z in
/// turn, the mocap axis it is, with an optional sign: "xyz" = identity (a z-up mocap),
/// "x-zy" = a Y-up mocap facing +z (BVH's usual: studio y = −mocap z, studio z =
/// mocap y), "zxy" = studio x = mocap z, y = mocap x, z = mocap y (the software
/// studio's Y-up export). Also "z_up" (= "xyz") and "y_up" (= "x-zy"). InputError
/// naming `where` for anything that is not a proper rotation.
Rigid3 world_from_mocap_axes(const std::string& spec, const std::string& where);

struct SyncOptions {
  double mocap_offset_s = 0;  ///< t_mocap = t_video + mocap_offset_s
  /// What to do with video frames outside the mocap clip: throw (default: a short
  /// mocap file is usually the wrong file or the wrong offset), or leave them
  /// without labels (nullopt: visibility 0 downstream).
  bool allow_partial = false;
  Rigid3 world_from_mocap;  ///< mocap frame -> studio frame
  double mocap_scale = 1.0;  ///< x_world = world_from_mocap · (mocap_scale · x_mocap) (a registration's scale)
};

/// How far (in mocap sample intervals) a video frame may lie outside the clip and
/// still take the first or last sample. A file's Frame Time is rounded
/// ("0.03333333" for 30 Hz, CMU's ".0083333" for 120 Hz), so a clip exactly as
/// long as the video ends a little before its last frame (16 samples at
/// 0.03333333 s end at 0.49999995 s, the 16th video frame is at 0.5 s); a tenth
/// of a frame holds the end sample for at most 3.3 ms at 30 Hz.
inline constexpr double kMocapEndToleranceFrames = 0.1;
/// kMocapEndToleranceFrames · the clip's sample interval, seconds (at least 1e-9).
double mocap_end_tolerance_s(const MocapClip& clip);

/// The label points (studio frame) of each video timestamp, interpolated from the
/// clip (BVH: slerped joint rotations then FK; CSV: linear positions); a frame
/// within mocap_end_tolerance_s of the clip's ends takes its first or last sample.
/// InputError naming `where`, the clip and the uncovered frames (times to the
/// nanosecond, and how far outside) when the clip does not cover them and
/// !allow_partial. `torso`, when given, receives per video frame the
/// body joints the mapping gives (studio frame; all unset where there is no mocap).
std::vector<std::optional<Labels3d>> sync_labels(const MocapClip& clip, const ResolvedMapping& mapping,
                                                 const std::vector<double>& video_times_s, const SyncOptions& options,
                                                 const std::string& where, std::vector<TorsoJoints>* torso = nullptr);

/// The torso joints of kMappingBodyJoints-ordered points (mapping.h body_joint_points).
TorsoJoints torso_joints(const std::array<std::optional<Vec3>, kMappingBodyJoints.size()>& points);

}  // namespace egocap::annotate
