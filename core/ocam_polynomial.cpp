#include "core/ocam_polynomial.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Dense>
#include <fmt/format.h>

#include "core/error.h"

namespace egocap {
namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
}  // namespace

const Mat3& native_opencv_swap() {
  static const Mat3 m = (Mat3() << 0, 1, 0, 1, 0, 0, 0, 0, -1).finished();
  return m;
}

bool pol_radius_of_ray(const std::vector<double>& pol, double n, double z, double rho_guess, double rho_limit,
                       double* rho_out) {
  auto h = [&](double r, double* dh) {
    double df = 0;
    const double f = horner(pol, r, &df);
    *dh = df * n - z;
    return f * n - z * r;
  };
  double dh = 0;
  if (!(h(0.0, &dh) < 0.0)) return false;
  double lo = 0.0;
  double hi = rho_guess > 0 ? rho_guess * 1.05 + 1.0 : 1.0;
  while (h(hi, &dh) <= 0.0) {
    lo = hi;
    hi *= 1.5;
    if (hi > rho_limit) return false;
  }
  double r = std::clamp(rho_guess, lo, hi);
  if (!(r > lo && r < hi)) r = 0.5 * (lo + hi);
  for (int it = 0; it < 100; ++it) {
    const double v = h(r, &dh);
    if (v < 0) lo = r; else hi = r;
    double next = (dh != 0.0) ? r - v / dh : 0.5 * (lo + hi);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    const double step = std::abs(next - r);
    r = next;
    if (step < 1e-12 * (1.0 + r) || hi - lo < 1e-12 * (1.0 + r)) break;
  }
  h(r, &dh);
  if (!(dh > 0.0) || !std::isfinite(r)) return false;
  *rho_out = r;
  return true;
}

bool project_native_direct(const OCamCamera& cam, const Vec3& q, double rho_guess, double rho_limit, Vec2* rowcol) {
  const double n = std::hypot(q.x(), q.y());
  if (n < 1e-300) {
    if (!(q.z() < 0)) return false;
    *rowcol = Vec2(cam.xc, cam.yc);
    return true;
  }
  double rho = 0;
  if (!pol_radius_of_ray(cam.pol, n, q.z(), rho_guess, rho_limit, &rho)) return false;
  const double x = q.x() * rho / n, y = q.y() * rho / n;
  *rowcol = Vec2(cam.c * x + cam.d * y + cam.xc, cam.e * x + y + cam.yc);
  return true;
}

std::optional<Vec2> project_direct(const OCamCamera& cam, const Vec3& p_in_cam) {
  const Vec3 q = native_opencv_swap() * p_in_cam;
  const double n = std::hypot(q.x(), q.y());
  const double theta = std::atan2(q.z(), n);
  const double guess = std::max(1.0, std::abs(horner(cam.invpol, theta)));
  Vec2 rc;
  if (!project_native_direct(cam, q, cam.invpol.empty() ? 1.0 : guess, ocam_rho_limit_px(cam.width, cam.height), &rc))
    return std::nullopt;
  return Vec2(rc.y(), rc.x());
}

double pol_monotone_max_angle_rad(const OCamCamera& cam, double rho_limit_px) {
  const double step = 0.25;
  double theta_prev = -kPi / 2;
  for (double rho = step; rho <= rho_limit_px; rho += step) {
    const double theta = pol_elevation_rad(cam.pol, rho);
    if (theta <= theta_prev || theta > kToolboxMaxElevationRad) break;
    theta_prev = theta;
  }
  return theta_prev + kPi / 2;
}

double fit_inverse_polynomial(OCamCamera& cam, double max_angle_rad, double max_error_px, int max_degree) {
  const double theta_max = max_angle_rad - kPi / 2;
  const double limit = ocam_rho_limit_px(cam.width, cam.height);
  // Dense samples of the exact ρ(θ) (root of the direct polynomial); the fit
  // uses every second one, the error is measured on all of them.
  const int num = 4001;
  std::vector<double> theta(num), rho(num);
  double guess = 1.0;
  for (int i = 0; i < num; ++i) {
    theta[i] = -kPi / 2 + (theta_max + kPi / 2) * i / (num - 1);
    if (i == 0) { rho[i] = 0; continue; }
    double r = 0;
    if (!pol_radius_of_ray(cam.pol, std::cos(theta[i]), std::sin(theta[i]), guess, limit, &r) ||
        (i > 1 && !(r > rho[i - 1])))
      throw JobError(fmt::format("inverse polynomial: the direct polynomial is not one-to-one up to {:.2f} deg "
                                 "from the axis (fails at {:.2f} deg)",
                                 rad_to_deg(max_angle_rad), rad_to_deg(theta[i] + kPi / 2)));
    rho[i] = r;
    guess = r;
  }
  double best = kInf;
  for (int deg = 1; deg <= max_degree; ++deg) {
    const int m = (num + 1) / 2;
    Eigen::MatrixXd V(m, deg + 1);
    Eigen::VectorXd y(m);
    for (int i = 0; i < m; ++i) {
      double p = 1;
      for (int j = 0; j <= deg; ++j) {
        V(i, j) = p;
        p *= theta[2 * i];
      }
      y(i) = rho[2 * i];
    }
    Eigen::VectorXd scale = V.colwise().norm().transpose();
    for (int j = 0; j <= deg; ++j) V.col(j) /= scale(j);
    Eigen::VectorXd coef = V.colPivHouseholderQr().solve(y).cwiseQuotient(scale);
    std::vector<double> inv(coef.data(), coef.data() + coef.size());
    double err = 0;
    for (int i = 0; i < num; ++i) err = std::max(err, std::abs(horner(inv, theta[i]) - rho[i]));
    if (err < best) best = err;
    if (err <= max_error_px) {
      cam.invpol = std::move(inv);
      cam.max_angle_rad = max_angle_rad;
      return err;
    }
  }
  throw JobError(fmt::format("inverse polynomial: no degree up to {} fits the direct mapping to {} px over "
                             "{:.2f} deg from the axis (best {:.4f} px)",
                             max_degree, max_error_px, rad_to_deg(max_angle_rad), best));
}

double inverse_polynomial_error_px(const OCamCamera& cam, double max_angle_rad) {
  const double limit = ocam_rho_limit_px(cam.width, cam.height);
  double worst = std::abs(horner(cam.invpol, -kPi / 2));  // the axis: ρ = 0
  double guess = 1.0;
  const int n = 2000;
  for (int i = 1; i <= n; ++i) {
    const double theta = -kPi / 2 + max_angle_rad * i / n;
    double rho = 0;
    if (!pol_radius_of_ray(cam.pol, std::cos(theta), std::sin(theta), guess, limit, &rho)) return kInf;
    worst = std::max(worst, std::abs(horner(cam.invpol, theta) - rho));
    guess = rho;
  }
  return worst;
}

}  // namespace egocap
