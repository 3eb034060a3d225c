#include "synth/lens.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>

#include "core/error.h"

namespace egocap::synth {
namespace {

double horner(const std::vector<double>& coeffs, double x) {
  double y = 0;
  for (auto it = coeffs.rbegin(); it != coeffs.rend(); ++it) y = y * x + *it;
  return y;
}

double lens_shape(double alpha) { return 0.7 * alpha + 0.3 * 2.0 * std::sin(alpha / 2.0); }

double focal_px(const FisheyeLensOptions& o) {
  return (o.circle_diameter_px / 2.0) / lens_shape(kPi / 2.0);
}

/// α for a radius ρ on the physical lens (monotone: bisection).
double lens_alpha(const FisheyeLensOptions& o, double rho) {
  double lo = 0, hi = kPi;
  for (int i = 0; i < 100; ++i) {
    const double mid = 0.5 * (lo + hi);
    (fisheye_lens_radius_px(o, mid) < rho ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

/// Elevation θ of the ray the polynomial pol gives at radius ρ.
double pol_theta(const std::vector<double>& pol, double rho) { return std::atan2(horner(pol, rho), rho); }

/// ρ with pol_theta(ρ) = θ, by bisection on [0, rho_max] (θ increases with ρ there).
double pol_inverse(const std::vector<double>& pol, double theta, double rho_max) {
  double lo = 0, hi = rho_max;
  for (int i = 0; i < 100; ++i) {
    const double mid = 0.5 * (lo + hi);
    (pol_theta(pol, mid) < theta ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace

double fisheye_lens_radius_px(const FisheyeLensOptions& options, double alpha_rad) {
  return focal_px(options) * lens_shape(alpha_rad);
}

double invpol_max_error_px(const OCamCamera& cam, double max_angle_rad) {
  // Bracket: the first radius where pol's ray passes the largest angle.
  const double theta_end = max_angle_rad - kPi / 2.0;
  double rho_max = 1.0;
  while (pol_theta(cam.pol, rho_max) < theta_end && rho_max < 4.0 * std::hypot(cam.width, cam.height))
    rho_max += 1.0;
  double worst = 0;
  const int n = 2000;
  for (int i = 0; i <= n; ++i) {
    const double theta = -kPi / 2.0 + max_angle_rad * i / n;
    const double rho = pol_inverse(cam.pol, theta, rho_max);
    worst = std::max(worst, std::abs(horner(cam.invpol, theta) - rho));
  }
  return worst;
}

OCamCamera make_fisheye_lens(const FisheyeLensOptions& o) {
  if (o.width <= 0 || o.height <= 0 || o.circle_diameter_px <= 0 || o.pol_degree < 2)
    throw InputError("fisheye lens: width, height, circle diameter and pol degree must be positive");
  OCamCamera cam;
  cam.width = o.width;
  cam.height = o.height;
  cam.xc = (o.height - 1) / 2.0 + o.centre_offset_px.x();
  cam.yc = (o.width - 1) / 2.0 + o.centre_offset_px.y();
  cam.c = o.c;
  cam.d = o.d;
  cam.e = o.e;

  // Direct polynomial: least squares on z(ρ) = -ρ / tan α(ρ), basis 1, ρ², ρ³, ...
  // in the scaled variable s = ρ / ρ_max (well conditioned), a1 = 0.
  const double rho_max = fisheye_lens_radius_px(o, o.fit_max_angle_rad);
  const int samples = 400;
  const int n_terms = o.pol_degree;  // a0 and a2..a_degree
  Eigen::MatrixXd A(samples, n_terms);
  Eigen::VectorXd b(samples);
  for (int i = 0; i < samples; ++i) {
    const double rho = rho_max * (i + 0.5) / samples;
    const double s = rho / rho_max;
    const double alpha = lens_alpha(o, rho);
    A(i, 0) = 1.0;
    for (int k = 2; k <= o.pol_degree; ++k) A(i, k - 1) = std::pow(s, k);
    b(i) = -rho * std::cos(alpha) / std::sin(alpha);
  }
  const Eigen::VectorXd q = A.colPivHouseholderQr().solve(b);
  cam.pol.assign(o.pol_degree + 1, 0.0);
  cam.pol[0] = q(0);
  for (int k = 2; k <= o.pol_degree; ++k) cam.pol[k] = q(k - 1) / std::pow(rho_max, k);

  // Inverse polynomial in θ (ascending), fitted to the inverse of the fitted pol,
  // in the scaled variable u = θ / (π/2); grow the degree until < tolerance.
  const double theta_max = o.fit_max_angle_rad - kPi / 2.0;
  const int m = 600;
  std::vector<double> thetas(m), rhos(m);
  for (int i = 0; i < m; ++i) {
    thetas[i] = -kPi / 2.0 + (theta_max + kPi / 2.0) * i / (m - 1);
    rhos[i] = pol_inverse(cam.pol, thetas[i], 1.5 * rho_max);
  }
  for (int degree = 3; degree <= 24; ++degree) {
    Eigen::MatrixXd V(m, degree + 1);
    Eigen::VectorXd r(m);
    for (int i = 0; i < m; ++i) {
      const double u = thetas[i] / (kPi / 2.0);
      double p = 1;
      for (int k = 0; k <= degree; ++k, p *= u) V(i, k) = p;
      r(i) = rhos[i];
    }
    const Eigen::VectorXd c = V.colPivHouseholderQr().solve(r);
    std::vector<double> invpol(degree + 1);
    for (int k = 0; k <= degree; ++k) invpol[k] = c(k) / std::pow(kPi / 2.0, k);
    cam.invpol = invpol;
    if (invpol_max_error_px(cam, o.fit_max_angle_rad) < o.invpol_tolerance_px) {
      cam.derive_valid_fov();
      return cam;
    }
  }
  throw JobError("fisheye lens: inverse polynomial did not reach the tolerance");
}

}  // namespace egocap::synth
