#pragma once
// Rigid transforms and small geometry helpers.
//
// Naming: a transform `a_from_b` maps points expressed in frame b into frame a:
//   x_in_a = a_from_b * x_in_b.  Composition reads right to left:
//   world_from_rig = world_from_board * board_from_rig.
// Units: metres and radians.

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace egocap {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Mat4 = Eigen::Matrix4d;

/// A rigid transform (rotation then translation): x_a = R * x_b + t.
/// The quaternion is kept normalised by every operation here.
struct Rigid3 {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Vec3 translation = Vec3::Zero();

  Rigid3() = default;
  Rigid3(const Eigen::Quaterniond& q, const Vec3& t) : rotation(q.normalized()), translation(t) {}
  Rigid3(const Mat3& R, const Vec3& t) : rotation(Eigen::Quaterniond(R).normalized()), translation(t) {}

  static Rigid3 identity() { return {}; }
  /// From an axis-angle vector (radians, Rodrigues as in cv::Rodrigues) and a translation.
  static Rigid3 from_rotation_vector(const Vec3& rvec, const Vec3& t);
  /// From a 4x4 homogeneous matrix (the last row is ignored).
  static Rigid3 from_matrix(const Mat4& m);

  Mat3 rotation_matrix() const { return rotation.toRotationMatrix(); }
  Vec3 rotation_vector() const;
  Mat4 matrix() const;
  Rigid3 inverse() const;

  Vec3 operator*(const Vec3& x_in_b) const { return rotation * x_in_b + translation; }
  Rigid3 operator*(const Rigid3& b_from_c) const {
    return Rigid3(rotation * b_from_c.rotation, rotation * b_from_c.translation + translation);
  }
};

/// Angle of the relative rotation between two transforms, radians in [0, pi].
double rotation_distance_rad(const Rigid3& a, const Rigid3& b);
/// Distance between the translations, metres.
double translation_distance_m(const Rigid3& a, const Rigid3& b);

/// Interpolates between two transforms: slerp on rotation, linear on translation.
/// s = 0 gives a, s = 1 gives b.
Rigid3 interpolate(const Rigid3& a, const Rigid3& b, double s);

/// A camera pose that looks from `eye` at `target` (world frame), OpenCV axes:
/// z forward, x right, y down, with `up_in_world` pointing up in the image.
/// Returns cam_from_world.
Rigid3 look_at(const Vec3& eye, const Vec3& target, const Vec3& up_in_world);

constexpr double kPi = 3.14159265358979323846;
constexpr double deg_to_rad(double deg) { return deg * kPi / 180.0; }
constexpr double rad_to_deg(double rad) { return rad * 180.0 / kPi; }

}  // namespace egocap
