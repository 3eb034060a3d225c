#pragma once
// The studio's fixed hardware: the ring of static pinhole cameras and the
// head rig (two fisheye cameras + the board on the rig).
//
// Frames (the README's conventions: metres, OpenCV camera axes, a_from_b):
//   world  studio frame, z up, metres, origin on the floor at the centre of
//          the capture volume.
//   rig    the head rig's frame (tracker/body_model.h): origin midway between
//          the two fisheye centres, axes parallel to the head frame (x forward,
//          y to the wearer's left, z up), metres. rig_from_fisheye is the
//          tracker's default; head_from_rig is HeadRigOptions::head_from_rig
//          (written to truth/studio.json).
//   board  capture/board.h: origin at the first corner, x along columns,
//          y along rows, z into the board (away from the viewer).
//   cam    OpenCV camera frame of every camera.

#include <cstdint>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/geometry.h"

namespace egocap::synth {

struct StaticCameraOptions {
  int count = 8;
  int width = 1280;   ///< pixels
  int height = 1024;  ///< pixels
  double focal_min_px = 1000, focal_max_px = 1200;  ///< at 1280 px width (scaled with width)
  double ring_radius_min_m = 3.5, ring_radius_max_m = 4.0;
  double height_min_m = 1.6, height_max_m = 2.6;
  /// What every camera looks at (core look_at), world metres.
  Vec3 look_at_world_m = {0.0, 0.0, 1.1};
};

/// N static cameras "cam00".."camNN" on a ring (evenly spaced azimuths with a
/// few degrees of jitter), each with its own focal length (fx ≈ fy within
/// 0.2 %), principal point within ±2 % of the centre, distortion
/// k1 ∈ [-0.1, 0.1], |k2| ≤ 0.05, |p1|, |p2| ≤ 5e-4, k3 = 0, and
/// cam_from_world from look_at with world z up. Drawn from stream(seed, "static-cameras").
std::vector<CameraCalibration> make_static_cameras(const StaticCameraOptions& options, uint64_t seed);

struct HeadRigOptions {
  int width = 1280;    ///< fisheye image, pixels
  int height = 1024;
  double baseline_m = 0.35;  ///< distance between the fisheye centres (paper: 30–40 cm)
  /// Board size, metres (its physical extent in the board frame starts at
  /// board_min_m and ends at board_max_m; the board is centred on its mount).
  Vec2 board_min_m = {0, 0};
  Vec2 board_max_m = {0.3, 0.2};
  /// Where the camera boom sits on the head: the rig origin 0.25 m in front
  /// of and 0.04 m below the head centre (lenses at nose height), axes as the
  /// head. The head centre is then ~88° off the optical axes: only the front
  /// of the face shows at the top rim of the fisheye circle (~6 % of it) and
  /// the body fills the view below (the paper's Fig. 1). The tracker's
  /// default_head_from_rig() (0.12 m in front, 0.06 m above) put the head over
  /// 12 % of the circle; it is kept for the annotate tests that are tuned to
  /// it — the studio writes its own mount in truth/studio.json (head_from_rig).
  Rigid3 head_from_rig = Rigid3(Eigen::Quaterniond::Identity(), Vec3(0.25, 0.0, -0.04));
};

/// The rig: fisheye lenses and the fixed poses of the cameras and the board in
/// the rig frame.
struct HeadRig {
  std::vector<CameraCalibration> fisheyes;  ///< "fisheye_left", "fisheye_right"; cam_from_world unset
  std::vector<Rigid3> rig_from_fisheye;     ///< same order as fisheyes
  Rigid3 rig_from_board;
  Rigid3 head_from_rig;
};

/// Geometry: the fisheye poses are tracker::default_rig_from_camera (optical
/// axes down, tilted back towards the body, image up = backwards). The board
/// is mounted above and behind the head, centred at head (-0.12, 0, 0.22) m,
/// facing up and backwards (its front normal 45° above the backward
/// direction), columns along the wearer's right (rig -y), rows running down
/// the slope. The rig sits on the head at options.head_from_rig.
/// The left and right lenses are fitted with slightly different centres,
/// circle sizes and affine terms (two real lenses are never identical).
HeadRig make_head_rig(const HeadRigOptions& options, uint64_t seed);

}  // namespace egocap::synth
