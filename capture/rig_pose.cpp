#include "capture/rig_pose.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <ceres/ceres.h>
#include <fmt/format.h>
#include <ceres/rotation.h>
#include <opencv2/calib3d.hpp>

#include "core/camera_io.h"
#include "core/error.h"

namespace egocap::capture {

void RigPoseOptions::validate(const std::string& where) const {
  if (!(huber_px > 0)) throw_input_error(where, "huber_px: expected > 0, got {}", huber_px);
  if (!(outlier_view_rms_px > 0)) throw_input_error(where, "outlier_view_rms_px: expected > 0, got {}", outlier_view_rms_px);
  if (min_corners_per_view < 4)
    throw_input_error(where, "min_corners_per_view: expected >= 4 (planar PnP), got {}", min_corners_per_view);
  if (max_iterations < 1) throw_input_error(where, "max_iterations: expected >= 1, got {}", max_iterations);
  if (num_threads < 1) throw_input_error(where, "num_threads: expected >= 1, got {}", num_threads);
  if (max_gap_frames < 0) throw_input_error(where, "max_gap_frames: expected >= 0, got {}", max_gap_frames);
}

nlohmann::json FramePose::to_json() const {
  nlohmann::json j = {{"frame", frame},
                      {"status", storage::to_string(status)},
                      {"num_views", num_views},
                      {"num_corners", num_corners},
                      {"rms_px", rms_px},
                      {"sigma_rotation_rad", sigma_rotation_rad},
                      {"sigma_translation_m", sigma_translation_m},
                      {"views_used", views_used},
                      {"views_rejected", views_rejected}};
  if (status != storage::RigPoseStatus::kMissing) {
    j["world_from_board"] = rigid_to_json(world_from_board);
    j["world_from_rig"] = rigid_to_json(world_from_rig);
  }
  return j;
}

std::string FramePose::brief() const {
  return fmt::format("frame {}: {}, {} views, {} corners, rms_px {:.3f}", frame, storage::to_string(status), num_views,
                     num_corners, rms_px);
}

StaticView load_static_view(const std::string& name, const std::filesystem::path& file) {
  CameraCalibration cal = load_camera_file(file);
  const auto* pin = std::get_if<PinholeCamera>(&cal.model);
  if (!pin) throw_input_error(file.string(), "camera '{}': studio cameras must use the pinhole model", name);
  if (!cal.cam_from_world)
    throw_input_error(file.string(), "camera '{}': no extrinsics (expected rvec/tvec or R/T, cam_from_world)", name);
  return StaticView{name, *pin, *cal.cam_from_world};
}

namespace {

cv::Mat camera_matrix(const PinholeCamera& c) {
  return (cv::Mat_<double>(3, 3) << c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1);
}
cv::Mat dist_coeffs(const PinholeCamera& c) {
  cv::Mat d(1, 8, CV_64F);
  for (int i = 0; i < 8; ++i) d.at<double>(i) = c.distortion[static_cast<size_t>(i)];
  return d;
}

// Squared reprojection errors of one view's corners under a pose (inf where not projectable).
std::vector<double> view_errors2(const Board& board, const StaticView& v, const std::vector<CornerObservation>& obs,
                                 const Rigid3& world_from_board) {
  std::vector<double> e;
  const Rigid3 cam_from_board = v.cam_from_world * world_from_board;
  for (const auto& o : obs) {
    const auto p = board.corner_point(o.corner_id);
    if (!p) continue;
    const auto uv = v.camera.project(cam_from_board * *p);
    e.push_back(uv ? (*uv - o.uv_px).squaredNorm() : 1e12);
  }
  return e;
}

}  // namespace

FramePose solve_board_pose(const Board& board, const std::vector<StaticView>& views,
                           const std::vector<ViewObservations>& observations, const Rigid3& board_from_rig,
                           const RigPoseOptions& options, const Rigid3* near) {
  options.validate();
  require_unambiguous_origin(board, "rig board", "rig pose (several views of one board frame)");
  FramePose out;
  // Keep views with enough known corners.
  std::vector<const ViewObservations*> active;
  for (const auto& o : observations) {
    if (o.view < 0 || o.view >= static_cast<int>(views.size())) continue;
    int known = 0;
    for (const auto& c : o.corners) known += board.corner_point(c.corner_id) ? 1 : 0;
    if (known >= options.min_corners_per_view) active.push_back(&o);
  }
  if (active.empty()) return out;

  // 1. Candidates from per-view planar PnP.
  std::vector<Rigid3> candidates;
  for (const auto* o : active) {
    const StaticView& v = views[static_cast<size_t>(o->view)];
    std::vector<cv::Point3d> obj;
    std::vector<cv::Point2d> img;
    for (const auto& c : o->corners)
      if (const auto p = board.corner_point(c.corner_id)) {
        obj.emplace_back(p->x(), p->y(), p->z());
        img.emplace_back(c.uv_px.x(), c.uv_px.y());
      }
    std::vector<cv::Mat> rvecs, tvecs;
    try {
      cv::solvePnPGeneric(obj, img, camera_matrix(v.camera), dist_coeffs(v.camera), rvecs, tvecs, false,
                          cv::SOLVEPNP_IPPE);
    } catch (const cv::Exception&) {
      continue;  // degenerate corner set (e.g. collinear): this view gives no candidate
    }
    for (size_t k = 0; k < rvecs.size(); ++k) {
      const Rigid3 cam_from_board = Rigid3::from_rotation_vector(
          Vec3(rvecs[k].at<double>(0), rvecs[k].at<double>(1), rvecs[k].at<double>(2)),
          Vec3(tvecs[k].at<double>(0), tvecs[k].at<double>(1), tvecs[k].at<double>(2)));
      candidates.push_back(v.cam_from_world.inverse() * cam_from_board);
    }
  }
  if (candidates.empty()) {
    for (const auto* o : active) out.views_rejected.push_back(views[static_cast<size_t>(o->view)].name);
    return out;
  }
  const double trunc2 = std::pow(std::max(options.outlier_view_rms_px * 3, 10.0), 2);
  Rigid3 best;
  double best_cost = std::numeric_limits<double>::infinity();
  for (const auto& cand : candidates) {
    double cost = 0;
    if (near) {
      cost = board_pose_distance(board, cand, *near);
    } else {
      for (const auto* o : active)
        for (double e2 : view_errors2(board, views[static_cast<size_t>(o->view)], o->corners, cand))
          cost += std::min(e2, trunc2);
    }
    if (cost < best_cost) best_cost = cost, best = cand;
  }

  // 2./3. Refine, reject the worst view while it is an outlier.
  const Vec3 centre = board.centre_m();
  std::vector<bool> used(active.size(), true);
  Rigid3 pose = best;
  ceres::Problem::Options popts;
  for (int round = 0; round <= static_cast<int>(active.size()); ++round) {
    Vec3 aa = pose.rotation_vector();
    Vec3 c_w = pose * centre;
    ceres::Problem problem(popts);
    int n_res = 0;
    for (size_t a = 0; a < active.size(); ++a) {
      if (!used[a]) continue;
      const StaticView& v = views[static_cast<size_t>(active[a]->view)];
      for (const auto& o : active[a]->corners) {
        const auto p = board.corner_point(o.corner_id);
        if (!p) continue;
        auto* cost = new ceres::AutoDiffCostFunction<StaticBoardCornerResidual, 2, 3, 3>(
            new StaticBoardCornerResidual{&v.camera, v.cam_from_world.rotation_matrix(), v.cam_from_world.translation,
                               *p - centre, o.uv_px});
        problem.AddResidualBlock(cost, new ceres::HuberLoss(options.huber_px), aa.data(), c_w.data());
        ++n_res;
      }
    }
    if (n_res == 0) break;
    ceres::Solver::Options sopts;
    sopts.linear_solver_type = ceres::DENSE_QR;
    sopts.max_num_iterations = options.max_iterations;
    sopts.num_threads = options.num_threads;
    sopts.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(sopts, &problem, &summary);
    const Rigid3 rot_only = Rigid3::from_rotation_vector(aa, Vec3::Zero());
    pose = Rigid3(rot_only.rotation, c_w - rot_only.rotation * centre);

    // Per-view RMS.
    double worst = -1;
    int worst_idx = -1, n_used = 0;
    double sum2 = 0;
    int n_corners = 0;
    for (size_t a = 0; a < active.size(); ++a) {
      if (!used[a]) continue;
      ++n_used;
      const auto e2 = view_errors2(board, views[static_cast<size_t>(active[a]->view)], active[a]->corners, pose);
      double s = 0;
      for (double x : e2) s += x;
      const double rms = std::sqrt(s / std::max<size_t>(1, e2.size()));
      sum2 += s;
      n_corners += static_cast<int>(e2.size());
      if (rms > worst) worst = rms, worst_idx = static_cast<int>(a);
    }
    if (worst > options.outlier_view_rms_px && n_used > 1) {
      used[static_cast<size_t>(worst_idx)] = false;
      continue;  // re-solve without it
    }
    if (worst > options.outlier_view_rms_px) {  // the only view left is bad
      for (size_t a = 0; a < active.size(); ++a) out.views_rejected.push_back(views[static_cast<size_t>(active[a]->view)].name);
      return out;
    }
    out.world_from_board = pose;
    out.world_from_rig = pose * board_from_rig;
    out.num_views = n_used;
    out.num_corners = n_corners;
    out.rms_px = std::sqrt(sum2 / std::max(1, n_corners));
    out.status = n_used >= 2 ? storage::RigPoseStatus::kOk : storage::RigPoseStatus::kSingleView;
    for (size_t a = 0; a < active.size(); ++a)
      (used[a] ? out.views_used : out.views_rejected).push_back(views[static_cast<size_t>(active[a]->view)].name);
    // 4. Covariance.
    if (options.compute_covariance && 2 * n_corners > 6) {
      ceres::Covariance::Options copts;
      copts.algorithm_type = ceres::DENSE_SVD;
      copts.null_space_rank = -1;
      ceres::Covariance cov(copts);
      std::vector<std::pair<const double*, const double*>> blocks = {
          {aa.data(), aa.data()}, {c_w.data(), c_w.data()}, {aa.data(), c_w.data()}};
      if (cov.Compute(blocks, &problem)) {
        Eigen::Matrix3d crr, ctt;
        cov.GetCovarianceBlock(aa.data(), aa.data(), crr.data());
        cov.GetCovarianceBlock(c_w.data(), c_w.data(), ctt.data());
        const double s2 = sum2 / (2.0 * n_corners - 6.0);
        out.sigma_rotation_rad = std::sqrt(std::max(0.0, crr.trace() * s2));
        out.sigma_translation_m = std::sqrt(std::max(0.0, ctt.trace() * s2));
        Eigen::Matrix<double, 3, 3, Eigen::RowMajor> crt;  // Ceres writes row-major
        cov.GetCovarianceBlock(aa.data(), c_w.data(), crt.data());
        out.covariance.block<3, 3>(0, 0) = crr * s2;
        out.covariance.block<3, 3>(3, 3) = ctt * s2;
        out.covariance.block<3, 3>(0, 3) = crt * s2;
        out.covariance.block<3, 3>(3, 0) = crt.transpose() * s2;
      }
    }
    return out;
  }
  return out;
}

double board_pose_distance(const Board& board, const Rigid3& a, const Rigid3& b) {
  const Vec3 centre = board.centre_m();
  const double metres = (a * centre - b * centre).norm();
  const double radians = a.rotation.angularDistance(b.rotation);
  return metres / 0.1 + radians / (20.0 * std::numbers::pi / 180.0);
}

void bridge_gaps(std::vector<FramePose>& frames, int max_gap_frames, const Rigid3& board_from_rig) {
  const auto solved = [](const FramePose& f) {
    return storage::is_solved(f.status);
  };
  int last = -1;
  for (int i = 0; i < static_cast<int>(frames.size()); ++i) {
    if (!solved(frames[static_cast<size_t>(i)])) continue;
    if (last >= 0 && i - last > 1) {
      const FramePose& a = frames[static_cast<size_t>(last)];
      const FramePose& b = frames[static_cast<size_t>(i)];
      const int gap_frames = b.frame - a.frame - 1;
      if (gap_frames <= max_gap_frames) {
        for (int k = last + 1; k < i; ++k) {
          FramePose& f = frames[static_cast<size_t>(k)];
          const double s = static_cast<double>(f.frame - a.frame) / (b.frame - a.frame);
          f.world_from_board = interpolate(a.world_from_board, b.world_from_board, s);
          f.world_from_rig = f.world_from_board * board_from_rig;
          f.status = storage::RigPoseStatus::kInterpolated;
          f.sigma_rotation_rad = std::max(a.sigma_rotation_rad, b.sigma_rotation_rad);
          f.sigma_translation_m = std::max(a.sigma_translation_m, b.sigma_translation_m);
        }
      }
    }
    last = i;
  }
}

}  // namespace egocap::capture
