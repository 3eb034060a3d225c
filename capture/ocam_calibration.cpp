#include "capture/ocam_calibration.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>

#include <Eigen/Dense>
#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <fmt/format.h>

#include "core/error.h"
#include "core/ocam_polynomial.h"

namespace egocap::capture {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// ------------------------------------------------------------ linear step --

/// One board with the centre fixed: H up to scale, r31 r32, the a0 sign.
struct LinearBoard {
  bool ok = false;
  std::string why;
  double r11 = 0, r12 = 0, r21 = 0, r22 = 0, r31 = 0, r32 = 0, t1 = 0, t2 = 0;  // metric (÷ κ)
  double tilt_rad = 0;  ///< angle between the board normal and the optical axis
};

struct Centred {
  std::vector<double> x, y, X, Y, rho;
};

Centred centre_points(const BoardObservation& o, double xc, double yc) {
  Centred c;
  const size_t n = o.corners_px.size();
  c.x.resize(n); c.y.resize(n); c.X.resize(n); c.Y.resize(n); c.rho.resize(n);
  for (size_t i = 0; i < n; ++i) {
    c.x[i] = o.corners_px[i].y() - xc;  // row
    c.y[i] = o.corners_px[i].x() - yc;  // column
    c.X[i] = o.points_in_board[i].x();
    c.Y[i] = o.points_in_board[i].y();
    c.rho[i] = std::hypot(c.x[i], c.y[i]);
  }
  return c;
}

/// Solves the stacked cross-product equations for (b0, b2..bN, t3 per board);
/// polynomial in the scaled radius ρ/s. Returns false when rank deficient.
///
/// The same least-squares problem as OCamCalib's one stacked system, solved
/// by eliminating each board's t3 (it appears only in that board's rows): for
/// fixed coefficients b the best t3_k = u_kᵀ(r_k − P_k b) / |u_k|², so b
/// minimises Σ_k |Π_k (P_k b − r_k)|² with Π_k = I − u_k u_kᵀ / |u_k|², a QR of
/// (rows × degree) instead of (rows × (degree + boards)). On 40 boards of 160
/// corners that was a dense 13 000 × 44 QR, allocated and copied at each of
/// the centre search's few hundred calls: most of a calibration's time.
bool solve_polynomial(const std::vector<const Centred*>& pts, const std::vector<const LinearBoard*>& boards,
                      int degree, double s, std::vector<double>* pol, std::vector<double>* t3) {
  const int np = degree;  // a0, a2..aN
  const int nb = static_cast<int>(boards.size());
  int rows = 0;
  for (const auto* p : pts) rows += 2 * static_cast<int>(p->x.size());
  Eigen::MatrixXd P(rows, np);  // the coefficients' columns, board after board
  Eigen::VectorXd u(rows), rhs(rows);  // each board's t3 column (its rows only) and the right-hand side
  std::vector<int> first_row(static_cast<size_t>(nb) + 1, 0);
  int r = 0;
  for (int k = 0; k < nb; ++k) {
    const Centred& c = *pts[k];
    const LinearBoard& b = *boards[k];
    first_row[static_cast<size_t>(k)] = r;
    for (size_t i = 0; i < c.x.size(); ++i) {
      const double A = b.r21 * c.X[i] + b.r22 * c.Y[i] + b.t2;
      const double B = b.r31 * c.X[i] + b.r32 * c.Y[i];
      const double C = b.r11 * c.X[i] + b.r12 * c.Y[i] + b.t1;
      const double rs = c.rho[i] / s;
      // f(ρ) columns: 1, (ρ/s)², …, (ρ/s)^N
      double pw = rs * rs;
      P(r, 0) = A;
      P(r + 1, 0) = C;
      for (int j = 1; j < np; ++j) {
        P(r, j) = A * pw;
        P(r + 1, j) = C * pw;
        pw *= rs;
      }
      u(r) = -c.y[i];
      u(r + 1) = -c.x[i];
      rhs(r) = c.y[i] * B;
      rhs(r + 1) = c.x[i] * B;
      r += 2;
    }
  }
  first_row[static_cast<size_t>(nb)] = r;
  // Project each board's rows off its t3 column (the Schur complement of t3).
  Eigen::MatrixXd Pt = P;
  Eigen::VectorXd rt = rhs;
  std::vector<double> uu(static_cast<size_t>(nb));
  for (int k = 0; k < nb; ++k) {
    const int r0 = first_row[static_cast<size_t>(k)], n = first_row[static_cast<size_t>(k) + 1] - r0;
    const auto uk = u.segment(r0, n);
    uu[static_cast<size_t>(k)] = uk.squaredNorm();
    if (!(uu[static_cast<size_t>(k)] > 0)) return false;  // t3 undetermined: rank deficient
    const Eigen::RowVectorXd uP = uk.transpose() * P.middleRows(r0, n);
    Pt.middleRows(r0, n) -= uk * uP / uu[static_cast<size_t>(k)];
    rt.segment(r0, n) -= uk * (uk.dot(rhs.segment(r0, n)) / uu[static_cast<size_t>(k)]);
  }
  Eigen::VectorXd scale = Pt.colwise().norm().transpose();
  for (int j = 0; j < np; ++j) {
    if (!(scale(j) > 0)) return false;
    Pt.col(j) /= scale(j);
  }
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(Pt);
  qr.setThreshold(1e-10);
  if (qr.rank() < np) return false;
  const Eigen::VectorXd coef = qr.solve(rt).cwiseQuotient(scale);
  if (!coef.allFinite()) return false;
  pol->assign(coef.data(), coef.data() + np);
  t3->resize(static_cast<size_t>(nb));
  for (int k = 0; k < nb; ++k) {
    const int r0 = first_row[static_cast<size_t>(k)], n = first_row[static_cast<size_t>(k) + 1] - r0;
    const auto uk = u.segment(r0, n);
    (*t3)[static_cast<size_t>(k)] = uk.dot(rhs.segment(r0, n) - P.middleRows(r0, n) * coef) / uu[static_cast<size_t>(k)];
    if (!std::isfinite((*t3)[static_cast<size_t>(k)])) return false;
  }
  return true;
}

LinearBoard linear_board(const Centred& c, double s) {
  LinearBoard b;
  const int n = static_cast<int>(c.x.size());
  Eigen::MatrixXd M(n, 6);
  for (int i = 0; i < n; ++i)
    M.row(i) << -c.y[i] * c.X[i], -c.y[i] * c.Y[i], c.x[i] * c.X[i], c.x[i] * c.Y[i], -c.y[i], c.x[i];
  // Column scaling keeps pixel·metre and pixel columns comparable.
  Eigen::VectorXd scale = M.colwise().norm().transpose();
  for (int j = 0; j < 6; ++j) {
    if (!(scale(j) > 0)) { b.why = "board points degenerate (a zero column)"; return b; }
    M.col(j) /= scale(j);
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(M, Eigen::ComputeThinV);
  const auto sv = svd.singularValues();
  if (!(sv(4) > 1e-9 * sv(0))) { b.why = "board points degenerate (collinear corners?)"; return b; }
  Eigen::VectorXd h = svd.matrixV().col(5).cwiseQuotient(scale);
  // (x, y) must point along (v1, v2) = (r11 X + r12 Y + t1, r21 X + r22 Y + t2).
  double dot = 0;
  for (int i = 0; i < n; ++i)
    dot += c.x[i] * (h(0) * c.X[i] + h(1) * c.Y[i] + h(4)) + c.y[i] * (h(2) * c.X[i] + h(3) * c.Y[i] + h(5));
  if (dot < 0) h = -h;
  const double r11 = h(0), r12 = h(1), r21 = h(2), r22 = h(3);
  // |r1| = |r2|, r1·r2 = 0  →  r31² − r32² = A, r31 r32 = B.
  const double A = (r12 * r12 + r22 * r22) - (r11 * r11 + r21 * r21);
  const double B = -(r11 * r12 + r21 * r22);
  const double root = std::sqrt(A * A + 4 * B * B);
  double r31 = std::sqrt(std::max(0.0, (A + root) / 2));
  double r32 = std::sqrt(std::max(0.0, (-A + root) / 2));
  if (B < 0) r32 = -r32;
  const double kappa = std::sqrt(r11 * r11 + r21 * r21 + r31 * r31);
  if (!(kappa > 0)) { b.why = "board pose has zero scale"; return b; }
  b.r11 = r11 / kappa; b.r12 = r12 / kappa; b.r21 = r21 / kappa; b.r22 = r22 / kappa;
  b.r31 = r31 / kappa; b.r32 = r32 / kappa; b.t1 = h(4) / kappa; b.t2 = h(5) / kappa;
  // The ± (r31, r32) pair gives exactly negated (a, t3) for one board: pick a0 < 0
  // (OCamCalib: points in front have z < 0) from a quadratic single-board solve.
  std::vector<double> pol, t3;
  b.ok = true;
  if (solve_polynomial({&c}, {&b}, 2, s, &pol, &t3) && pol[0] > 0) {
    b.r31 = -b.r31;
    b.r32 = -b.r32;
  }
  const Vec3 r1(b.r11, b.r21, b.r31), r2(b.r12, b.r22, b.r32);
  const Vec3 normal = r1.cross(r2).normalized();
  b.tilt_rad = std::acos(std::min(1.0, std::abs(normal.z())));
  return b;
}

/// Native pose (q = R P + t) from the linear quantities; R orthonormalised.
Rigid3 native_pose(const LinearBoard& b, double t3) {
  const Vec3 r1(b.r11, b.r21, b.r31), r2(b.r12, b.r22, b.r32);
  Mat3 R;
  R.col(0) = r1;
  R.col(1) = r2;
  R.col(2) = r1.cross(r2);
  Eigen::JacobiSVD<Mat3> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 Ro = svd.matrixU() * svd.matrixV().transpose();
  if (Ro.determinant() < 0) {
    Mat3 U = svd.matrixU();
    U.col(2) = -U.col(2);
    Ro = U * svd.matrixV().transpose();
  }
  return Rigid3(Ro, Vec3(b.t1, b.t2, t3));
}

struct Observed {
  const BoardObservation* obs = nullptr;
  size_t index = 0;  // into the report's images
};

struct LinearEstimate {
  bool ok = false;
  OCamCamera cam;
  std::vector<Rigid3> native_from_board;  // per used board
  std::vector<bool> projects;             // per used board: all its corners project
  int num_failed = 0;                     // boards whose corners do not all project
  double rms_px = kInf;                   // over the boards that project

  /// Fewer boards that fail to project first, then the lower RMS.
  bool better_than(const LinearEstimate& o) const {
    if (!ok) return false;
    if (!o.ok) return true;
    if (num_failed != o.num_failed) return num_failed < o.num_failed;
    return rms_px < o.rms_px;
  }
};

/// Per-board squared residuals (2-D) of native poses through the direct polynomial.
bool board_residuals(const OCamCamera& cam, const BoardObservation& o, const Rigid3& native_from_board,
                     std::vector<double>* sq) {
  sq->clear();
  const double limit = ocam_rho_limit_px(cam.width, cam.height);
  for (size_t i = 0; i < o.corners_px.size(); ++i) {
    const Vec3 q = native_from_board * o.points_in_board[i];
    const Vec2 obs(o.corners_px[i].y(), o.corners_px[i].x());  // (row, col)
    const double guess = std::hypot(obs.x() - cam.xc, obs.y() - cam.yc);
    Vec2 rc;
    if (!project_native_direct(cam, q, guess, limit, &rc)) return false;
    sq->push_back((rc - obs).squaredNorm());
  }
  return true;
}

LinearEstimate linear_estimate(const std::vector<Observed>& used, double xc, double yc, int width, int height,
                               int degree, double s, std::vector<LinearBoard>* boards_out = nullptr) {
  LinearEstimate est;
  std::vector<Centred> pts;
  std::vector<LinearBoard> boards;
  pts.reserve(used.size());
  for (const auto& u : used) {
    pts.push_back(centre_points(*u.obs, xc, yc));
    boards.push_back(linear_board(pts.back(), s));
  }
  if (boards_out) *boards_out = boards;
  std::vector<const Centred*> pp;
  std::vector<const LinearBoard*> bp;
  for (size_t k = 0; k < boards.size(); ++k) {
    if (!boards[k].ok) return est;
    pp.push_back(&pts[k]);
    bp.push_back(&boards[k]);
  }
  std::vector<double> b, t3;
  if (!solve_polynomial(pp, bp, degree, s, &b, &t3)) return est;
  if (!(b[0] < 0)) return est;
  est.cam.width = width;
  est.cam.height = height;
  est.cam.xc = xc;
  est.cam.yc = yc;
  est.cam.pol.assign(degree + 1, 0.0);
  est.cam.pol[0] = b[0];
  for (int j = 1; j < degree; ++j) est.cam.pol[j + 1] = b[j] / std::pow(s, j + 1);
  double sum = 0;
  size_t count = 0;
  std::vector<double> sq;
  for (size_t k = 0; k < boards.size(); ++k) {
    est.native_from_board.push_back(native_pose(boards[k], t3[k]));
    const bool projects = board_residuals(est.cam, *used[k].obs, est.native_from_board.back(), &sq);
    est.projects.push_back(projects);
    if (!projects) {
      ++est.num_failed;
      continue;
    }
    sum = std::accumulate(sq.begin(), sq.end(), sum);
    count += sq.size();
  }
  if (count == 0) return est;
  est.rms_px = std::sqrt(sum / static_cast<double>(count));
  est.ok = std::isfinite(est.rms_px);
  return est;
}

// -------------------------------------------------------- nonlinear step --

template <typename T>
double scalar_value(const T& x) {
  if constexpr (std::is_same_v<T, double>) return x;
  else return x.a;
}

/// Reprojection residual (pixels) of one corner through the direct polynomial.
/// pol holds (b0, b2..bN) for f(ρ) = Σ b_j (ρ/s)^j; centre (xc, yc); affine (c, d, e);
/// pose (angle-axis, translation) native_from_board.
template <int K>
struct DirectReprojection {
  Vec2 uv;
  Vec3 P;
  double s;
  double rho_guess;
  double rho_limit;

  template <typename T>
  bool operator()(const T* pol, const T* centre, const T* affine, const T* pose, T* residual) const {
    const T p[3] = {T(P.x()), T(P.y()), T(P.z())};
    T q[3];
    ceres::AngleAxisRotatePoint(pose, p, q);
    q[0] += pose[3];
    q[1] += pose[4];
    q[2] += pose[5];
    const T n = ceres::sqrt(q[0] * q[0] + q[1] * q[1]);
    T coeffs[K + 1];
    coeffs[0] = pol[0];
    coeffs[1] = T(0);
    for (int j = 1; j < K; ++j) coeffs[j + 1] = pol[j];
    // Root in double: h(r) = F(r)·n − z·s·r, r = ρ/s.
    std::vector<double> fd(K + 1);
    for (int j = 0; j <= K; ++j) fd[j] = scalar_value(coeffs[j]);
    const double nd = scalar_value(n), zd = scalar_value(q[2]);
    if (!(nd > 1e-12)) return false;
    double r0 = 0;
    if (!pol_radius_of_ray(fd, nd, zd * s, rho_guess / s, rho_limit / s, &r0)) return false;
    // One Newton step in T: value stays r0 (h(r0) = 0), derivative = −h_p / h_r.
    T r(r0);
    T dF;
    const T F = horner(coeffs, K + 1, r, &dF);
    const T h = F * n - q[2] * s * r;
    const T dh = dF * n - q[2] * s;
    r = r - h / dh;
    const T rho_over_n = r * s / n;
    const T x = q[0] * rho_over_n, y = q[1] * rho_over_n;
    const T row = affine[0] * x + affine[1] * y + centre[0];
    const T col = affine[2] * x + y + centre[1];
    residual[0] = col - uv.x();
    residual[1] = row - uv.y();
    return true;
  }
};

template <int K>
ceres::CostFunction* make_cost(const DirectReprojection<K>& f) {
  return new ceres::AutoDiffCostFunction<DirectReprojection<K>, 2, K, 2, 3, 6>(new DirectReprojection<K>(f));
}

ceres::CostFunction* make_cost(int K, const Vec2& uv, const Vec3& P, double s, double guess, double limit) {
  switch (K) {
#define EGOCAP_OCAM_CASE(k) \
  case k: return make_cost<k>(DirectReprojection<k>{uv, P, s, guess, limit});
    EGOCAP_OCAM_CASE(2)
    EGOCAP_OCAM_CASE(3)
    EGOCAP_OCAM_CASE(4)
    EGOCAP_OCAM_CASE(5)
    EGOCAP_OCAM_CASE(6)
    EGOCAP_OCAM_CASE(7)
    EGOCAP_OCAM_CASE(8)
#undef EGOCAP_OCAM_CASE
    default: return nullptr;
  }
}

struct Refined {
  bool converged = false;
  int iterations = 0;
  std::string message;
};

Refined refine(OCamCamera& cam, std::vector<Rigid3>& native_from_board, const std::vector<Observed>& used,
               double s, const OCamCalibrationOptions& opt) {
  const int K = static_cast<int>(cam.pol.size()) - 1;  // a0, a2..aN
  std::vector<double> pol(K);
  pol[0] = cam.pol[0];
  for (int j = 1; j < K; ++j) pol[j] = cam.pol[j + 1] * std::pow(s, j + 1);
  double centre[2] = {cam.xc, cam.yc};
  double affine[3] = {cam.c, cam.d, cam.e};
  std::vector<std::array<double, 6>> poses(used.size());
  for (size_t k = 0; k < used.size(); ++k) {
    const Vec3 aa = native_from_board[k].rotation_vector();
    const Vec3& t = native_from_board[k].translation;
    poses[k] = {aa.x(), aa.y(), aa.z(), t.x(), t.y(), t.z()};
  }
  ceres::Problem::Options popt;
  popt.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(popt);
  ceres::HuberLoss loss(opt.huber_px);
  const double limit = ocam_rho_limit_px(cam.width, cam.height);
  for (size_t k = 0; k < used.size(); ++k) {
    const BoardObservation& o = *used[k].obs;
    for (size_t i = 0; i < o.corners_px.size(); ++i) {
      const Vec2& uv = o.corners_px[i];
      const double guess = std::hypot(uv.y() - cam.xc, uv.x() - cam.yc);
      problem.AddResidualBlock(make_cost(K, uv, o.points_in_board[i], s, guess, limit), &loss, pol.data(), centre,
                               affine, poses[k].data());
    }
  }
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_SCHUR;
  auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
  for (auto& p : poses) ordering->AddElementToGroup(p.data(), 0);
  ordering->AddElementToGroup(pol.data(), 1);
  ordering->AddElementToGroup(centre, 1);
  ordering->AddElementToGroup(affine, 1);
  so.linear_solver_ordering = ordering;
  so.max_num_iterations = opt.max_iterations;
  so.num_threads = opt.num_threads;
  so.function_tolerance = 1e-12;
  so.gradient_tolerance = 1e-14;
  so.parameter_tolerance = 1e-12;
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  Refined out;
  out.iterations = static_cast<int>(summary.iterations.size());
  out.converged = summary.termination_type == ceres::CONVERGENCE;
  out.message = summary.message;
  if (summary.termination_type == ceres::FAILURE || !summary.IsSolutionUsable()) return out;
  cam.pol[0] = pol[0];
  for (int j = 1; j < K; ++j) cam.pol[j + 1] = pol[j] / std::pow(s, j + 1);
  cam.xc = centre[0];
  cam.yc = centre[1];
  cam.c = affine[0];
  cam.d = affine[1];
  cam.e = affine[2];
  for (size_t k = 0; k < used.size(); ++k)
    native_from_board[k] = Rigid3::from_rotation_vector(Vec3(poses[k][0], poses[k][1], poses[k][2]),
                                                        Vec3(poses[k][3], poses[k][4], poses[k][5]));
  return out;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

}  // namespace

// ------------------------------------------------------------- public API --

void OCamCalibrationOptions::validate(const std::string& where) const {
  if (pol_degree < 2 || pol_degree > 8) throw_input_error(where, "pol_degree: expected 2..8, got {}", pol_degree);
  if (min_images < 2) throw_input_error(where, "min_images: expected >= 2, got {}", min_images);
  if (min_corners < 6) throw_input_error(where, "min_corners: expected >= 6, got {}", min_corners);
  if (!(min_tilt_deg >= 0 && min_tilt_deg < 90)) throw_input_error(where, "min_tilt_deg: expected [0, 90), got {}", min_tilt_deg);
  if (center_grid < 2) throw_input_error(where, "center_grid: expected >= 2, got {}", center_grid);
  if (center_rounds < 0) throw_input_error(where, "center_rounds: expected >= 0, got {}", center_rounds);
  if (!(huber_px > 0)) throw_input_error(where, "huber_px: expected > 0, got {}", huber_px);
  if (max_iterations < 1) throw_input_error(where, "max_iterations: expected >= 1, got {}", max_iterations);
  if (num_threads < 1) throw_input_error(where, "num_threads: expected >= 1, got {}", num_threads);
  if (!(outlier_factor > 1)) throw_input_error(where, "outlier_factor: expected > 1, got {}", outlier_factor);
  if (!(invpol_max_error_px > 0)) throw_input_error(where, "invpol_max_error_px: expected > 0, got {}", invpol_max_error_px);
  if (invpol_max_degree < 1 || invpol_max_degree > 40)
    throw_input_error(where, "invpol_max_degree: expected 1..40, got {}", invpol_max_degree);
  if (!(fov_margin_rad >= 0)) throw_input_error(where, "fov_margin_rad: expected >= 0, got {}", fov_margin_rad);
}

OCamCalibrationResult calibrate_ocam(const std::vector<BoardObservation>& observations, int width, int height,
                                     const OCamCalibrationOptions& opt) {
  const auto t_start = std::chrono::steady_clock::now();
  opt.validate();
  if (width <= 0 || height <= 0)
    throw_input_error("fisheye calibration", "image size: expected positive width and height, got {}x{}", width,
                      height);
  OCamCalibrationResult result;
  std::vector<Observed> used;
  for (size_t k = 0; k < observations.size(); ++k) {
    const BoardObservation& o = observations[k];
    const std::string name = o.image_name.empty() ? fmt::format("image {}", k) : o.image_name;
    if (o.corners_px.size() != o.points_in_board.size())
      throw_input_error(name, "{} corners but {} board points: every corner needs its board point",
                        o.corners_px.size(), o.points_in_board.size());
    for (size_t i = 0; i < o.corners_px.size(); ++i) {
      if (!o.corners_px[i].allFinite() || !o.points_in_board[i].allFinite())
        throw_input_error(name, "corner {}: non-finite coordinates", i);
      if (std::abs(o.points_in_board[i].z()) > 1e-9)
        throw_input_error(name, "board point {}: z = {} m, expected a planar board (z = 0)", i,
                          o.points_in_board[i].z());
    }
    OCamImageResult ir;
    ir.image_name = name;
    ir.num_corners = static_cast<int>(o.corners_px.size());
    if (ir.num_corners < opt.min_corners) {
      ir.rejection = "too few corners";
      ir.detail = fmt::format("{} corners, need at least {}", ir.num_corners, opt.min_corners);
    } else {
      used.push_back({&o, result.images.size()});
    }
    result.images.push_back(ir);
  }

  auto require_enough = [&](const char* stage) {
    if (static_cast<int>(used.size()) >= opt.min_images) return;
    std::string reasons;
    for (const auto& ir : result.images)
      if (!ir.rejection.empty()) reasons += fmt::format("; {}: {} ({})", ir.image_name, ir.rejection, ir.detail);
    throw_input_error("fisheye calibration",
                      "{} usable image(s) of {} {}, need at least {}: add views where the board is detected with "
                      ">= {} corners, tilted and spread over the field of view{}",
                      used.size(), observations.size(), stage, opt.min_images, opt.min_corners, reasons);
  };
  require_enough("with enough corners");

  const double s = 0.5 * std::max(width, height);  // radius scale for the polynomial's conditioning
  const int degree = opt.pol_degree;

  // Degenerate views: the linear system is rank deficient when every board is
  // fronto-parallel (r31 = r32 = 0: the polynomial's scale trades off with t3).
  double xc = (height - 1) / 2.0, yc = (width - 1) / 2.0;
  {
    std::vector<LinearBoard> boards;
    linear_estimate(used, xc, yc, width, height, degree, s, &boards);
    double max_tilt = 0;
    for (size_t k = 0; k < boards.size(); ++k) {
      if (boards[k].ok) max_tilt = std::max(max_tilt, boards[k].tilt_rad);
    }
    std::vector<Observed> keep;
    for (size_t k = 0; k < boards.size(); ++k) {
      if (boards[k].ok) { keep.push_back(used[k]); continue; }
      auto& ir = result.images[used[k].index];
      ir.rejection = "failed to converge";
      ir.detail = "linear pose estimate failed: " + boards[k].why;
    }
    used = keep;
    require_enough("with a linear pose estimate");
    if (rad_to_deg(max_tilt) < opt.min_tilt_deg)
      throw_input_error("fisheye calibration",
                        "degenerate views: all {} boards are nearly fronto-parallel (largest tilt {:.1f} deg, need "
                        "> {:.0f} deg); the linear system is rank deficient (focal scale and board distance trade "
                        "off): add views with the board tilted by 20-60 deg about different axes",
                        used.size(), rad_to_deg(max_tilt), opt.min_tilt_deg);
  }

  // Centre search (findcenter.m): a grid over half the image, halved each round.
  LinearEstimate best = linear_estimate(used, xc, yc, width, height, degree, s);
  double reg_rows = height / 2.0, reg_cols = width / 2.0;
  for (int round = 0; round < opt.center_rounds; ++round) {
    const double cr = xc, cc = yc;
    for (int i = 0; i < opt.center_grid; ++i) {
      for (int j = 0; j < opt.center_grid; ++j) {
        const double r = cr - reg_rows / 2 + reg_rows * i / (opt.center_grid - 1);
        const double c = cc - reg_cols / 2 + reg_cols * j / (opt.center_grid - 1);
        LinearEstimate e = linear_estimate(used, r, c, width, height, degree, s);
        if (e.better_than(best)) {
          best = std::move(e);
          xc = r;
          yc = c;
        }
      }
    }
    reg_rows /= 2;
    reg_cols /= 2;
  }
  if (!best.ok)
    throw JobError("fisheye calibration: the linear estimate failed for every distortion centre tried (no "
                   "solution with a0 < 0 whose points all project): check the board's corner order and size");
  result.linear_rms_px = best.rms_px;
  OCamCamera cam = best.cam;
  std::vector<Rigid3> poses;
  {
    std::vector<Observed> keep;
    for (size_t k = 0; k < used.size(); ++k) {
      if (best.projects[k]) {
        keep.push_back(used[k]);
        poses.push_back(best.native_from_board[k]);
        continue;
      }
      auto& ir = result.images[used[k].index];
      ir.rejection = "failed to converge";
      ir.detail = "its corners do not project through the linear estimate (wrong corner order?)";
    }
    used = keep;
    require_enough("after the linear estimate");
  }

  // Nonlinear refinement with outlier images removed.
  if (opt.refine) {
    for (int pass = 0; pass < 4; ++pass) {
      const Refined rf = refine(cam, poses, used, s, opt);
      result.refinement_iterations += rf.iterations;
      result.refinement_converged = rf.converged;
      if (rf.iterations == 0 && !rf.converged)
        throw JobError("fisheye calibration: refinement failed: " + rf.message);
      std::vector<double> rms(used.size());
      std::vector<double> sq;
      for (size_t k = 0; k < used.size(); ++k) {
        if (!board_residuals(cam, *used[k].obs, poses[k], &sq)) { rms[k] = kInf; continue; }
        rms[k] = std::sqrt(std::accumulate(sq.begin(), sq.end(), 0.0) / sq.size());
      }
      const double threshold = std::max(opt.outlier_factor * median(rms), opt.outlier_min_rms_px);
      std::vector<Observed> keep;
      std::vector<Rigid3> keep_poses;
      for (size_t k = 0; k < used.size(); ++k) {
        if (rms[k] <= threshold) {
          keep.push_back(used[k]);
          keep_poses.push_back(poses[k]);
          continue;
        }
        auto& ir = result.images[used[k].index];
        ir.rejection = std::isfinite(rms[k]) ? "outlier" : "failed to converge";
        ir.detail = std::isfinite(rms[k])
                        ? fmt::format("RMS {:.3f} px > {:.3f} px ({}x the median image RMS)", rms[k], threshold,
                                      opt.outlier_factor)
                        : std::string("corners do not project through the refined model");
      }
      if (keep.size() == used.size()) break;
      used = keep;
      poses = keep_poses;
      require_enough("after removing outlier images");
    }
  }

  // Observed field of view and the report per image (through OpenCV frame poses).
  const Mat3& swap = native_opencv_swap();
  double observed = 0;
  for (size_t k = 0; k < used.size(); ++k) {
    const BoardObservation& o = *used[k].obs;
    auto& ir = result.images[used[k].index];
    ir.used = true;
    ir.cam_from_board = Rigid3(swap * poses[k].rotation_matrix(), swap * poses[k].translation);
    for (const Vec3& P : o.points_in_board) {
      const Vec3 p = ir.cam_from_board * P;
      const double angle = std::atan2(std::hypot(p.x(), p.y()), p.z());
      ir.max_angle_rad = std::max(ir.max_angle_rad, angle);
    }
    observed = std::max(observed, ir.max_angle_rad);
  }
  result.observed_max_angle_rad = observed;

  // Valid field of view and the inverse polynomial.
  const double half_diagonal = std::hypot(width / 2.0, height / 2.0);
  const double monotone = pol_monotone_max_angle_rad(cam, half_diagonal);
  if (monotone < observed)
    throw JobError(fmt::format("fisheye calibration: the fitted direct polynomial is one-to-one only up to {:.1f} "
                               "deg from the axis but corners were seen at {:.1f} deg; try another pol_degree",
                               rad_to_deg(monotone), rad_to_deg(observed)));
  const double valid = std::min(observed + opt.fov_margin_rad, monotone);
  result.invpol_max_error_px = fit_inverse_polynomial(cam, valid, opt.invpol_max_error_px, opt.invpol_max_degree);
  result.invpol_degree = static_cast<int>(cam.invpol.size()) - 1;
  result.valid_max_angle_rad = cam.max_angle_rad;

  // Residuals as a user of the saved model gets them: core's world2cam via invpol.
  double sum = 0, maxe = 0;
  int count = 0;
  for (const auto& u : used) {
    auto& ir = result.images[u.index];
    double isum = 0;
    for (size_t i = 0; i < u.obs->corners_px.size(); ++i) {
      const Vec3 p = ir.cam_from_board * u.obs->points_in_board[i];
      auto uv = cam.project(p);
      if (!uv) uv = project_direct(cam, p);
      const double e2 = uv ? (*uv - u.obs->corners_px[i]).squaredNorm() : kInf;
      isum += e2;
      ir.max_error_px = std::max(ir.max_error_px, std::sqrt(e2));
    }
    ir.rms_px = std::sqrt(isum / u.obs->corners_px.size());
    sum += isum;
    count += static_cast<int>(u.obs->corners_px.size());
    maxe = std::max(maxe, ir.max_error_px);
  }
  result.num_used_images = static_cast<int>(used.size());
  result.num_points = count;
  result.rms_px = std::sqrt(sum / count);
  result.rms_per_axis_px = result.rms_px / std::sqrt(2.0);
  result.max_error_px = maxe;
  result.solve_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  result.camera = std::move(cam);
  return result;
}

nlohmann::json OCamCalibrationResult::to_json() const {
  nlohmann::json imgs = nlohmann::json::array();
  for (const auto& ir : images) {
    nlohmann::json j = {{"image", ir.image_name}, {"num_corners", ir.num_corners}, {"used", ir.used}};
    if (ir.used) {
      j["rms_px"] = ir.rms_px;
      j["max_error_px"] = ir.max_error_px;
      j["max_angle_deg"] = rad_to_deg(ir.max_angle_rad);
      const Vec3 rv = ir.cam_from_board.rotation_vector();
      j["cam_from_board"] = {{"rotation_vector_rad", {rv.x(), rv.y(), rv.z()}},
                             {"translation_m",
                              {ir.cam_from_board.translation.x(), ir.cam_from_board.translation.y(),
                               ir.cam_from_board.translation.z()}}};
    } else {
      j["rejection"] = ir.rejection;
      j["detail"] = ir.detail;
    }
    imgs.push_back(j);
  }
  return {{"format", "egocap-fisheye-calibration-report"},
          {"version", 1},
          {"num_images", images.size()},
          {"num_used_images", num_used_images},
          {"num_points", num_points},
          {"linear_rms_px", linear_rms_px},
          {"rms_px", rms_px},
          {"rms_per_axis_px", rms_per_axis_px},
          {"max_error_px", max_error_px},
          {"observed_max_angle_deg", rad_to_deg(observed_max_angle_rad)},
          {"valid_max_angle_deg", rad_to_deg(valid_max_angle_rad)},
          {"invpol_degree", invpol_degree},
          {"invpol_max_error_px", invpol_max_error_px},
          {"refinement_iterations", refinement_iterations},
          {"refinement_converged", refinement_converged},
          {"solve_time_s", solve_time_s},
          {"images", imgs}};
}

std::string OCamCalibrationResult::brief() const {
  int rejected = 0;
  for (const auto& ir : images) rejected += ir.used ? 0 : 1;
  return fmt::format(
      "fisheye calibration: {} of {} images used ({} rejected), {} corners; RMS {:.3f} px (linear {:.3f} px), max "
      "{:.3f} px; observed field of view {:.1f} deg from the axis, valid to {:.1f} deg; inverse polynomial degree {} "
      "(max error {:.4f} px)",
      num_used_images, images.size(), rejected, num_points, rms_px, linear_rms_px, max_error_px,
      rad_to_deg(observed_max_angle_rad), rad_to_deg(valid_max_angle_rad), invpol_degree, invpol_max_error_px);
}

}  // namespace egocap::capture
