#pragma once
// Fisheye intrinsics: Scaramuzza et al. 2006 / OCamCalib (calibrate.m) in C++.
//
// Input: per image, the detected board corners (pixels, OpenCV convention:
// u = column, v = row, the centre of the top-left pixel at (0, 0)) and the
// matching board-frame points (metres, z = 0 plane). Output: an OCamCamera
// with its native parameters (core/camera.h) and how well it fits
// (OCamCalibrationResult: brief() for logs, to_json() for the report file).
//
// Steps (all in OCamCalib's native axes: x = row - xc, y = col - yc, z < 0 in
// front of the lens; the native frame is a proper rotation of OpenCV's):
//  1. Linear estimate with the centre fixed. Per board, the pixel ray
//     (x, y, f(ρ)) is parallel to R·P + t, P = (X, Y, 0). The third component
//     of their cross product, x·(r21 X + r22 Y + t2) − y·(r11 X + r12 Y + t1) = 0,
//     is linear in H = (r11 r12 r21 r22 t1 t2): its SVD null vector gives H up to
//     scale. The sign of H is fixed so that (x, y) points along (v1, v2); r31 r32
//     follow from |r1| = |r2|, r1·r2 = 0 (two solutions ±(r31, r32)). The other
//     two cross-product components are linear in (a0, a2..aN, t3): one
//     single-board solve picks the sign with a0 < 0 (the ± pair gives exactly
//     negated solutions), then one least-squares solve over all boards gives
//     the polynomial and every t3.
//  2. Centre search: the toolbox's grid (6 × 6 over half the image, 9 rounds,
//     the region halved around the best cell), scoring each centre by the
//     reprojection RMS of its linear estimate.
//  3. Nonlinear refinement (Ceres, robust Huber loss) of the polynomial, the
//     centre, the affine (c, d, e) and every board pose, minimising the
//     reprojection error in pixels. The projection is the model's own direct
//     polynomial: ρ solves f(ρ)·n = Z·ρ on the branch where the elevation
//     atan2(f(ρ), ρ) increases (safeguarded Newton in double). Derivatives come
//     from one extra Newton step taken in ceres::Jet arithmetic at that root:
//     its value is the root and its derivative is exactly −(∂h/∂p)/(∂h/∂ρ), the
//     implicit-function derivative — so the fit needs no inverse polynomial.
//     Images whose RMS is an outlier are rejected and the fit is repeated.
//  4. Inverse polynomial ρ(θ), θ = elevation, fitted like findinvpoly.m:
//     the degree grows until the maximum error over a dense θ grid on the valid
//     field of view is ≤ invpol_max_error_px. The valid field of view
//     (max_angle_rad, angle from the optical axis) is the observed one plus
//     `fov_margin_rad`, capped where the direct polynomial stops being
//     one-to-one and at the toolbox's θ ≤ 1.2 rad.
//
// Errors: InputError (bad input the user must change: too few images or
// corners, degenerate views — with what more is needed); JobError (the
// optimisation failed on valid input).

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/camera.h"
#include "core/geometry.h"
#include "core/ocam_polynomial.h"  // project_direct, fit_inverse_polynomial: the model's maths

namespace egocap::capture {

/// One image's detected board: corners_px[i] is the image of points_in_board[i].
struct BoardObservation {
  std::string image_name;            ///< for reports and messages
  std::vector<Vec2> corners_px;      ///< OpenCV pixels (u = column, v = row)
  std::vector<Vec3> points_in_board; ///< board frame, metres, z = 0
};

struct OCamCalibrationOptions {
  int pol_degree = 4;             ///< N of a0 + a2 ρ² + … + aN ρᴺ (the toolbox's default 4)
  int min_images = 3;             ///< usable boards needed
  int min_corners = 8;            ///< corners an image needs to be used
  double min_tilt_deg = 10.0;     ///< some board must be tilted this much from fronto-parallel
  int center_grid = 6;            ///< toolbox: 6 × 6 candidates per round
  int center_rounds = 9;          ///< toolbox: 9 rounds
  bool refine = true;             ///< run the Ceres refinement
  double huber_px = 1.0;          ///< robust loss scale (pixels)
  int max_iterations = 100;       ///< Ceres iterations per refinement
  int num_threads = 1;            ///< Ceres threads
  double outlier_factor = 4.0;    ///< reject images whose RMS > factor × median image RMS …
  double outlier_min_rms_px = 1.0;///< … and above this floor (pixels)
  double invpol_max_error_px = 0.01;  ///< findinvpoly's tolerance
  int invpol_max_degree = 30;
  double fov_margin_rad = deg_to_rad(5.0);  ///< valid FOV beyond the observed one

  /// Throws InputError("<where>: <field>: ...") when a value makes no sense.
  void validate(const std::string& where = "fisheye calibration options") const;
};

/// Per image: whether it was used, and why not.
struct OCamImageResult {
  std::string image_name;
  int num_corners = 0;
  bool used = false;
  std::string rejection;        ///< empty when used; "too few corners", "failed to converge", "outlier"
  std::string detail;           ///< human-readable reason
  double rms_px = 0;            ///< sqrt(mean |residual|²), OpenCV's definition (0 if never fitted)
  double max_error_px = 0;
  double max_angle_rad = 0;     ///< largest angle from the optical axis among its corners
  Rigid3 cam_from_board;        ///< OpenCV camera frame, metres (valid when used)
};

/// The calibrated camera and how well it fits: per image, overall, and what
/// each step gave.
struct OCamCalibrationResult {
  OCamCamera camera;
  std::vector<OCamImageResult> images;  ///< one per observation, input order
  int num_used_images = 0;
  int num_points = 0;               ///< corners of the used images
  double linear_rms_px = 0;         ///< after the linear estimate at the searched centre
  double rms_px = 0;                ///< overall sqrt(mean |residual|²) (2-D, OpenCV's calibrateCamera RMS)
  double rms_per_axis_px = 0;       ///< sqrt(mean of squared u and v residuals) = rms_px / √2
  double max_error_px = 0;
  double observed_max_angle_rad = 0;///< field of view covered by the observations (from the axis)
  double valid_max_angle_rad = 0;   ///< recorded max_angle_rad of the model
  int invpol_degree = 0;
  double invpol_max_error_px = 0;   ///< measured over the valid field of view
  int refinement_iterations = 0;
  bool refinement_converged = false;
  double solve_time_s = 0;

  /// The calibration report (format "egocap-fisheye-calibration-report"): the
  /// fit, not the camera itself (core save_ocam_txt / camera_model_to_json).
  nlohmann::json to_json() const;
  std::string brief() const;  ///< one paragraph for logs
};

/// Calibrates an OCamCalib model from board observations of one camera whose
/// images are width × height pixels.
OCamCalibrationResult calibrate_ocam(const std::vector<BoardObservation>& observations, int width,
                                     int height, const OCamCalibrationOptions& options = {});

}  // namespace egocap::capture
