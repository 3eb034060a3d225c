#pragma once
// Synthetic OCamCalib calibration data for the capture tests: a known 180° lens,
// board views of it with corner noise, and the model-vs-truth metric.
//
// One helper for every fisheye-calibration test in tests/capture. It cannot use
// synth/lens.h (synth::make_fisheye_lens, the studio's lens): test_capture links
// only egocap_capture (tests/CMakeLists.txt: test_<module> links egocap_<module>),
// and synth depends on capture, not the other way round. The studio's own lens
// is tested from `egocap synth` output in fisheye_synth_images_test.cpp, and
// bench/fisheye_calibration.cpp (which links synth) calibrates synth's lens.

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include <Eigen/Dense>
#include <fmt/format.h>

#include "capture/ocam_calibration.h"
#include "core/camera.h"

namespace egocap::test {

/// A realistic 180° lens at 1280×1024: close to equidistant (ρ ≈ k·α with a
/// slight compression towards the rim), centre off the image centre, a slight
/// affine. pol is a least-squares fit of degree 4 to that radial law.
inline OCamCamera true_fisheye() {
  OCamCamera cam;
  cam.width = 1280;
  cam.height = 1024;
  const double k = 480.0 / (kPi / 2) * 1.03;  // ≈ 490 px at 90° off axis after the compression
  auto rho_of_alpha = [&](double a) { return k * a * (1.0 - 0.03 * a * a / (kPi * kPi / 4)); };
  // Sample f(ρ) = −ρ / tan(α) (z of the ray (x, y, z) with |(x, y)| = ρ) and fit a0 + a2ρ² + a3ρ³ + a4ρ⁴.
  Eigen::MatrixXd A(400, 4);
  Eigen::VectorXd b(400);
  for (int i = 0; i < 400; ++i) {
    const double alpha = deg_to_rad(0.1 + 109.9 * i / 399.0);
    const double rho = rho_of_alpha(alpha);
    A.row(i) << 1.0, rho * rho, rho * rho * rho, rho * rho * rho * rho;
    b(i) = -rho / std::tan(alpha);
  }
  const Eigen::VectorXd a = A.colPivHouseholderQr().solve(b);
  cam.pol = {a(0), 0.0, a(1), a(2), a(3)};
  cam.xc = 517.3;   // row
  cam.yc = 646.8;   // column
  cam.c = 1.0007;
  cam.d = 0.0005;
  cam.e = -0.0004;
  fit_inverse_polynomial(cam, deg_to_rad(105.0), 0.001, 30);
  cam.derive_valid_fov();
  return cam;
}

struct SyntheticSet {
  std::vector<capture::BoardObservation> observations;
  double max_angle_rad = 0;
};

/// How the calibration views are taken. The default is a board that spans a wide
/// angle of the fisheye's view in every image (16 × 12 inner corners, 40 mm
/// squares = 0.6 × 0.44 m, 0.3–0.6 m away: 50–100° of the view): what the
/// toolbox's users are told to do (board close to the lens) and what makes the
/// intrinsics observable. small_board() is the first session's design (10 × 7,
/// 0.35–0.8 m: 25–45° per view), whose Cramér–Rao bound on the model is
/// 0.13–0.14 px RMS (see RecoversSyntheticFisheyeOnSeveralSeeds).
struct ViewDesign {
  int cols = 16, rows = 12;        ///< inner corners
  double square_m = 0.04;
  double min_distance_m = 0.3, max_distance_m = 0.6;  ///< lens to board centre
  double min_tilt_deg = 10, max_tilt_deg = 55;        ///< board normal off the viewing ray
  double max_off_axis_deg = 88;    ///< board centres up to this angle from the optical axis
  static ViewDesign small_board() {
    ViewDesign d;
    d.cols = 10;
    d.rows = 7;
    d.min_distance_m = 0.35;
    d.max_distance_m = 0.8;
    return d;
  }
};

/// `num` views of a cols × rows checkerboard spread over the field of view up to
/// max_off_axis_deg (the off-axis angle cycles through 10 rings so every seed
/// covers the rim), tilted from facing the camera, at the design's distances;
/// corners with Gaussian noise σ per axis; only corners in the image and within
/// 92° of the axis are kept (partial boards). Views with < 20 corners are redrawn.
inline SyntheticSet make_views(const OCamCamera& truth, int num, unsigned seed, double sigma_px,
                               bool fronto_parallel = false, const ViewDesign& design = {}) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, sigma_px);
  std::vector<Vec3> grid;
  const double sq = design.square_m;
  for (int r = 0; r < design.rows; ++r)
    for (int c = 0; c < design.cols; ++c) grid.emplace_back(c * sq, r * sq, 0.0);
  const Vec3 centre_in_board((design.cols - 1) / 2.0 * sq, (design.rows - 1) / 2.0 * sq, 0);
  SyntheticSet set;
  int made = 0, attempts = 0;
  while (made < num && attempts < 100 * num) {
    ++attempts;
    // Off-axis angles cycle through the field of view so every seed covers the rim.
    const double alpha = fronto_parallel ? deg_to_rad(35.0 * uni(rng))
                                         : deg_to_rad(design.max_off_axis_deg * std::sqrt((made % 10 + uni(rng)) / 10.0));
    const double phi = 2 * kPi * uni(rng);
    const Vec3 dir(std::sin(alpha) * std::cos(phi), std::sin(alpha) * std::sin(phi), std::cos(alpha));
    const double dist = design.min_distance_m + (design.max_distance_m - design.min_distance_m) * uni(rng);
    Mat3 R;
    if (fronto_parallel) {
      R = Eigen::AngleAxisd(2 * kPi * uni(rng), Vec3::UnitZ()).toRotationMatrix();
    } else {
      // Board z (away from the viewer) along the viewing direction, then a tilt.
      const Vec3 z = dir;
      Vec3 x = z.unitOrthogonal();
      const Mat3 facing = (Mat3() << x, z.cross(x), z).finished();
      const double tilt = deg_to_rad(design.min_tilt_deg + (design.max_tilt_deg - design.min_tilt_deg) * uni(rng));
      const Vec3 axis = (facing * Vec3(std::cos(2 * kPi * uni(rng)), std::sin(2 * kPi * uni(rng)), 0)).normalized();
      R = Eigen::AngleAxisd(tilt, axis).toRotationMatrix() * facing *
          Eigen::AngleAxisd(2 * kPi * uni(rng), Vec3::UnitZ()).toRotationMatrix();
    }
    const Vec3 t = dir * dist - R * centre_in_board;
    const Rigid3 cam_from_board(R, t);
    capture::BoardObservation o;
    o.image_name = fmt::format("view{:02d}", made);
    double max_angle = 0;
    for (const Vec3& P : grid) {
      const Vec3 p = cam_from_board * P;
      const double angle = std::atan2(std::hypot(p.x(), p.y()), p.z());
      if (angle > deg_to_rad(92.0)) continue;
      const auto uv = project_direct(truth, p);
      if (!uv || !in_image(truth, *uv)) continue;
      o.corners_px.push_back(*uv + Vec2(noise(rng), noise(rng)));
      o.points_in_board.push_back(P);
      max_angle = std::max(max_angle, angle);
    }
    if (o.corners_px.size() < 20) continue;
    set.max_angle_rad = std::max(set.max_angle_rad, max_angle);
    set.observations.push_back(std::move(o));
    ++made;
  }
  return set;
}

/// Max pixel distance between the recovered model (core world2cam through its
/// inverse polynomial, what users get) and the true model (exact, through the
/// direct polynomial) on a grid of rays: every `step_deg` off axis up to
/// `max_angle`, every 2·step_deg of azimuth. The recovered model sees the rays
/// rotated by `est_from_true` (see aligned_difference).
inline double max_projection_difference(const OCamCamera& truth, const OCamCamera& est, double max_angle,
                                 const Mat3& est_from_true = Mat3::Identity(), double step_deg = 0.5) {
  double worst = 0;
  for (double a = 0; a <= max_angle + 1e-12; a += deg_to_rad(step_deg)) {
    for (double phi = 0; phi < 2 * kPi; phi += deg_to_rad(2 * step_deg)) {
      const Vec3 ray(std::sin(a) * std::cos(phi), std::sin(a) * std::sin(phi), std::cos(a));
      const auto t = project_direct(truth, ray);
      const auto e = est.project(est_from_true * ray);
      if (!t || !e) return std::numeric_limits<double>::infinity();
      worst = std::max(worst, (*t - *e).norm());
    }
  }
  return worst;
}

/// Intrinsics fix the camera frame only up to a small rotation that images
/// cannot see: (1) the OCam affine has an exact roll gauge — rotating the frame
/// about the optical axis by φ maps [c d; e 1] to [c d; e 1]·R(φ)/(cos φ − e sin φ)
/// (polynomial rescaled) with every board pose rotated back; (2) a shift of the
/// centre is nearly a tilt of the frame (told apart only by the distortion's
/// curvature, so noise moves both together). Any such rotation is absorbed by
/// the camera's extrinsics (hand–eye) downstream, so models are compared after
/// the best rotation of the camera frame (Gauss–Newton on a 3° ray grid), then
/// measured on the dense 0.5° grid. Returns the max difference; `angle_out`
/// gets the aligning rotation's angle (radians).
inline double aligned_difference(const OCamCamera& truth, const OCamCamera& est, double max_angle,
                          double* angle_out = nullptr) {
  std::vector<Vec3> rays;
  std::vector<Vec2> target;
  for (double a = 0; a <= max_angle; a += deg_to_rad(3.0))
    for (double phi = 0; phi < 2 * kPi; phi += deg_to_rad(6.0)) {
      rays.emplace_back(std::sin(a) * std::cos(phi), std::sin(a) * std::sin(phi), std::cos(a));
      target.push_back(*project_direct(truth, rays.back()));
    }
  auto rot = [](const Vec3& w) {
    return w.norm() > 0 ? Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix() : Mat3::Identity();
  };
  Vec3 w = Vec3::Zero();
  for (int it = 0; it < 8; ++it) {
    Eigen::Matrix3d JtJ = Eigen::Matrix3d::Zero();
    Vec3 Jtr = Vec3::Zero();
    const Mat3 R = rot(w);
    for (size_t i = 0; i < rays.size(); ++i) {
      const auto p0 = est.project(R * rays[i]);
      if (!p0) continue;
      Eigen::Matrix<double, 2, 3> J;
      for (int k = 0; k < 3; ++k) {
        Vec3 dw = w;
        dw[k] += 1e-7;
        J.col(k) = (*est.project(rot(dw) * rays[i]) - *p0) / 1e-7;
      }
      JtJ += J.transpose() * J;
      Jtr += J.transpose() * (*p0 - target[i]);
    }
    w -= JtJ.ldlt().solve(Jtr);
  }
  if (angle_out) *angle_out = w.norm();
  return max_projection_difference(truth, est, max_angle, rot(w));
}

}  // namespace egocap::test
