#pragma once
// The tracker's test scenes without GoogleTest, for the tests and the
// benchmarks alike: the green backdrop, two renderer views of the default
// body, a walking pose and folded arms (tests/tracker/scenes.h adds the
// gtest helpers).

#include <string>
#include <vector>

#include "testing/tracker_cameras.h"
#include "tracker/energy.h"
#include "tracker/render.h"

namespace egocap::tracker {

inline const Vec3 kGreen(0.15, 0.65, 0.20);

/// Two views of the default body at `truth` on a green background, rendered
/// with the renderer at 320×256 (the equidistant lens at a quarter scale).
inline std::vector<TrackerView> render_views(const BodyModel& body, const Pose& truth, double scale = 0.25) {
  std::vector<TrackerView> views;
  const PosedBody posed = body.forward(Rigid3::identity(), truth);
  for (bool left : {true, false}) {
    TrackerView v;
    v.camera = equidistant_fisheye(scale);
    v.head_from_camera = default_head_from_rig() * default_rig_from_camera(left);
    RenderOptions ro;
    ro.background_rgb = kGreen;
    v.image_bgr8 = render(posed, v.camera, v.head_from_camera.inverse(), ro).colour_bgr8;
    views.push_back(v);
  }
  return views;
}

inline Pose walking_pose() {
  Pose p;
  p[pose_index("neck_flex")] = 0.25;
  p[pose_index("right_shoulder_flex")] = 0.4;
  p[pose_index("left_shoulder_flex")] = -0.3;
  p[pose_index("right_elbow_flex")] = 0.6;
  p[pose_index("left_elbow_flex")] = 0.3;
  p[pose_index("right_hip_flex")] = 0.35;
  p[pose_index("left_hip_flex")] = -0.15;
  p[pose_index("right_knee_flex")] = 0.4;
  p[pose_index("left_knee_flex")] = 0.2;
  return p;
}

/// Arms folded in front of the chest: forearms overlap each other and the torso.
inline Pose folded_arms_pose() {
  Pose p;
  p[pose_index("neck_flex")] = 0.3;
  for (const char* side : {"right", "left"}) {
    const std::string s(side);
    p[pose_index(s + "_shoulder_flex")] = 0.5;
    p[pose_index(s + "_shoulder_abduct")] = -0.15;
    p[pose_index(s + "_elbow_flex")] = 1.9;
    p[pose_index(s + "_elbow_twist")] = 0.4;
  }
  p[pose_index("right_hip_flex")] = 0.6;
  p[pose_index("right_knee_flex")] = 0.9;
  return p;
}

}  // namespace egocap::tracker
