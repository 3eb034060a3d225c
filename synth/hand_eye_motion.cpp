#include "synth/hand_eye_motion.h"

#include <cmath>

namespace egocap::synth {

Rigid3 hand_eye_world_from_calibration_board(const Board& calibration_board) {
  Mat3 rb;
  rb.col(0) = Vec3(0, 1, 0);
  rb.col(1) = Vec3(1, 0, 0);
  rb.col(2) = Vec3(0, 0, -1);
  const Vec3 board_centre_w(0.62, 0.0, 0.002);
  return Rigid3(rb, board_centre_w - rb * calibration_board.centre_m());
}

MotionSample hand_eye_motion(const tracker::BodyModel& body, double t) {
  MotionSample s;
  tracker::Pose p{};
  const double yaw = 0.5 * std::sin(2.0 * kPi * t / 6.0);
  const double pitch = 0.55 + 0.3 * std::sin(2.0 * kPi * t / 4.3);
  const double roll = 0.15 * std::sin(2.0 * kPi * t / 5.1);
  p[tracker::pose_index("neck_flex")] = pitch - 0.05;
  p[tracker::pose_index("neck_twist")] = -0.6 * yaw;
  p[tracker::pose_index("neck_lateral")] = -roll;
  p[tracker::pose_index("right_shoulder_abduct")] = 0.15;
  p[tracker::pose_index("left_shoulder_abduct")] = 0.15;
  p = tracker::clamp_to_limits(p);
  const Eigen::Quaterniond q(Eigen::AngleAxisd(yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3::UnitY()) *
                             Eigen::AngleAxisd(roll, Vec3::UnitX()));
  s.pose = p;
  s.world_from_head = Rigid3(q, Vec3(-0.05, 0, floor_contact_head_height(body, q, p)));
  return s;
}

}  // namespace egocap::synth
