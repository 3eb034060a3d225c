#include "synth/studio.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "core/error.h"
#include "synth/lens.h"
#include "core/random.h"
#include "tracker/body_model.h"

namespace egocap::synth {
namespace {

/// Rotation whose columns are the given axes of frame b expressed in frame a (a_from_b).
Mat3 frame_from_axes(const Vec3& x, const Vec3& y, const Vec3& z) {
  Mat3 r;
  r.col(0) = x.normalized();
  r.col(1) = y.normalized();
  r.col(2) = z.normalized();
  return r;
}

}  // namespace

std::vector<CameraCalibration> make_static_cameras(const StaticCameraOptions& o, uint64_t seed) {
  if (o.count < 1 || o.count > 64)
    throw InputError(fmt::format("static cameras: count must be 1..64, got {}", o.count));
  if (o.width < 16 || o.height < 16)
    throw InputError(fmt::format("static cameras: image {}x{} is too small", o.width, o.height));
  Random rng = stream(seed, "static-cameras");
  const double scale = o.width / 1280.0;
  std::vector<CameraCalibration> cams;
  for (int i = 0; i < o.count; ++i) {
    PinholeCamera pin;
    pin.width = o.width;
    pin.height = o.height;
    const double f = rng.uniform(o.focal_min_px, o.focal_max_px) * scale;
    pin.fx = f;
    pin.fy = f * (1.0 + rng.uniform(-0.002, 0.002));
    pin.cx = (o.width - 1) / 2.0 + rng.uniform(-0.02, 0.02) * o.width;
    pin.cy = (o.height - 1) / 2.0 + rng.uniform(-0.02, 0.02) * o.height;
    pin.distortion[0] = rng.uniform(-0.1, 0.1);
    pin.distortion[1] = rng.uniform(-0.05, 0.05);
    pin.distortion[2] = rng.uniform(-5e-4, 5e-4);
    pin.distortion[3] = rng.uniform(-5e-4, 5e-4);

    const double azimuth = 2.0 * kPi * i / o.count + deg_to_rad(rng.uniform(-6.0, 6.0));
    const double radius = rng.uniform(o.ring_radius_min_m, o.ring_radius_max_m);
    const double h = rng.uniform(o.height_min_m, o.height_max_m);
    const Vec3 eye(radius * std::cos(azimuth), radius * std::sin(azimuth), h);
    CameraCalibration cal;
    cal.name = fmt::format("cam{:02d}", i);
    cal.model = pin;
    cal.cam_from_world = look_at(eye, o.look_at_world_m, Vec3::UnitZ());
    cams.push_back(std::move(cal));
  }
  return cams;
}

HeadRig make_head_rig(const HeadRigOptions& o, uint64_t seed) {
  if (o.baseline_m <= 0.05 || o.baseline_m > 1.0)
    throw InputError(fmt::format("head rig: baseline must be in (0.05, 1] m, got {}", o.baseline_m));
  Random rng = stream(seed, "head-rig");
  HeadRig rig;
  const double scale = std::min(o.width / 1280.0, o.height / 1024.0);
  for (int side = 0; side < 2; ++side) {
    FisheyeLensOptions lens;
    lens.width = o.width;
    lens.height = o.height;
    lens.circle_diameter_px = 1000.0 * scale * (1.0 + rng.uniform(-0.01, 0.01));
    lens.centre_offset_px = Vec2(rng.uniform(-6.0, 6.0), rng.uniform(-6.0, 6.0)) * scale;
    lens.c = 1.0 + rng.uniform(-6e-4, 6e-4);
    lens.d = rng.uniform(-4e-4, 4e-4);
    lens.e = rng.uniform(-4e-4, 4e-4);
    CameraCalibration cal;
    cal.name = side == 0 ? "fisheye_left" : "fisheye_right";
    cal.model = make_fisheye_lens(lens);
    rig.fisheyes.push_back(cal);

    rig.rig_from_fisheye.push_back(tracker::default_rig_from_camera(side == 0, o.baseline_m, 0.2));
  }
  // Board: front normal n = up-and-back (rig -x, +z) at 45°; board z = -n.
  const Vec3 z_board = Vec3(1, 0, -1).normalized();
  const Vec3 x_board(0, -1, 0);
  const Vec3 y_board = z_board.cross(x_board);
  const Mat3 r = frame_from_axes(x_board, y_board, z_board);
  const Vec2 centre_b = 0.5 * (o.board_min_m + o.board_max_m);
  rig.head_from_rig = o.head_from_rig;
  // The board's centre sits 0.12 m behind and 0.22 m above the head centre,
  // wherever the camera boom is mounted.
  const Vec3 mount = rig.head_from_rig.inverse() * Vec3(-0.12, 0, 0.22);
  rig.rig_from_board = Rigid3(r, mount - r * Vec3(centre_b.x(), centre_b.y(), 0));
  return rig;
}

}  // namespace egocap::synth
