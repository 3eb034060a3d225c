#include "tracker/inverse_kinematics.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>
#include <fmt/format.h>

#include "core/camera_io.h"
#include "core/error.h"

namespace egocap::tracker {
namespace {

constexpr int kParams = 6 + kNumPoseParams;  // head rotation (3), head translation (3), θ

bool finite_label(const std::array<Vec3, kNumLabels>& p, Label l) { return p[static_cast<std::size_t>(l)].allFinite(); }

/// Label points in the head frame and d(point)/d(θ) columns, head frame.
void labels_and_jacobian(const BodyModel& body, const Pose& pose, std::array<Vec3, kNumLabels>& labels,
                         std::array<std::array<Vec3, kNumPoseParams>, kNumLabels>& d_theta) {
  std::array<Vec3, kNumPoseParams> axes;
  const auto frames = body.joint_poses(Rigid3::identity(), pose, &axes);
  const auto& dofs = pose_dofs();
  for (int l = 0; l < kNumLabels; ++l) {
    const int j = kLabelJoint[static_cast<std::size_t>(l)];
    const Vec3 p = frames[static_cast<std::size_t>(j)] * body.label_offset(static_cast<Label>(l));
    labels[static_cast<std::size_t>(l)] = p;
    for (int k = 0; k < kNumPoseParams; ++k) {
      // θ_k moves the label iff joint(k) is j or an ancestor of j.
      const int jk = static_cast<int>(dofs[static_cast<std::size_t>(k)].joint);
      bool below = false;
      for (int a = j; a >= 0; a = kJointParent[static_cast<std::size_t>(a)])
        if (a == jk) {
          below = true;
          break;
        }
      d_theta[static_cast<std::size_t>(l)][static_cast<std::size_t>(k)] =
          below ? Vec3(axes[static_cast<std::size_t>(k)].cross(p - frames[static_cast<std::size_t>(jk)].translation))
                : Vec3::Zero();
    }
  }
}

double cost_of(const BodyModel& body, const Rigid3& t, const Pose& pose, const std::array<Vec3, kNumLabels>& x,
               double prior, int* used) {
  const PosedBody posed = body.forward(t, pose);
  double c = 0.0;
  int n = 0;
  for (int l = 0; l < kNumLabels; ++l) {
    if (!x[static_cast<std::size_t>(l)].allFinite()) continue;
    c += (posed.labels_in_world[static_cast<std::size_t>(l)] - x[static_cast<std::size_t>(l)]).squaredNorm();
    ++n;
  }
  for (double v : pose.theta_rad) c += prior * v * v;
  if (used) *used = n;
  return c;
}

}  // namespace

void LabelFitOptions::validate(const std::string& where) const {
  if (iterations < 1 || iterations > 100000)
    throw_input_error(where, "iterations must be in [1, 100000], got {}", iterations);
  if (!(prior_weight >= 0.0) || !std::isfinite(prior_weight))
    throw_input_error(where, "prior_weight must be finite and >= 0, got {}", prior_weight);
}

std::string LabelFitResult::brief() const { return fmt::format("RMS {:.4f} m over {} labels", rms_m, labels_used); }

nlohmann::json LabelFitResult::to_json() const {
  return {{"frame_from_head", rigid_to_json(frame_from_head)},
          {"theta_rad", pose.theta_rad},
          {"rms_m", rms_m},
          {"labels_used", labels_used}};
}

LabelFitResult fit_pose_to_labels(const BodyModel& body, const std::array<Vec3, kNumLabels>& x,
                                  const std::optional<LabelFitResult>& start, const LabelFitOptions& options) {
  options.validate();
  int finite = 0;
  for (const Vec3& p : x) finite += p.allFinite() ? 1 : 0;
  if (finite < 6 || !finite_label(x, Label::kHead) || !finite_label(x, Label::kNeck))
    throw InputError(fmt::format("label fit: needs the head, the neck and at least 6 labels, got {} finite", finite));
  if (options.fix_head && !start) throw InputError("label fit: fix_head needs a start with the head frame");
  LabelFitResult fit;
  if (start) {
    fit = *start;
  } else {
    // Upright guess: z from the neck up to the head, x (forward) from the
    // shoulder line (left − right is the body's +y).
    const Vec3 head = x[static_cast<std::size_t>(Label::kHead)];
    Vec3 up = (head - x[static_cast<std::size_t>(Label::kNeck)]).normalized();
    Vec3 left = Vec3::UnitY();
    if (finite_label(x, Label::kLeftShoulder) && finite_label(x, Label::kRightShoulder))
      left = x[static_cast<std::size_t>(Label::kLeftShoulder)] - x[static_cast<std::size_t>(Label::kRightShoulder)];
    left = (left - left.dot(up) * up);
    if (left.norm() < 1e-9) left = up.unitOrthogonal();
    left.normalize();
    Mat3 r;
    r.col(0) = left.cross(up);
    r.col(1) = left;
    r.col(2) = up;
    fit.frame_from_head = Rigid3(r, head);
    fit.pose = Pose{};
  }
  double lambda = 1e-3;
  double cost = cost_of(body, fit.frame_from_head, fit.pose, x, options.prior_weight, &fit.labels_used);
  std::array<Vec3, kNumLabels> q;
  std::array<std::array<Vec3, kNumPoseParams>, kNumLabels> dq;
  for (int it = 0; it < options.iterations; ++it) {
    labels_and_jacobian(body, fit.pose, q, dq);
    const Mat3 r = fit.frame_from_head.rotation_matrix();
    Eigen::Matrix<double, kParams, kParams> jtj = Eigen::Matrix<double, kParams, kParams>::Zero();
    Eigen::Matrix<double, kParams, 1> jtr = Eigen::Matrix<double, kParams, 1>::Zero();
    for (int l = 0; l < kNumLabels; ++l) {
      if (!x[static_cast<std::size_t>(l)].allFinite()) continue;
      const Vec3 p = fit.frame_from_head * q[static_cast<std::size_t>(l)];
      const Vec3 res = p - x[static_cast<std::size_t>(l)];
      Eigen::Matrix<double, 3, kParams> j;
      const Vec3 rq = p - fit.frame_from_head.translation;
      j.block<3, 3>(0, 0) << 0, rq.z(), -rq.y(), -rq.z(), 0, rq.x(), rq.y(), -rq.x(), 0;  // −[rq]×
      j.block<3, 3>(0, 3) = Mat3::Identity();
      for (int k = 0; k < kNumPoseParams; ++k) j.col(6 + k) = r * dq[static_cast<std::size_t>(l)][static_cast<std::size_t>(k)];
      jtj += j.transpose() * j;
      jtr += j.transpose() * res;
    }
    for (int k = 0; k < kNumPoseParams; ++k) {
      jtj(6 + k, 6 + k) += options.prior_weight;
      jtr(6 + k) += options.prior_weight * fit.pose[k];
    }
    if (options.fix_head) {
      jtj.topRows<6>().setZero();
      jtj.leftCols<6>().setZero();
      jtj.topLeftCorner<6, 6>().setIdentity();
      jtr.head<6>().setZero();
    }
    bool improved = false;
    for (int tries = 0; tries < 8 && !improved; ++tries) {
      Eigen::Matrix<double, kParams, kParams> a = jtj;
      for (int i = 0; i < kParams; ++i) a(i, i) += lambda * (1.0 + jtj(i, i));
      const Eigen::Matrix<double, kParams, 1> delta = -a.ldlt().solve(jtr);
      if (!delta.allFinite()) break;
      const Vec3 w = delta.head<3>();
      Rigid3 t = fit.frame_from_head;
      const double angle = w.norm();
      const Eigen::Quaterniond dr = angle > 0 ? Eigen::Quaterniond(Eigen::AngleAxisd(angle, w / angle))
                                              : Eigen::Quaterniond::Identity();
      t = Rigid3(dr * t.rotation, t.translation + delta.segment<3>(3));
      Pose p = fit.pose;
      for (int k = 0; k < kNumPoseParams; ++k) p[k] += delta(6 + k);
      p = clamp_to_limits(p);
      int used = 0;
      const double c = cost_of(body, t, p, x, options.prior_weight, &used);
      if (c < cost) {
        fit.frame_from_head = t;
        fit.pose = p;
        fit.labels_used = used;
        improved = cost - c > 1e-14;
        cost = c;
        lambda = std::max(1e-7, lambda * 0.3);
        if (!improved) break;
      } else {
        lambda *= 10.0;
      }
    }
    if (!improved) break;
  }
  const PosedBody posed = body.forward(fit.frame_from_head, fit.pose);
  double sum = 0.0;
  int n = 0;
  for (int l = 0; l < kNumLabels; ++l)
    if (x[static_cast<std::size_t>(l)].allFinite()) {
      sum += (posed.labels_in_world[static_cast<std::size_t>(l)] - x[static_cast<std::size_t>(l)]).squaredNorm();
      ++n;
    }
  fit.rms_m = std::sqrt(sum / n);
  fit.labels_used = n;
  return fit;
}

BodyShape shape_from_labels(const std::vector<std::array<Vec3, kNumLabels>>& frames) {
  const auto median_distance = [&](Label a, Label b) {
    std::vector<double> d;
    for (const auto& f : frames)
      if (finite_label(f, a) && finite_label(f, b))
        d.push_back((f[static_cast<std::size_t>(a)] - f[static_cast<std::size_t>(b)]).norm());
    if (d.empty()) return std::nan("");
    std::nth_element(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2), d.end());
    return d[d.size() / 2];
  };
  const BodyModel reference;  // default shape, all scales 1
  const auto rest = reference.forward(Rigid3::identity(), Pose{}).labels_in_world;
  const auto rest_distance = [&](Label a, Label b) {
    return (rest[static_cast<std::size_t>(a)] - rest[static_cast<std::size_t>(b)]).norm();
  };
  using L = Label;
  // The height: neck to the hips' midpoint plus the legs, against the model's.
  std::vector<double> ratios;
  for (const auto& [a, b] : std::vector<std::pair<L, L>>{{L::kNeck, L::kRightHip}, {L::kNeck, L::kLeftHip},
                                                          {L::kRightHip, L::kRightKnee}, {L::kLeftHip, L::kLeftKnee},
                                                          {L::kRightKnee, L::kRightAnkle}, {L::kLeftKnee, L::kLeftAnkle}}) {
    const double m = median_distance(a, b);
    if (std::isfinite(m)) ratios.push_back(m / rest_distance(a, b));
  }
  if (ratios.empty())
    throw InputError("body shape: no frame has the neck, hips, knees or ankles to measure the subject by");
  std::sort(ratios.begin(), ratios.end());
  const double s = ratios[ratios.size() / 2];
  BodyShape shape;
  shape.height_m = reference.shape().height_m * s;
  const auto set_scale = [&](Joint j, L a, L b) {
    const double m = median_distance(a, b);
    if (std::isfinite(m)) shape.bone_scale[static_cast<std::size_t>(j)] = std::clamp(m / (s * rest_distance(a, b)), 0.5, 2.0);
  };
  set_scale(Joint::kNeck, L::kHead, L::kNeck);
  set_scale(Joint::kRightElbow, L::kRightShoulder, L::kRightElbow);
  set_scale(Joint::kLeftElbow, L::kLeftShoulder, L::kLeftElbow);
  set_scale(Joint::kRightWrist, L::kRightElbow, L::kRightWrist);
  set_scale(Joint::kLeftWrist, L::kLeftElbow, L::kLeftWrist);
  set_scale(Joint::kRightKnee, L::kRightHip, L::kRightKnee);
  set_scale(Joint::kLeftKnee, L::kLeftHip, L::kLeftKnee);
  set_scale(Joint::kRightAnkle, L::kRightKnee, L::kRightAnkle);
  set_scale(Joint::kLeftAnkle, L::kLeftKnee, L::kLeftAnkle);
  // Shoulder and hip widths scale both sides' offsets from the torso.
  const auto set_pair = [&](Joint right, Joint left, L a, L b) {
    const double m = median_distance(a, b);
    if (!std::isfinite(m)) return;
    const double k = std::clamp(m / (s * rest_distance(a, b)), 0.5, 2.0);
    shape.bone_scale[static_cast<std::size_t>(right)] = k;
    shape.bone_scale[static_cast<std::size_t>(left)] = k;
  };
  set_pair(Joint::kRightShoulder, Joint::kLeftShoulder, L::kRightShoulder, L::kLeftShoulder);
  set_pair(Joint::kRightHip, Joint::kLeftHip, L::kRightHip, L::kLeftHip);
  return shape;
}

}  // namespace egocap::tracker
