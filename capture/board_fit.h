#pragma once
// What capture's board-based solvers (calibrate rig, calibrate studio) share:
// rigid transforms as Ceres parameter blocks, applying them in residuals, and
// a view's reprojection RMS. Frames: a_from_b maps points of b into a (the
// README's conventions); pixels OpenCV's.

#include <vector>

#include <ceres/rotation.h>

#include "capture/board.h"
#include "capture/detect.h"
#include "core/camera.h"
#include "core/geometry.h"

namespace egocap::capture {

/// A rigid transform a_from_b as a parameter block: rotation vector (3, radians) + translation (3, metres).
struct Pose6 {
  double aa[3] = {0, 0, 0};
  double t[3] = {0, 0, 0};
  static Pose6 from(const Rigid3& r) {
    Pose6 p;
    const Vec3 a = r.rotation_vector();
    for (int i = 0; i < 3; ++i) p.aa[i] = a[i], p.t[i] = r.translation[i];
    return p;
  }
  Rigid3 rigid() const { return Rigid3::from_rotation_vector(Vec3(aa[0], aa[1], aa[2]), Vec3(t[0], t[1], t[2])); }
};

/// y = R(aa) x + t, on any scalar (ceres::Jet in residuals).
template <typename T>
void apply(const T* aa, const T* t, const T* x, T* y) {
  ceres::AngleAxisRotatePoint(aa, x, y);
  for (int i = 0; i < 3; ++i) y[i] += t[i];
}
/// x = R(aa)^T (y - t): the inverse of apply.
template <typename T>
void apply_inverse(const T* aa, const T* t, const T* y, T* x) {
  const T minus[3] = {-aa[0], -aa[1], -aa[2]};
  const T d[3] = {y[0] - t[0], y[1] - t[1], y[2] - t[2]};
  ceres::AngleAxisRotatePoint(minus, d, x);
}

/// RMS pixel distance of a view's corners from the board's corners projected
/// through `cam` at `cam_from_board`; a corner that does not project counts
/// 1000 px. 0 for no corners.
double reprojection_rms(const CameraModel& cam, const Board& board, const std::vector<CornerObservation>& obs,
                        const Rigid3& cam_from_board);

}  // namespace egocap::capture
