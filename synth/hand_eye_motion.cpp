#include "synth/hand_eye_motion.h"

#include <algorithm>
#include <cmath>

namespace egocap::synth {

Rigid3 hand_eye_world_from_calibration_board(const capture::Board& calibration_board) {
  Mat3 rb;  // board x along world y, board y along world x, board z down (front faces up)
  rb.col(0) = Vec3(0, 1, 0);
  rb.col(1) = Vec3(1, 0, 0);
  rb.col(2) = Vec3(0, 0, -1);
  const Vec3 board_centre_w(0.65, 0.0, kHandEyeBoardHeightM);
  return Rigid3(rb, board_centre_w - rb * calibration_board.centre_m());
}

double hand_eye_arm_raise(double t) {
  // Up over 0.35 s from t = 0.4 s, held, down over 0.35 s to t = 1.6 s.
  const double ramp = 0.35, t0 = 0.4, t1 = 1.6;
  const auto smooth = [](double x) { return x <= 0 ? 0.0 : x >= 1 ? 1.0 : x * x * (3 - 2 * x); };
  return std::min(smooth((t - t0) / ramp), smooth((t1 - t) / ramp));
}

MotionSample hand_eye_motion(const tracker::BodyModel& body, double t) {
  MotionSample s;
  tracker::Pose p{};
  const double yaw = 0.55 * std::sin(2.0 * kPi * t / 1.6);
  const double pitch = 0.025 + 0.26 * std::sin(2.0 * kPi * t / 1.15 + 0.6);
  const double roll = 0.30 * std::sin(2.0 * kPi * t / 0.9 + 1.1);
  p[tracker::pose_index("neck_flex")] = pitch - 0.05;
  p[tracker::pose_index("neck_twist")] = -0.6 * yaw;
  p[tracker::pose_index("neck_lateral")] = -roll;
  // Right arm: up over the head and behind it (as synth's "gesture" motion).
  const double g = hand_eye_arm_raise(t);
  p[tracker::pose_index("right_shoulder_flex")] = 3.05 * g;
  p[tracker::pose_index("right_elbow_flex")] = 0.2 + 1.2 * g;
  p[tracker::pose_index("right_shoulder_abduct")] = 0.15 - 0.15 * g;
  p[tracker::pose_index("right_shoulder_twist")] = 0.3 * g;
  p[tracker::pose_index("left_shoulder_abduct")] = 0.15;
  p[tracker::pose_index("left_elbow_flex")] = 0.2;
  p = tracker::clamp_to_limits(p);
  const Eigen::Quaterniond q(Eigen::AngleAxisd(yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3::UnitY()) *
                             Eigen::AngleAxisd(roll, Vec3::UnitX()));
  s.pose = p;
  s.world_from_head = Rigid3(q, Vec3(-0.05, 0, floor_contact_head_height(body, q, p)));
  return s;
}

}  // namespace egocap::synth
