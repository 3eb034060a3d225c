#include "capture/calibrate_rig.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <Eigen/Eigenvalues>
#include <opencv2/calib3d.hpp>

#include "capture/board_fit.h"
#include "capture/detect.h"
#include "capture/rig.h"
#include "core/camera_io.h"
#include "core/error.h"
#include "core/json_io.h"
#include "core/progress.h"

namespace egocap::capture {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

cv::Mat to_cv(const Mat3& r) {
  cv::Mat m(3, 3, CV_64F);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m.at<double>(i, j) = r(i, j);
  return m;
}
cv::Mat to_cv(const Vec3& v) { return (cv::Mat_<double>(3, 1) << v.x(), v.y(), v.z()); }
Rigid3 from_cv(const cv::Mat& r, const cv::Mat& t) {
  Mat3 rr;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) rr(i, j) = r.at<double>(i, j);
  return Rigid3(rr, Vec3(t.at<double>(0), t.at<double>(1), t.at<double>(2)));
}

}  // namespace

double reprojection_rms(const CameraModel& cam, const Board& board, const std::vector<CornerObservation>& obs,
                        const Rigid3& cam_from_board) {
  double s = 0;
  int n = 0;
  for (const auto& o : obs) {
    const auto p = board.corner_point(o.corner_id);
    if (!p) continue;
    const auto uv = project(cam, cam_from_board * *p);
    s += uv ? (*uv - o.uv_px).squaredNorm() : 1e6;
    ++n;
  }
  return n ? std::sqrt(s / n) : 0;
}

std::optional<Rigid3> ray_pnp(const CameraModel& cam, const Board& board, const std::vector<CornerObservation>& obs) {
  std::vector<Vec3> rays, pts;
  for (const auto& o : obs) {
    const auto p = board.corner_point(o.corner_id);
    const auto r = unproject(cam, o.uv_px);
    if (p && r) rays.push_back(r->normalized()), pts.push_back(*p);
  }
  if (rays.size() < 4) return std::nullopt;
  Vec3 mean = Vec3::Zero();
  for (const Vec3& r : rays) mean += r;
  mean.normalize();
  // virtual_from_cam: rotates the mean ray onto +z.
  const Mat3 v_from_c = Eigen::Quaterniond::FromTwoVectors(mean, Vec3::UnitZ()).toRotationMatrix();
  std::vector<cv::Point3d> obj;
  std::vector<cv::Point2d> img;
  for (size_t k = 0; k < rays.size(); ++k) {
    const Vec3 r = v_from_c * rays[k];
    if (r.z() < 0.1) continue;  // > 84° off the mean ray: not usable on a plane
    obj.emplace_back(pts[k].x(), pts[k].y(), pts[k].z());
    img.emplace_back(r.x() / r.z(), r.y() / r.z());
  }
  if (obj.size() < 4) return std::nullopt;
  std::vector<cv::Mat> rvecs, tvecs;
  try {
    cv::solvePnPGeneric(obj, img, cv::Mat::eye(3, 3, CV_64F), cv::Mat(), rvecs, tvecs, false, cv::SOLVEPNP_IPPE);
  } catch (const cv::Exception&) {
    return std::nullopt;
  }
  std::optional<Rigid3> best;
  double best_rms = 1e300;
  for (size_t k = 0; k < rvecs.size(); ++k) {
    const Rigid3 v_from_b = Rigid3::from_rotation_vector(
        Vec3(rvecs[k].at<double>(0), rvecs[k].at<double>(1), rvecs[k].at<double>(2)),
        Vec3(tvecs[k].at<double>(0), tvecs[k].at<double>(1), tvecs[k].at<double>(2)));
    const Rigid3 c_from_b = Rigid3(Mat3(v_from_c.transpose()), Vec3::Zero()) * v_from_b;
    const double rms = reprojection_rms(cam, board, obs, c_from_b);
    if (rms < best_rms) best_rms = rms, best = c_from_b;
  }
  return best;
}

namespace {

/// Pixel of a camera-frame point through a core camera model with core's
/// analytic Jacobian (wrapped for autodiff with ceres::CostFunctionToFunctor).
class ProjectModel : public ceres::SizedCostFunction<2, 3> {
 public:
  explicit ProjectModel(const CameraModel* cam) : cam_(cam) {}
  bool Evaluate(double const* const* p, double* uv, double** jac) const override {
    Mat23 j;
    const auto r = project(*cam_, Vec3(p[0][0], p[0][1], p[0][2]), jac ? &j : nullptr);
    if (!r) return false;
    uv[0] = r->x();
    uv[1] = r->y();
    if (jac && jac[0])
      for (int a = 0; a < 2; ++a)
        for (int b = 0; b < 3; ++b) jac[0][a * 3 + b] = j(a, b);
    return true;
  }

 private:
  const CameraModel* cam_;
};

// Rig board pose W_i parameterised as rotation vector + board-centre position in the world.
struct BoardPose {
  double aa[3];
  double c[3];
};

// A calibration-board corner in fisheye c at frame i.
// Parameters: Z (world_from_calib: aa, t), W_i (aa, board centre), X_c (board_from_camera: aa, t).
struct FisheyeCornerResidual {
  explicit FisheyeCornerResidual(const CameraModel* cam, Vec3 x_calib, Vec3 board_centre, Vec2 uv)
      : project_(new ProjectModel(cam)), x_(x_calib), centre_(board_centre), uv_(uv) {}
  template <typename T>
  bool operator()(const T* z_aa, const T* z_t, const T* w_aa, const T* w_c, const T* x_aa, const T* x_t,
                  T* res) const {
    const T xc[3] = {T(x_.x()), T(x_.y()), T(x_.z())};
    T pw[3], rel[3], pb[3], pc[3];
    apply(z_aa, z_t, xc, pw);
    apply_inverse(w_aa, w_c, pw, rel);  // board point minus board centre
    for (int k = 0; k < 3; ++k) pb[k] = rel[k] + T(centre_[k]);
    apply_inverse(x_aa, x_t, pb, pc);
    T uv[2];
    if (!project_(pc, uv)) return false;
    res[0] = uv[0] - uv_.x();
    res[1] = uv[1] - uv_.y();
    return true;
  }
  ceres::CostFunctionToFunctor<2, 3> project_;
  Vec3 x_, centre_;
  Vec2 uv_;
};

Rigid3 average(const std::vector<Rigid3>& v) {
  Eigen::Matrix4d q = Eigen::Matrix4d::Zero();
  Vec3 t = Vec3::Zero();
  for (const auto& r : v) {
    Eigen::Vector4d x = r.rotation.coeffs();
    if (x.dot(v.front().rotation.coeffs()) < 0) x = -x;
    q += x * x.transpose();
    t += r.translation;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> es(q);
  const Eigen::Vector4d m = es.eigenvectors().col(3);
  return Rigid3(Eigen::Quaterniond(m[3], m[0], m[1], m[2]), t / static_cast<double>(v.size()));
}

}  // namespace

void RigCalibrationOptions::validate(const std::string& where) const {
  track.validate(where + ": track");
  if (!(huber_px > 0)) throw_input_error(where, "huber_px: expected > 0, got {}", huber_px);
  if (!(outlier_frame_rms_px > 0)) throw_input_error(where, "outlier_frame_rms_px: expected > 0, got {}", outlier_frame_rms_px);
  if (max_outlier_rounds < 0) throw_input_error(where, "max_outlier_rounds: expected >= 0, got {}", max_outlier_rounds);
  if (min_frames < 3) throw_input_error(where, "min_frames: expected >= 3 (the closed form needs 3), got {}", min_frames);
  if (min_fisheye_corners < 4) throw_input_error(where, "min_fisheye_corners: expected >= 4, got {}", min_fisheye_corners);
  if (!(min_rotation_spread_deg >= 0))
    throw_input_error(where, "min_rotation_spread_deg: expected >= 0, got {}", min_rotation_spread_deg);
  if (max_iterations < 1) throw_input_error(where, "max_iterations: expected >= 1, got {}", max_iterations);
  if (num_threads < 1) throw_input_error(where, "num_threads: expected >= 1, got {}", num_threads);
}

RigCalibrationResult solve_rig_calibration(const HandEyeProblem& pb, const RigCalibrationOptions& o) {
  o.validate();
  const std::string where = "sequence '" + pb.sequence + "'";
  if (pb.fisheyes.empty()) throw InputError(where + ": no fisheye views to calibrate");
  if (pb.static_views.empty()) throw InputError(where + ": no static views (the rig board's poses come from them)");
  require_unambiguous_origin(pb.rig_board, where + ": rig board", "hand-eye calibration");
  require_unambiguous_origin(pb.calibration_board, where + ": calibration board",
                             "hand-eye calibration (the static board's frame ties the fisheye frames together)");
  RigCalibrationResult out;
  out.sequence = pb.sequence;
  out.frames_total = static_cast<int>(pb.frames.size());
  for (const auto& f : pb.frames) out.frames_with_rig_pose += f.world_from_board.has_value();

  // Per camera: the frames with both measurements, and camera_from_calib by ray PnP.
  struct Use {
    size_t frame;  // index into pb.frames
    Rigid3 cam_from_calib;
  };
  std::vector<std::vector<Use>> uses(pb.fisheyes.size());
  int seen_any = 0;
  for (size_t c = 0; c < pb.fisheyes.size(); ++c) {
    int seen = 0;
    for (size_t i = 0; i < pb.frames.size(); ++i) {
      const auto it = pb.frames[i].fisheye_corners.find(pb.fisheyes[c].name);
      if (it == pb.frames[i].fisheye_corners.end() || static_cast<int>(it->second.size()) < o.min_fisheye_corners)
        continue;
      ++seen;
      if (!pb.frames[i].world_from_board) continue;
      if (const auto cfb = ray_pnp(pb.fisheyes[c].model, pb.calibration_board, it->second))
        uses[c].push_back({i, *cfb});
    }
    seen_any += !uses[c].empty();
    if (uses[c].empty())
      throw InputError(fmt::format(
          "{}: no frame where the static views see the rig board and fisheye '{}' sees the calibration board "
          "(rig board posed in {} of {} frames; calibration board found by '{}' in {} frames with >= {} corners)",
          where, pb.fisheyes[c].name, out.frames_with_rig_pose, out.frames_total, pb.fisheyes[c].name, seen,
          o.min_fisheye_corners));
    if (static_cast<int>(uses[c].size()) < o.min_frames)
      throw InputError(fmt::format(
          "{}: fisheye '{}': only {} frame(s) where both boards are seen; the hand-eye needs at least {} "
          "(rig board posed in {} of {} frames, calibration board found in {})",
          where, pb.fisheyes[c].name, uses[c].size(), o.min_frames, out.frames_with_rig_pose, out.frames_total, seen));
  }

  // Rotation diversity of the rig board over the frames used.
  {
    std::vector<size_t> idx;
    for (const auto& u : uses) for (const auto& x : u) idx.push_back(x.frame);
    std::sort(idx.begin(), idx.end());
    idx.erase(std::unique(idx.begin(), idx.end()), idx.end());
    std::vector<Rigid3> rots;
    for (size_t i : idx) rots.push_back(Rigid3(pb.frames[i].world_from_board->rotation, Vec3::Zero()));
    const Rigid3 mean = average(rots);
    Mat3 scatter = Mat3::Zero();
    for (const auto& r : rots) {
      const Vec3 w = (mean.inverse() * r).rotation_vector();
      scatter += w * w.transpose() / static_cast<double>(rots.size());
    }
    const Eigen::SelfAdjointEigenSolver<Mat3> es(scatter);
    const Vec3 ev = es.eigenvalues().cwiseMax(0).cwiseSqrt();
    out.rotation_spread_deg = Vec3(rad_to_deg(ev[2]), rad_to_deg(ev[1]), rad_to_deg(ev[0]));
    if (out.rotation_spread_deg[1] < o.min_rotation_spread_deg)
      throw InputError(fmt::format(
          "{}: degenerate rotations: the rig board turns {:.2f}°, {:.2f}°, {:.2f}° (RMS about its principal axes) "
          "over the {} frames used; the hand-eye needs turns about at least two axes of >= {:.1f}° "
          "(look around: left/right and tilt)",
          where, out.rotation_spread_deg[0], out.rotation_spread_deg[1], out.rotation_spread_deg[2], idx.size(),
          o.min_rotation_spread_deg));
  }

  // 2. Closed form per camera.
  std::vector<Rigid3> board_from_cam0(pb.fisheyes.size());
  std::vector<Rigid3> z_estimates;
  for (size_t c = 0; c < pb.fisheyes.size(); ++c) {
    std::vector<cv::Mat> r_w2c, t_w2c, r_b2g, t_b2g;
    for (const auto& u : uses[c]) {
      r_w2c.push_back(to_cv(u.cam_from_calib.rotation_matrix()));
      t_w2c.push_back(to_cv(u.cam_from_calib.translation));
      const Rigid3 g_from_b = pb.frames[u.frame].world_from_board->inverse();
      r_b2g.push_back(to_cv(g_from_b.rotation_matrix()));
      t_b2g.push_back(to_cv(g_from_b.translation));
    }
    cv::Mat r_b2w, t_b2w, r_g2c, t_g2c;
    cv::calibrateRobotWorldHandEye(r_w2c, t_w2c, r_b2g, t_b2g, r_b2w, t_b2w, r_g2c, t_g2c,
                                   cv::CALIB_ROBOT_WORLD_HAND_EYE_SHAH);
    board_from_cam0[c] = from_cv(r_g2c, t_g2c).inverse();
    z_estimates.push_back(from_cv(r_b2w, t_b2w).inverse());  // world_from_calib
  }
  const Rigid3 z0 = average(z_estimates);

  // 3. Joint refinement.
  const Vec3 centre = pb.rig_board.centre_m();
  std::vector<BoardPose> w(pb.frames.size());
  for (size_t i = 0; i < pb.frames.size(); ++i)
    if (pb.frames[i].world_from_board) {
      const Rigid3& r = *pb.frames[i].world_from_board;
      const Vec3 a = r.rotation_vector(), cw = r * centre;
      for (int k = 0; k < 3; ++k) w[i].aa[k] = a[k], w[i].c[k] = cw[k];
    }
  std::vector<Pose6> x(pb.fisheyes.size());
  for (size_t c = 0; c < x.size(); ++c) x[c] = Pose6::from(board_from_cam0[c]);
  Pose6 z = Pose6::from(z0);
  std::vector<std::vector<bool>> keep(pb.fisheyes.size());
  for (size_t c = 0; c < keep.size(); ++c) keep[c].assign(uses[c].size(), true);

  const auto frame_rms = [&](size_t c, size_t k, int* n_out) {
    const HandEyeFrame& f = pb.frames[uses[c][k].frame];
    const BoardPose& wp = w[uses[c][k].frame];
    const Rigid3 wr = Rigid3::from_rotation_vector(Vec3(wp.aa[0], wp.aa[1], wp.aa[2]), Vec3::Zero());
    const Rigid3 world_from_board(wr.rotation, Vec3(wp.c[0], wp.c[1], wp.c[2]) - wr.rotation * centre);
    const Rigid3 cam_from_calib = (world_from_board * x[c].rigid()).inverse() * z.rigid();
    const auto& obs = f.fisheye_corners.at(pb.fisheyes[c].name);
    if (n_out) *n_out = static_cast<int>(obs.size());
    return reprojection_rms(pb.fisheyes[c].model, pb.calibration_board, obs, cam_from_calib);
  };

  ceres::Problem::Options popts;
  for (int round = 0; round <= o.max_outlier_rounds; ++round) {
    ceres::Problem problem(popts);
    std::vector<bool> frame_used(pb.frames.size(), false);
    for (size_t c = 0; c < pb.fisheyes.size(); ++c)
      for (size_t k = 0; k < uses[c].size(); ++k) {
        if (!keep[c][k]) continue;
        const size_t i = uses[c][k].frame;
        frame_used[i] = true;
        for (const auto& ob : pb.frames[i].fisheye_corners.at(pb.fisheyes[c].name)) {
          const auto p = pb.calibration_board.corner_point(ob.corner_id);
          if (!p) continue;
          auto* cost = new ceres::AutoDiffCostFunction<FisheyeCornerResidual, 2, 3, 3, 3, 3, 3, 3>(
              new FisheyeCornerResidual(&pb.fisheyes[c].model, *p, centre, ob.uv_px));
          problem.AddResidualBlock(cost, new ceres::HuberLoss(o.huber_px), z.aa, z.t, w[i].aa, w[i].c, x[c].aa, x[c].t);
        }
      }
    for (size_t i = 0; i < pb.frames.size(); ++i) {
      if (!frame_used[i]) continue;
      for (const auto& vo : pb.frames[i].static_observations) {
        if (vo.view < 0 || vo.view >= static_cast<int>(pb.static_views.size())) continue;
        const StaticView& v = pb.static_views[static_cast<size_t>(vo.view)];
        for (const auto& ob : vo.corners) {
          const auto p = pb.rig_board.corner_point(ob.corner_id);
          if (!p) continue;
          auto* cost = new ceres::AutoDiffCostFunction<StaticBoardCornerResidual, 2, 3, 3>(new StaticBoardCornerResidual{
              &v.camera, v.cam_from_world.rotation_matrix(), v.cam_from_world.translation, *p - centre, ob.uv_px});
          problem.AddResidualBlock(cost, new ceres::HuberLoss(o.huber_px), w[i].aa, w[i].c);
        }
      }
    }
    ceres::Solver::Options sopts;
    sopts.linear_solver_type = ceres::SPARSE_SCHUR;
    sopts.max_num_iterations = o.max_iterations;
    sopts.num_threads = o.num_threads;
    sopts.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(sopts, &problem, &summary);
    out.ceres_iterations += static_cast<int>(summary.iterations.size());

    // 4. Outlier frames: the worst frame over all cameras above both thresholds.
    double worst = 0;
    size_t worst_c = 0, worst_k = 0;
    for (size_t c = 0; c < pb.fisheyes.size(); ++c) {
      std::vector<double> rms;
      for (size_t k = 0; k < uses[c].size(); ++k)
        if (keep[c][k]) rms.push_back(frame_rms(c, k, nullptr));
      if (rms.size() <= static_cast<size_t>(o.min_frames)) continue;
      std::vector<double> sorted = rms;
      std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(sorted.size() / 2), sorted.end());
      const double median = sorted[sorted.size() / 2];
      size_t j = 0;
      for (size_t k = 0; k < uses[c].size(); ++k) {
        if (!keep[c][k]) continue;
        const double r = rms[j++];
        if (r > o.outlier_frame_rms_px && r > 3 * median && r - o.outlier_frame_rms_px > worst)
          worst = r - o.outlier_frame_rms_px, worst_c = c, worst_k = k;
      }
    }
    const bool last = round == o.max_outlier_rounds || worst <= 0;
    if (!last) {
      keep[worst_c][worst_k] = false;
      continue;
    }
    // Results.
    out.world_from_calibration_board = z.rigid();
    double s2 = 0;
    int n = 0;
    for (size_t i = 0; i < pb.frames.size(); ++i) {
      if (!frame_used[i]) continue;
      const Rigid3 wr = Rigid3::from_rotation_vector(Vec3(w[i].aa[0], w[i].aa[1], w[i].aa[2]), Vec3::Zero());
      const Rigid3 wfb(wr.rotation, Vec3(w[i].c[0], w[i].c[1], w[i].c[2]) - wr.rotation * centre);
      for (const auto& vo : pb.frames[i].static_observations) {
        if (vo.view < 0 || vo.view >= static_cast<int>(pb.static_views.size())) continue;
        const StaticView& v = pb.static_views[static_cast<size_t>(vo.view)];
        const double r = reprojection_rms(CameraModel(v.camera), pb.rig_board, vo.corners, v.cam_from_world * wfb);
        s2 += r * r * static_cast<double>(vo.corners.size());
        n += static_cast<int>(vo.corners.size());
      }
    }
    out.static_rms_px = n ? std::sqrt(s2 / n) : 0;
    out.static_corners = n;
    // Covariance of each X_c, scaled by its residual variance.
    ceres::Covariance::Options copts;
    copts.algorithm_type = ceres::SPARSE_QR;
    ceres::Covariance cov(copts);
    std::vector<std::pair<const double*, const double*>> blocks;
    for (auto& xc : x) blocks.push_back({xc.aa, xc.aa}), blocks.push_back({xc.t, xc.t});
    const bool have_cov = cov.Compute(blocks, &problem);
    for (size_t c = 0; c < pb.fisheyes.size(); ++c) {
      FisheyeRigCalibration r;
      r.camera = pb.fisheyes[c].name;
      r.board_from_camera = x[c].rigid();
      r.board_from_camera_initial = board_from_cam0[c];
      double cs2 = 0;
      for (size_t k = 0; k < uses[c].size(); ++k) {
        FisheyeFrameResidual fr;
        fr.frame = pb.frames[uses[c][k].frame].frame;
        fr.rms_px = frame_rms(c, k, &fr.corners);
        fr.outlier = !keep[c][k];
        if (keep[c][k]) {
          ++r.frames_used;
          r.corners_used += fr.corners;
          cs2 += fr.rms_px * fr.rms_px * fr.corners;
        }
        r.frames.push_back(fr);
      }
      r.rms_px = r.corners_used ? std::sqrt(cs2 / r.corners_used) : 0;
      if (have_cov && r.corners_used > 3) {
        Mat3 crr, ctt;
        cov.GetCovarianceBlock(x[c].aa, x[c].aa, crr.data());
        cov.GetCovarianceBlock(x[c].t, x[c].t, ctt.data());
        const double var = cs2 / std::max(1.0, 2.0 * r.corners_used - 6.0);
        r.sigma_rotation_rad = std::sqrt(std::max(0.0, crr.trace() * var));
        r.sigma_translation_m = std::sqrt(std::max(0.0, ctt.trace() * var));
      }
      out.cameras.push_back(r);
    }
    break;
  }
  return out;
}

HandEyeProblem read_hand_eye_problem(const Session& s, const std::string& sequence, const RigCalibrationOptions& o) {
  o.validate();
  const SessionSequence* seq = nullptr;
  if (!sequence.empty()) {
    seq = s.find_sequence(sequence);
    if (!seq) throw_input_error(s.root.string(), "no sequence '{}' in the session", sequence);
    if (seq->kind != storage::SequenceKind::kHandEye)
      throw_input_error(s.root.string(), "sequence '{}' is a {} sequence, expected hand_eye", sequence,
                        to_string(seq->kind));
  } else {
    for (const auto& q : s.sequences)
      if (q.kind == storage::SequenceKind::kHandEye) {
        seq = &q;
        break;
      }
    if (!seq) throw_input_error(s.root.string(), "no hand_eye sequence in the session (the rig calibration needs one)");
  }
  if (!seq->calibration_board)
    throw_input_error(s.root.string(), "sequence '{}': no calibration_board", seq->name);
  if (seq->fisheye_views.empty()) throw_input_error(s.root.string(), "sequence '{}': no fisheye views", seq->name);
  RigTracker tracker(s, seq->name, o.track);
  HandEyeProblem pb(tracker.board(), Board::load(*seq->calibration_board));
  pb.sequence = seq->name;
  pb.static_views = tracker.views();
  std::vector<FrameReader> readers;
  std::vector<BoardDetector> detectors;
  for (const auto& [name, src] : seq->fisheye_views) {
    const SessionFisheyeCamera* fc = s.find_fisheye_camera(name);
    if (!fc) throw_input_error(s.root.string(), "sequence '{}': fisheye view '{}' is not a declared fisheye camera",
                               seq->name, name);
    pb.fisheyes.push_back({name, load_camera_file(require_calibration(s, *fc)).model});
    readers.emplace_back(src);
    // Fisheye images: the curved-edge refinement, not the homography model
    // fit (fisheye calibration's settings, capture/aprilgrid_detector.cpp).
    DetectorOptions fisheye_detector = o.track.detector;
    fisheye_detector.refine_tag_edges = true;
    fisheye_detector.refine_tag_model = false;
    detectors.emplace_back(pb.calibration_board, fisheye_detector);
  }
  Progress progress("calibrate-rig " + seq->name, seq->num_frames, "frames");
  for (int i = 0; i < seq->num_frames; ++i) {
    HandEyeFrame f;
    f.frame = i;
    const TrackedFrame t = tracker.track(i);
    f.rig_status = t.pose.status;
    if (storage::is_solved(t.pose.status)) {
      f.world_from_board = t.pose.world_from_board;
      for (const auto& vo : t.observations)
        if (std::find(t.pose.views_used.begin(), t.pose.views_used.end(),
                      pb.static_views[static_cast<size_t>(vo.view)].name) != t.pose.views_used.end())
          f.static_observations.push_back(vo);
    }
    std::vector<cv::Mat> images(readers.size());
    for (size_t c = 0; c < readers.size(); ++c) {
      storage::ImageStatus st = storage::ImageStatus::kOk;
      images[c] = readers[c].read(i, &st);
    }
    const auto obs = detect_parallel(detectors, images, o.track.detection_threads);
    for (size_t c = 0; c < readers.size(); ++c)
      if (!obs[c].corners.empty()) f.fisheye_corners[pb.fisheyes[c].name] = obs[c].corners;
    pb.frames.push_back(std::move(f));
    progress.advance();
  }
  progress.finish();
  return pb;
}

RigCalibrationResult calibrate_rig(const Session& session, const std::string& sequence,
                                   const RigCalibrationOptions& options) {
  return solve_rig_calibration(read_hand_eye_problem(session, sequence, options), options);
}

json RigCalibrationResult::to_json() const {
  const RigCalibrationResult& r = *this;
  json j = {{"format", "egocap-rig-calibration"},
            {"version", 1},
            {"sequence", r.sequence},
            {"method", "cv::calibrateRobotWorldHandEye (Shah) + joint Ceres refinement (Huber) of fisheye "
                       "calibration-board corners and static rig-board corners; rig poses re-estimated"},
            {"frames_total", r.frames_total},
            {"frames_with_rig_pose", r.frames_with_rig_pose},
            {"rotation_spread_deg", {r.rotation_spread_deg[0], r.rotation_spread_deg[1], r.rotation_spread_deg[2]}},
            {"world_from_calibration_board", rigid_to_json(r.world_from_calibration_board)},
            {"static_rms_px", r.static_rms_px},
            {"static_corners", r.static_corners},
            {"ceres_iterations", r.ceres_iterations},
            {"cameras", json::array()}};
  for (const auto& c : r.cameras) {
    json frames = json::array();
    for (const auto& f : c.frames)
      frames.push_back({{"frame", f.frame}, {"corners", f.corners}, {"rms_px", f.rms_px}, {"outlier", f.outlier}});
    j["cameras"].push_back({{"name", c.camera},
                            {"board_from_camera", rigid_to_json(c.board_from_camera)},
                            {"board_from_camera_closed_form", rigid_to_json(c.board_from_camera_initial)},
                            {"frames_used", c.frames_used},
                            {"corners_used", c.corners_used},
                            {"rms_px", c.rms_px},
                            {"sigma_rotation_rad", c.sigma_rotation_rad},
                            {"sigma_translation_m", c.sigma_translation_m},
                            {"frames", frames}});
  }
  return j;
}

std::string RigCalibrationResult::brief() const {
  std::string out = fmt::format("sequence {}: {} frames, rig board posed in {}, static rms_px {:.3f}, rotation spread "
                                "{:.1f}/{:.1f}/{:.1f} deg\n",
                                sequence, frames_total, frames_with_rig_pose, static_rms_px, rotation_spread_deg[0],
                                rotation_spread_deg[1], rotation_spread_deg[2]);
  for (const auto& c : cameras) {
    std::string outliers;
    for (const auto& f : c.frames)
      if (f.outlier) outliers += fmt::format(" {}({:.2f}px)", f.frame, f.rms_px);
    out += fmt::format("{}: frames {} rms_px {:.3f} sigma {:.4f} deg {:.3f} mm outlier frames:{}\n", c.camera,
                       c.frames_used, c.rms_px, rad_to_deg(c.sigma_rotation_rad), 1e3 * c.sigma_translation_m,
                       outliers.empty() ? " none" : outliers);
  }
  return out;
}

Rigid3 default_rig_from_board(const RigCalibrationResult& result) {
  Vec3 centre = Vec3::Zero();
  for (const auto& c : result.cameras) centre += c.board_from_camera.translation;
  if (!result.cameras.empty()) centre /= static_cast<double>(result.cameras.size());
  return Rigid3(Eigen::Quaterniond::Identity(), -centre);
}

RigCalibrationFiles write_rig_calibration(const Session& session, const RigCalibrationResult& result,
                                          const fs::path& out_dir, bool update_manifest) {
  fs::create_directories(out_dir);
  RigCalibrationFiles files;
  RigDefinition rig;
  rig.rig_from_board = session.rig ? load_rig(*session.rig).rig_from_board : default_rig_from_board(result);
  for (const auto& c : result.cameras) {
    const fs::path p = out_dir / ("board_from_" + c.camera + ".json");
    write_json_file(p, rigid_to_json(c.board_from_camera));
    files.board_from_camera[c.camera] = p;
    rig.rig_from_camera[c.camera] = rig.rig_from_board * c.board_from_camera;
  }
  files.rig = out_dir / "rig.json";
  save_rig(rig, files.rig);
  files.report = out_dir / "rig_calibration.json";
  const json report = result.to_json();
  validate_json(report, "rig-calibration", files.report.string());
  write_json_file(files.report, report);
  if (update_manifest) {
    Session s = session;
    for (auto& fc : s.fisheye_cameras)
      if (files.board_from_camera.count(fc.name)) fc.board_from_camera = fs::absolute(files.board_from_camera.at(fc.name));
    s.rig = fs::absolute(files.rig);
    write_session(s, s.root);
  }
  return files;
}

}  // namespace egocap::capture
