#include "core/geometry.h"

#include <algorithm>
#include <cmath>

namespace egocap {

Rigid3 Rigid3::from_rotation_vector(const Vec3& rvec, const Vec3& t) {
  const double angle = rvec.norm();
  if (angle < 1e-15) return Rigid3(Eigen::Quaterniond::Identity(), t);
  return Rigid3(Eigen::Quaterniond(Eigen::AngleAxisd(angle, rvec / angle)), t);
}

Rigid3 Rigid3::from_matrix(const Mat4& m) {
  return Rigid3(Mat3(m.topLeftCorner<3, 3>()), Vec3(m.topRightCorner<3, 1>()));
}

Vec3 Rigid3::rotation_vector() const {
  const Eigen::AngleAxisd aa(rotation);
  return aa.axis() * aa.angle();
}

Mat4 Rigid3::matrix() const {
  Mat4 m = Mat4::Identity();
  m.topLeftCorner<3, 3>() = rotation_matrix();
  m.topRightCorner<3, 1>() = translation;
  return m;
}

Rigid3 Rigid3::inverse() const {
  const Eigen::Quaterniond inv = rotation.conjugate();
  return Rigid3(inv, -(inv * translation));
}

double rotation_distance_rad(const Rigid3& a, const Rigid3& b) {
  return a.rotation.angularDistance(b.rotation);
}

double translation_distance_m(const Rigid3& a, const Rigid3& b) {
  return (a.translation - b.translation).norm();
}

Rigid3 interpolate(const Rigid3& a, const Rigid3& b, double s) {
  return Rigid3(a.rotation.slerp(s, b.rotation), (1.0 - s) * a.translation + s * b.translation);
}

Rigid3 look_at(const Vec3& eye, const Vec3& target, const Vec3& up_in_world) {
  const Vec3 z = (target - eye).normalized();
  Vec3 x = z.cross(up_in_world);            // image right = forward x up
  if (x.norm() < 1e-9) x = z.unitOrthogonal();
  x.normalize();
  const Vec3 y = z.cross(x);                // image down
  Mat3 world_from_cam;
  world_from_cam.col(0) = x;
  world_from_cam.col(1) = y;
  world_from_cam.col(2) = z;
  return Rigid3(world_from_cam, eye).inverse();
}

}  // namespace egocap
