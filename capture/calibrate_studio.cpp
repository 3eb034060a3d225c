#include "capture/calibrate_studio.h"

#include <algorithm>
#include <cmath>

#include <ceres/ceres.h>
#include <opencv2/calib3d.hpp>

#include "capture/board_fit.h"
#include "capture/track.h"
#include "core/camera_io.h"
#include "core/error.h"
#include "core/frame_source.h"
#include "core/json_io.h"
#include "core/progress.h"

namespace egocap::capture {

void IntrinsicsOptions::validate(const std::string& where) const {
  if (radial_terms < 1 || radial_terms > 3) throw_input_error(where, "radial_terms: expected 1..3, got {}", radial_terms);
  if (min_corners < 4) throw_input_error(where, "min_corners: expected >= 4, got {}", min_corners);
  detector.validate(where + ": detector");
}

nlohmann::json IntrinsicsResult::to_json() const {
  nlohmann::json used = nlohmann::json::array(), skipped = nlohmann::json::array();
  for (const auto& p : images_used) used.push_back(p.string());
  for (const auto& p : images_skipped) skipped.push_back(p.string());
  return {{"camera", camera_model_to_json(CameraModel(camera))},
          {"rms_px", rms_px},
          {"images_used", used},
          {"images_skipped", skipped}};
}

std::string IntrinsicsResult::brief() const {
  return fmt::format("rms_px {:.4f} images {} fx {:.3f} fy {:.3f} cx {:.3f} cy {:.3f}", rms_px, images_used.size(),
                     camera.fx, camera.fy, camera.cx, camera.cy);
}

namespace {

// cv::calibrateCamera on one camera's views of the board (each a set of
// detected corners), with the model terms `options` asks for.
struct PinholeFit {
  PinholeCamera camera;
  double rms_px = 0;
  std::vector<Rigid3> cam_from_board;  ///< per view
};

PinholeFit fit_pinhole(const Board& board, const std::vector<const std::vector<CornerObservation>*>& views,
                       const cv::Size& size, const IntrinsicsOptions& options) {
  std::vector<std::vector<cv::Point3f>> obj;
  std::vector<std::vector<cv::Point2f>> img;
  for (const auto* corners : views) {
    obj.emplace_back(), img.emplace_back();
    for (const auto& c : *corners) {
      const Vec3 x = *board.corner_point(c.corner_id);
      obj.back().emplace_back(static_cast<float>(x.x()), static_cast<float>(x.y()), static_cast<float>(x.z()));
      img.back().emplace_back(static_cast<float>(c.uv_px.x()), static_cast<float>(c.uv_px.y()));
    }
  }
  int flags = 0;
  if (options.fix_aspect_ratio) flags |= cv::CALIB_FIX_ASPECT_RATIO;
  if (options.zero_tangential) flags |= cv::CALIB_ZERO_TANGENT_DIST;
  if (options.radial_terms < 3) flags |= cv::CALIB_FIX_K3;
  if (options.radial_terms < 2) flags |= cv::CALIB_FIX_K2;
  cv::Mat K = cv::Mat::eye(3, 3, CV_64F), dist;
  std::vector<cv::Mat> rvecs, tvecs;
  PinholeFit out;
  out.rms_px = cv::calibrateCamera(obj, img, size, K, dist, rvecs, tvecs, flags,
                                   cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-12));
  PinholeCamera& c = out.camera;
  c.width = size.width, c.height = size.height;
  c.fx = K.at<double>(0, 0), c.fy = K.at<double>(1, 1), c.cx = K.at<double>(0, 2), c.cy = K.at<double>(1, 2);
  for (int k = 0; k < std::min<int>(8, static_cast<int>(dist.total())); ++k)
    c.distortion[static_cast<size_t>(k)] = dist.at<double>(k);
  for (size_t k = 0; k < rvecs.size(); ++k)
    out.cam_from_board.push_back(Rigid3::from_rotation_vector(
        Vec3(rvecs[k].at<double>(0), rvecs[k].at<double>(1), rvecs[k].at<double>(2)),
        Vec3(tvecs[k].at<double>(0), tvecs[k].at<double>(1), tvecs[k].at<double>(2))));
  return out;
}

}  // namespace

IntrinsicsResult calibrate_intrinsics(const Board& board, const std::vector<std::filesystem::path>& images,
                                      const IntrinsicsOptions& options) {
  options.validate();
  IntrinsicsResult out;
  BoardDetector det(board, options.detector);
  std::vector<BoardDetection> detections;
  cv::Size size;
  for (const auto& p : images) {
    cv::Mat m;
    try {
      m = read_frame(p);  // a still, or "<video>#<frame>"
    } catch (const InputError&) {
      out.images_skipped.push_back(p);
      continue;
    }
    if (size.width == 0) size = m.size();
    if (m.size() != size)
      throw_input_error(p.string(), "image is {}x{}, the first image was {}x{}: one camera's images must share a size",
                        m.cols, m.rows, size.width, size.height);
    BoardDetection d = det.detect(m);
    if (static_cast<int>(d.corners.size()) < options.min_corners) {
      out.images_skipped.push_back(p);
      continue;
    }
    detections.push_back(std::move(d));
    out.images_used.push_back(p);
  }
  if (detections.size() < 3)
    throw InputError(fmt::format("calibrate studio: the board was found in only {} of {} images (need at least 3)",
                                 detections.size(), images.size()));
  std::vector<const std::vector<CornerObservation>*> views;
  for (const auto& d : detections) views.push_back(&d.corners);
  PinholeFit fit = fit_pinhole(board, views, size, options);
  out.camera = fit.camera;
  out.rms_px = fit.rms_px;
  out.cam_from_board = std::move(fit.cam_from_board);
  return out;
}

}  // namespace egocap::capture

// ---------------------------------------------------------------------------
// The ring: calibrate_studio (the steps are in the header).

namespace egocap::capture {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// One detected view: camera c's corners in frame f.
struct RingView {
  int camera = 0, frame = 0;
  std::vector<CornerObservation> corners;
  Rigid3 cam_from_board;  // from the camera's own cv::calibrateCamera
  bool outlier = false;
  double rms_px = 0;
};

// The intrinsics block of the bundle adjustment (poses are Pose6, capture/board_fit.h).
constexpr int kIntrinsics = 9;  // fx fy cx cy k1 k2 p1 p2 k3

// A board corner seen in a view: pixel residual of its projection through the
// camera's intrinsics and world_from_cam (parametrised so: the camera centre
// is a parameter, its covariance the centre's) of the frame's world_from_board.
struct RingCornerResidual {
  Vec3 board_point;
  Vec2 uv_px;
  bool equal_focal;  // fy := fx (fix_aspect_ratio)

  template <typename T>
  bool operator()(const T* intr, const T* cam_aa, const T* cam_c, const T* board_aa, const T* board_t, T* r) const {
    const T x[3] = {T(board_point.x()), T(board_point.y()), T(board_point.z())};
    T pw[3], pc[3];
    apply(board_aa, board_t, x, pw);
    apply_inverse(cam_aa, cam_c, pw, pc);  // p_cam = R_wc^T (p_w - c)
    if (!(pc[2] > T(1e-6))) return false;
    const std::array<T, 8> dist = {intr[4], intr[5], intr[6], intr[7], intr[8], T(0), T(0), T(0)};
    T xd, yd;
    pinhole_distort(dist, T(pc[0] / pc[2]), T(pc[1] / pc[2]), &xd, &yd);
    const T& fy = equal_focal ? intr[0] : intr[1];
    r[0] = intr[0] * xd + intr[2] - uv_px.x();
    r[1] = fy * yd + intr[3] - uv_px.y();
    return true;
  }
};

PinholeCamera camera_from_block(const double* intr, int width, int height, bool equal_focal) {
  PinholeCamera c;
  c.width = width, c.height = height;
  c.fx = intr[0], c.fy = equal_focal ? intr[0] : intr[1], c.cx = intr[2], c.cy = intr[3];
  for (int k = 0; k < 5; ++k) c.distortion[static_cast<size_t>(k)] = intr[4 + k];
  return c;
}

const SessionSequence& find_studio_sequence(const Session& s, const std::string& name) {
  if (!name.empty()) {
    const SessionSequence* q = s.find_sequence(name);
    if (!q) throw_input_error(s.root.string(), "no sequence '{}' in the session", name);
    if (q->kind != storage::SequenceKind::kStudioCalibration)
      throw_input_error(s.root.string(), "sequence '{}' is a {} sequence, expected studio_calibration", name,
                        to_string(q->kind));
    return *q;
  }
  for (const auto& q : s.sequences)
    if (q.kind == storage::SequenceKind::kStudioCalibration) return q;
  throw_input_error(s.root.string(),
                    "no studio_calibration sequence in the session (a board carried through the volume, seen by "
                    "the static cameras: what egocap calibrate studio needs)");
}

}  // namespace

Rigid3 floor_world_from_board(const Board& board) {
  // Columns along world x, rows along world -y, into the board = world -z.
  Mat3 R;
  R.col(0) = Vec3(1, 0, 0);
  R.col(1) = Vec3(0, -1, 0);
  R.col(2) = Vec3(0, 0, -1);
  return Rigid3(R, -(R * board.centre_m()));
}

void StudioCalibrationOptions::validate(const std::string& where) const {
  intrinsics.validate(where + ": intrinsics");
  if (reference_frame < 0) throw_input_error(where, "reference_frame: expected >= 0, got {}", reference_frame);
  if (!(huber_px > 0)) throw_input_error(where, "huber_px: expected > 0, got {}", huber_px);
  if (!(outlier_view_rms_px > 0))
    throw_input_error(where, "outlier_view_rms_px: expected > 0, got {}", outlier_view_rms_px);
  if (max_iterations < 1) throw_input_error(where, "max_iterations: expected >= 1, got {}", max_iterations);
  if (detection_threads < 1) throw_input_error(where, "detection_threads: expected >= 1, got {}", detection_threads);
  if (solver_threads < 1) throw_input_error(where, "solver_threads: expected >= 1, got {}", solver_threads);
}

StudioCalibrationResult calibrate_studio(const Session& session, const std::string& sequence,
                                         const StudioCalibrationOptions& options) {
  options.validate();
  const SessionSequence& seq = find_studio_sequence(session, sequence);
  const std::string where = fmt::format("{}: sequence '{}'", session.root.string(), seq.name);
  if (session.static_cameras.empty()) throw_input_error(where, "the session has no static cameras");
  if (options.reference_frame >= seq.num_frames)
    throw_input_error(where, "reference frame {} is past the take's {} frames", options.reference_frame,
                      seq.num_frames);
  const Board board = Board::load(*seq.calibration_board);
  const int num_cameras = static_cast<int>(session.static_cameras.size());
  const int min_corners = options.intrinsics.min_corners;

  // 1. Detection, every view of every frame.
  std::vector<FrameReader> readers;
  std::vector<BoardDetector> detectors;
  for (const auto& c : session.static_cameras) {
    const auto it = seq.static_views.find(c.name);
    if (it == seq.static_views.end())
      throw_input_error(where, "static camera '{}' has no view in it (every static camera must record the take)",
                        c.name);
    readers.emplace_back(it->second);
    detectors.emplace_back(board, options.intrinsics.detector);
  }
  std::vector<cv::Size> sizes(static_cast<size_t>(num_cameras));
  std::vector<int> unreadable(static_cast<size_t>(num_cameras), 0);
  std::vector<std::vector<RingView>> views(static_cast<size_t>(num_cameras));  // per camera, frame order
  Progress progress("calibrate-studio " + seq.name, seq.num_frames, "frames");
  for (int f = 0; f < seq.num_frames; ++f) {
    std::vector<cv::Mat> images(static_cast<size_t>(num_cameras));
    for (int c = 0; c < num_cameras; ++c) {
      storage::ImageStatus status = storage::ImageStatus::kOk;
      images[c] = readers[c].read(f, &status);
      if (status != storage::ImageStatus::kOk) {
        ++unreadable[c];
        continue;
      }
      if (sizes[c].width == 0) sizes[c] = images[c].size();
      if (images[c].size() != sizes[c])
        throw_input_error(where, "camera '{}', frame {}: image is {}x{}, its first was {}x{}",
                          session.static_cameras[c].name, f, images[c].cols, images[c].rows, sizes[c].width,
                          sizes[c].height);
    }
    const std::vector<ViewObservations> obs = detect_parallel(detectors, images, options.detection_threads);
    for (int c = 0; c < num_cameras; ++c)
      if (static_cast<int>(obs[c].corners.size()) >= min_corners)
        views[c].push_back({c, f, obs[c].corners, {}, false, 0});
    progress.advance();
  }
  progress.finish();

  // 2. Each camera's own intrinsics and board poses.
  StudioCalibrationResult out;
  out.sequence = seq.name;
  out.frames_total = seq.num_frames;
  out.reference_frame = options.reference_frame;
  out.world_from_reference_board = options.world_from_reference_board.value_or(floor_world_from_board(board));
  out.cameras.resize(static_cast<size_t>(num_cameras));
  // A camera that never sees the board is the first thing to name (all of them).
  std::string blind, few;
  for (int c = 0; c < num_cameras; ++c) {
    const std::string& name = session.static_cameras[c].name;
    if (views[c].empty())
      blind += fmt::format("{}camera '{}' never sees the board ({} frames{})", blind.empty() ? "" : "; ", name,
                           seq.num_frames,
                           unreadable[c] ? fmt::format(", {} of them unreadable or missing", unreadable[c]) : "");
    else if (views[c].size() < 3)
      few += fmt::format("{}camera '{}' sees the board in only {} frame(s)", few.empty() ? "" : "; ", name,
                         views[c].size());
  }
  if (!blind.empty()) throw_input_error(where, "{} (a view needs {} board corners)", blind, min_corners);
  if (!few.empty()) throw_input_error(where, "{}; a camera's intrinsics need at least 3", few);
  for (int c = 0; c < num_cameras; ++c) {
    const std::string& name = session.static_cameras[c].name;
    StudioCameraResult& r = out.cameras[c];
    r.calibration.name = name;
    r.views_detected = static_cast<int>(views[c].size());
    std::vector<const std::vector<CornerObservation>*> corners;
    for (const RingView& v : views[c]) corners.push_back(&v.corners);
    const PinholeFit fit = fit_pinhole(board, corners, sizes[c], options.intrinsics);
    r.initial = fit.camera;
    r.initial_rms_px = fit.rms_px;
    for (size_t k = 0; k < views[c].size(); ++k) views[c][k].cam_from_board = fit.cam_from_board[k];
  }

  // 3. The pose graph: cameras placed from posed frames, frames from placed
  // cameras, each from the view with the most corners.
  std::vector<std::optional<Rigid3>> cam_from_world(static_cast<size_t>(num_cameras));
  std::vector<std::optional<Rigid3>> world_from_board(static_cast<size_t>(seq.num_frames));
  world_from_board[options.reference_frame] = out.world_from_reference_board;
  bool reference_seen = false;
  for (int c = 0; c < num_cameras; ++c)
    for (const RingView& v : views[c]) reference_seen |= v.frame == options.reference_frame;
  if (!reference_seen)
    throw_input_error(where, "no camera sees the board in the reference frame {} (the frame that sets the world)",
                      options.reference_frame);
  for (bool changed = true; changed;) {
    changed = false;
    for (int c = 0; c < num_cameras; ++c) {
      if (cam_from_world[c]) continue;
      const RingView* best = nullptr;
      for (const RingView& v : views[c])
        if (world_from_board[v.frame] && (!best || v.corners.size() > best->corners.size())) best = &v;
      if (best) cam_from_world[c] = best->cam_from_board * world_from_board[best->frame]->inverse(), changed = true;
    }
    std::vector<const RingView*> best_of_frame(static_cast<size_t>(seq.num_frames), nullptr);
    for (int c = 0; c < num_cameras; ++c)
      if (cam_from_world[c])
        for (const RingView& v : views[c])
          if (!world_from_board[v.frame] &&
              (!best_of_frame[v.frame] || v.corners.size() > best_of_frame[v.frame]->corners.size()))
            best_of_frame[v.frame] = &v;
    for (int f = 0; f < seq.num_frames; ++f)
      if (const RingView* v = best_of_frame[f]) {
        world_from_board[f] = cam_from_world[v->camera]->inverse() * v->cam_from_board;
        changed = true;
      }
  }
  for (int c = 0; c < num_cameras; ++c)
    if (!cam_from_world[c])
      throw_input_error(where,
                        "camera '{}' shares no frame with the cameras placed from the reference frame {}: its pose "
                        "in the world cannot be found (carry the board where it and a placed camera both see it)",
                        session.static_cameras[c].name, options.reference_frame);

  // 4. The bundle adjustment, then once more without the outlier views.
  std::vector<std::array<double, kIntrinsics>> intr(static_cast<size_t>(num_cameras));
  std::vector<Pose6> world_from_cam(static_cast<size_t>(num_cameras));
  std::vector<Pose6> board_pose(static_cast<size_t>(seq.num_frames));
  for (int c = 0; c < num_cameras; ++c) {
    const PinholeCamera& p = out.cameras[c].initial;
    intr[c] = {p.fx, p.fy, p.cx, p.cy, p.distortion[0], p.distortion[1], p.distortion[2], p.distortion[3],
               p.distortion[4]};
    world_from_cam[c] = Pose6::from(cam_from_world[c]->inverse());
  }
  for (int f = 0; f < seq.num_frames; ++f)
    if (world_from_board[f]) board_pose[f] = Pose6::from(*world_from_board[f]);
  const bool equal_focal = options.intrinsics.fix_aspect_ratio;
  std::vector<int> held;  // intrinsics entries the model holds
  if (equal_focal) held.push_back(1);
  if (options.intrinsics.radial_terms < 2) held.push_back(5);
  if (options.intrinsics.zero_tangential) held.push_back(6), held.push_back(7);
  if (options.intrinsics.radial_terms < 3) held.push_back(8);
  const auto current_camera = [&](int c) {
    return camera_from_block(intr[c].data(), sizes[c].width, sizes[c].height, equal_focal);
  };
  std::vector<double> rms_of_all;
  for (int pass = 0; pass < 2; ++pass) {
    ceres::Problem problem;
    std::vector<bool> frame_used(static_cast<size_t>(seq.num_frames), false);
    for (int c = 0; c < num_cameras; ++c)
      for (const RingView& v : views[c]) {
        if (v.outlier || !world_from_board[v.frame]) continue;
        frame_used[v.frame] = true;
        for (const auto& k : v.corners) {
          auto* cost = new ceres::AutoDiffCostFunction<RingCornerResidual, 2, kIntrinsics, 3, 3, 3, 3>(
              new RingCornerResidual{*board.corner_point(k.corner_id), k.uv_px, equal_focal});
          problem.AddResidualBlock(cost, new ceres::HuberLoss(options.huber_px), intr[c].data(),
                                   world_from_cam[c].aa, world_from_cam[c].t, board_pose[v.frame].aa,
                                   board_pose[v.frame].t);
        }
      }
    for (int c = 0; c < num_cameras; ++c)
      if (!held.empty() && problem.HasParameterBlock(intr[c].data()))
        problem.SetManifold(intr[c].data(), new ceres::SubsetManifold(kIntrinsics, held));
    if (frame_used[options.reference_frame]) {
      problem.SetParameterBlockConstant(board_pose[options.reference_frame].aa);
      problem.SetParameterBlockConstant(board_pose[options.reference_frame].t);
    }
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::DENSE_SCHUR;
    so.max_num_iterations = options.max_iterations;
    so.function_tolerance = 1e-12;
    so.gradient_tolerance = 1e-12;
    so.parameter_tolerance = 1e-12;
    so.num_threads = options.solver_threads;
    ceres::Solver::Summary summary;
    ceres::Solve(so, &problem, &summary);
    out.ceres_iterations += static_cast<int>(summary.iterations.size());
    if (!summary.IsSolutionUsable())
      throw_input_error(where, "the bundle adjustment failed: {}", summary.message);

    // Per view RMS; the outliers of the first pass go before the second.
    rms_of_all.clear();
    for (int c = 0; c < num_cameras; ++c) {
      const PinholeCamera cam = current_camera(c);
      const Rigid3 cfw = world_from_cam[c].rigid().inverse();
      for (RingView& v : views[c]) {
        if (!world_from_board[v.frame]) continue;
        v.rms_px = reprojection_rms(CameraModel(cam), board, v.corners, cfw * board_pose[v.frame].rigid());
        if (!v.outlier) rms_of_all.push_back(v.rms_px);
      }
    }
    if (pass == 1) {
      // The covariance of each camera's pose, scaled by the residual variance.
      ceres::Covariance::Options copts;
      // Sparse: the dense Jacobian of a 120-frame take is ~0.4 GB (1.9 GB peak with DENSE_SVD).
      copts.algorithm_type = ceres::SPARSE_QR;
      ceres::Covariance cov(copts);
      std::vector<std::pair<const double*, const double*>> blocks;
      for (auto& w : world_from_cam) blocks.push_back({w.aa, w.aa}), blocks.push_back({w.t, w.t});
      const bool have_cov = cov.Compute(blocks, &problem);
      double s2 = 0;
      int n = 0;
      for (int c = 0; c < num_cameras; ++c)
        for (const RingView& v : views[c])
          if (!v.outlier && world_from_board[v.frame])
            s2 += v.rms_px * v.rms_px * static_cast<double>(v.corners.size()), n += static_cast<int>(v.corners.size());
      const double var = s2 / std::max(1.0, 2.0 * n - static_cast<double>(problem.NumParameters()));
      if (have_cov)
        for (int c = 0; c < num_cameras; ++c) {
          Mat3 crr, ctt;
          cov.GetCovarianceBlock(world_from_cam[c].aa, world_from_cam[c].aa, crr.data());
          cov.GetCovarianceBlock(world_from_cam[c].t, world_from_cam[c].t, ctt.data());
          out.cameras[c].sigma_rotation_deg = rad_to_deg(std::sqrt(std::max(0.0, crr.trace() * 2.0 * var)));
          out.cameras[c].sigma_translation_mm = 1e3 * std::sqrt(std::max(0.0, ctt.trace() * 2.0 * var));
        }
      break;
    }
    std::vector<double> sorted = rms_of_all;
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(sorted.size() / 2), sorted.end());
    const double median = sorted.empty() ? 0 : sorted[sorted.size() / 2];
    int dropped = 0;
    for (auto& cv : views)
      for (RingView& v : cv)
        if (world_from_board[v.frame] && v.rms_px > options.outlier_view_rms_px && v.rms_px > 3.0 * median &&
            v.frame != options.reference_frame)
          v.outlier = true, ++dropped;
    out.outlier_views = dropped;
    for (int c = 0; c < num_cameras; ++c) {
      int kept = 0;
      for (const RingView& v : views[c]) kept += !v.outlier;
      if (kept < 3)
        throw_input_error(where, "camera '{}': only {} of its views fit the others within {} px", 
                          session.static_cameras[c].name, kept, options.outlier_view_rms_px);
    }
  }

  // The result.
  out.world_from_board.assign(static_cast<size_t>(seq.num_frames), std::nullopt);
  double s2 = 0;
  for (int c = 0; c < num_cameras; ++c) {
    StudioCameraResult& r = out.cameras[c];
    r.calibration.model = current_camera(c);
    r.calibration.cam_from_world = world_from_cam[c].rigid().inverse();
    double cs2 = 0;
    for (const RingView& v : views[c]) {
      r.views.push_back({v.frame, static_cast<int>(v.corners.size()), v.rms_px, v.outlier});
      if (v.outlier || !world_from_board[v.frame]) continue;
      ++r.views_used;
      r.corners_used += static_cast<int>(v.corners.size());
      cs2 += v.rms_px * v.rms_px * static_cast<double>(v.corners.size());
      out.world_from_board[v.frame] = board_pose[v.frame].rigid();
    }
    r.rms_px = r.corners_used ? std::sqrt(cs2 / r.corners_used) : 0;
    s2 += cs2;
    out.corners_used += r.corners_used;
  }
  out.rms_px = out.corners_used ? std::sqrt(s2 / out.corners_used) : 0;
  for (const auto& w : out.world_from_board) out.frames_posed += w.has_value();
  return out;
}

json StudioCalibrationResult::to_json() const {
  json cams = json::array();
  for (const auto& c : cameras) {
    json vs = json::array();
    for (const auto& v : c.views)
      vs.push_back({{"frame", v.frame}, {"corners", v.corners}, {"rms_px", v.rms_px}, {"outlier", v.outlier}});
    cams.push_back({{"name", c.calibration.name},
                    {"calibration", camera_model_to_json(c.calibration.model)},
                    {"cam_from_world", rigid_to_json(*c.calibration.cam_from_world)},
                    {"initial_calibration", camera_model_to_json(CameraModel(c.initial))},
                    {"initial_rms_px", c.initial_rms_px},
                    {"views_detected", c.views_detected},
                    {"views_used", c.views_used},
                    {"corners_used", c.corners_used},
                    {"rms_px", c.rms_px},
                    {"sigma_rotation_deg", c.sigma_rotation_deg},
                    {"sigma_translation_mm", c.sigma_translation_mm},
                    {"views", vs}});
  }
  json boards = json::array();
  for (size_t f = 0; f < world_from_board.size(); ++f)
    if (world_from_board[f]) boards.push_back({{"frame", f}, {"world_from_board", rigid_to_json(*world_from_board[f])}});
  return {{"format", "egocap-studio-calibration"},
          {"version", 1},
          {"sequence", sequence},
          {"method", "per-camera cv::calibrateCamera, pose graph from the reference frame's board, joint Ceres "
                     "bundle adjustment (Huber) of every camera's intrinsics and pose and every frame's board"},
          {"frames_total", frames_total},
          {"frames_posed", frames_posed},
          {"reference_frame", reference_frame},
          {"world_from_reference_board", rigid_to_json(world_from_reference_board)},
          {"rms_px", rms_px},
          {"corners_used", corners_used},
          {"outlier_views", outlier_views},
          {"ceres_iterations", ceres_iterations},
          {"cameras", cams},
          {"boards", boards}};
}

std::string StudioCalibrationResult::brief() const {
  std::string out = fmt::format("sequence {}: {} frames, {} posed, rms_px {:.3f} over {} corners, {} outlier views\n",
                                sequence, frames_total, frames_posed, rms_px, corners_used, outlier_views);
  for (const auto& c : cameras) {
    const auto& p = std::get<PinholeCamera>(c.calibration.model);
    out += fmt::format("{}: views {}/{} rms_px {:.3f} (alone {:.3f}) fx {:.2f} fy {:.2f} cx {:.2f} cy {:.2f} sigma "
                       "{:.4f} deg {:.3f} mm\n",
                       c.calibration.name, c.views_used, c.views_detected, c.rms_px, c.initial_rms_px, p.fx, p.fy,
                       p.cx, p.cy, c.sigma_rotation_deg, c.sigma_translation_mm);
  }
  return out;
}

StudioCalibrationFiles write_studio_calibration(const Session& session, const StudioCalibrationResult& result,
                                                const fs::path& out_dir, bool update_manifest) {
  fs::create_directories(out_dir);
  StudioCalibrationFiles files;
  for (const auto& c : result.cameras) {
    const fs::path p = out_dir / (c.calibration.name + ".yml");
    save_camera_file(c.calibration, p);
    files.cameras.push_back(p);
  }
  files.report = out_dir / "studio_calibration.json";
  const json report = result.to_json();
  validate_json(report, "studio-calibration", files.report.string());
  write_json_file(files.report, report);
  if (update_manifest) {
    Session s = session;
    for (auto& sc : s.static_cameras)
      for (size_t k = 0; k < result.cameras.size(); ++k)
        if (result.cameras[k].calibration.name == sc.name) sc.calibration = fs::absolute(files.cameras[k]);
    write_session(s, s.root);
  }
  return files;
}

}  // namespace egocap::capture
