#pragma once
// The rig board's rigid pose in the studio (world) frame for one frame, from
// every static view that sees it, and a trajectory over a sequence.
//
// Per frame:
//  1. Initialise: per view with >= min_corners_per_view corners, planar PnP
//     (cv::solvePnPGeneric, IPPE: both planar solutions) gives candidates
//     world_from_board = world_from_cam · cam_from_board; the candidate with the
//     smallest truncated reprojection cost over ALL views wins.
//  2. Refine: one Ceres problem over every observed corner's reprojection error
//     (pixels) in every view, pinhole + OpenCV distortion (core's templated
//     project_pinhole, the formula PinholeCamera::project uses), Huber loss.
//  3. Reject outlier views (RMS > outlier_view_rms_px after the solve), worst
//     first, re-solving each time.
//  4. Uncertainty: ceres::Covariance of (rotation vector, translation), scaled
//     by the residual variance; reported as 1-sigma totals
//     sigma_rotation_rad = sqrt(trace Σ_rot), sigma_translation_m = sqrt(trace Σ_t)
//     (translation of the board centre).
// Status (storage::RigPoseStatus, the store's word for it): ok (>= 2 views
// used), single_view (1 view: weak depth), missing (no usable view),
// interpolated (a short gap bridged by bridge_gaps()).
// world_from_rig = world_from_board · board_from_rig.

#include <filesystem>
#include <string>
#include <vector>

#include <ceres/rotation.h>
#include <nlohmann/json.hpp>

#include "capture/board.h"
#include "capture/detect.h"
#include "core/camera.h"
#include "core/geometry.h"
#include "storage/vocabulary.h"

namespace egocap::capture {

/// A calibrated static camera. Only the pinhole model is supported for studio cameras.
struct StaticView {
  std::string name;
  PinholeCamera camera;
  Rigid3 cam_from_world;
};

/// Loads a studio camera file (core load_camera_file); InputError naming the
/// file when the model is not pinhole or the extrinsics are missing.
StaticView load_static_view(const std::string& name, const std::filesystem::path& calibration_file);

/// The corners one view saw in one frame.
struct ViewObservations {
  int view = -1;  ///< index into the StaticView list
  std::vector<CornerObservation> corners;
};

struct RigPoseOptions {
  double huber_px = 1.0;            ///< Huber loss scale
  /// A view above this RMS after the solve is rejected. Good views of synth's
  /// studio sit at 0.1-0.4 px; a checkerboard found on a grazing view came
  /// out 1.7 px off (opencv#15712) and pulled the pose by millimetres at 3 px.
  double outlier_view_rms_px = 1.0;
  int min_corners_per_view = 4;
  int max_iterations = 50;          ///< Ceres iterations per solve
  int num_threads = 1;              ///< Ceres threads (one frame's solve is small; frames run one after another)
  bool compute_covariance = true;
  int max_gap_frames = 5;           ///< bridge_gaps(): longest run of missing frames interpolated

  /// Throws InputError("<where>: <field>: ...") when a value makes no sense.
  void validate(const std::string& where = "rig pose options") const;
};

struct FramePose {
  int frame = -1;
  storage::RigPoseStatus status = storage::RigPoseStatus::kMissing;
  Rigid3 world_from_board;
  Rigid3 world_from_rig;
  int num_views = 0;    ///< views used in the final solve
  int num_corners = 0;  ///< corners used in the final solve
  double rms_px = 0;    ///< reprojection RMS over the corners used
  double sigma_rotation_rad = 0;
  double sigma_translation_m = 0;
  /// 6x6 covariance of (rotation vector rad, board-centre translation m) in
  /// the order [rx ry rz tx ty tz], scaled by the residual variance; zero when unknown.
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();
  std::vector<std::string> views_used;
  std::vector<std::string> views_rejected;  ///< outliers (RMS too high) or failed PnP

  /// {"frame", "status", "num_views", "num_corners", "rms_px", "sigma_rotation_rad",
  ///  "sigma_translation_m", "views_used", "views_rejected", and for a frame
  ///  with a pose "world_from_board", "world_from_rig" (core rigid_to_json)}.
  nlohmann::json to_json() const;
  /// "frame 12: ok, 3 views, 84 corners, rms_px 0.214", one line.
  std::string brief() const;
};

/// Solves one frame. Never throws for bad observations: the status says what happened.
/// With `near` (a pose expected from the motion), the candidate refined is the
/// one nearest it rather than the one of least cost: one view of a planar
/// board has two poses that fit its corners almost equally (IPPE's pair), and
/// on an oblique view the wrong one can fit a little better (RigTracker uses
/// this to pick the twin that agrees with the motion, see track.h).
FramePose solve_board_pose(const Board& board, const std::vector<StaticView>& views,
                           const std::vector<ViewObservations>& observations, const Rigid3& board_from_rig,
                           const RigPoseOptions& options = {}, const Rigid3* near = nullptr);

/// How far apart two board poses are, as one number: the distance between the
/// board centres in units of 0.1 m plus the rotation between them in units of
/// 20°. Below 1: the same pose for the motion check; IPPE's twins score 3-50.
double board_pose_distance(const Board& board, const Rigid3& a_world_from_board, const Rigid3& b_world_from_board);

/// Fills runs of at most max_gap_frames missing frames lying between two solved
/// frames (ok / single_view) by interpolation (core interpolate()); they get
/// status interpolated. `frames` must be sorted by frame index.
void bridge_gaps(std::vector<FramePose>& frames, int max_gap_frames, const Rigid3& board_from_rig);

/// Ceres autodiff residual (px) of one rig-board corner seen by a static
/// camera; parameter blocks: the rotation vector of world_from_board (3) and
/// the board centre in the world (3, metres). The corner enters relative to
/// the board centre (board frame), so rotation and centre decouple well.
/// Used by the per-frame pose solve and by the rig calibration.
struct StaticBoardCornerResidual {
  const PinholeCamera* cam;
  Mat3 r_cw;   ///< cam_from_world rotation
  Vec3 t_cw;   ///< cam_from_world translation, metres
  Vec3 x_rel;  ///< board point minus board centre, board frame, metres
  Vec2 uv;     ///< observed corner, pixels (OpenCV convention)

  template <typename T>
  bool operator()(const T* aa, const T* centre, T* res) const {
    const T xb[3] = {T(x_rel.x()), T(x_rel.y()), T(x_rel.z())};
    T pw[3];
    ceres::AngleAxisRotatePoint(aa, xb, pw);
    for (int i = 0; i < 3; ++i) pw[i] += centre[i];
    T pc[3];
    for (int i = 0; i < 3; ++i) pc[i] = r_cw(i, 0) * pw[0] + r_cw(i, 1) * pw[1] + r_cw(i, 2) * pw[2] + t_cw[i];
    T p[2];
    if (!project_pinhole(*cam, pc, p)) return false;
    res[0] = p[0] - uv.x();
    res[1] = p[1] - uv.y();
    return true;
  }
};

}  // namespace egocap::capture
