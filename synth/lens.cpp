#include "synth/lens.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>

#include "core/error.h"
#include "core/ocam_polynomial.h"

namespace egocap::synth {
namespace {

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

}  // namespace

double fisheye_lens_radius_px(const FisheyeLensOptions& options, double alpha_rad) {
  return focal_px(options) * lens_shape(alpha_rad);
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

  // Inverse polynomial: findinvpoly's fit to the inverse of the fitted pol, the
  // one a calibration of this lens would save (core/ocam_polynomial.h).
  fit_inverse_polynomial(cam, o.fit_max_angle_rad, o.invpol_tolerance_px, 24);
  cam.derive_valid_fov();
  return cam;
}

}  // namespace egocap::synth
