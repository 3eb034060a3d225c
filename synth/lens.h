#pragma once
// Synthetic but realistic camera models for the software studio.
//
// Fisheye: an OCamCalib (Scaramuzza) model of a ~180° lens, made the way the
// toolbox makes one. The "physical" lens maps the angle α from the optical
// axis to the image radius ρ (pixels, before the affine map) by a blend of
// equidistant and equisolid projection,
//     ρ(α) = f · (0.7 α + 0.3 · 2 sin(α / 2)),
// with f chosen so that α = 90° (a 180° field of view) lands on the radius
// `circle_diameter_px / 2`. The direct polynomial pol (cam2world, ascending,
// a1 = 0 as the toolbox forces) is fitted by least squares to
// z(ρ) = -ρ / tan α(ρ) over the image circle up to `fit_max_angle_rad`; the
// inverse polynomial invpol (world2cam, ascending in the elevation
// θ = α - π/2) is then fitted to the inverse of the *fitted* pol by core's
// fit_inverse_polynomial (findinvpoly's method: the degree grows until the
// largest error is below `invpol_tolerance_px`, 0.01 px as the toolbox). The centre is off the image centre
// and the affine part (c, d, e) is slightly off identity, as in real files.
// derive_valid_fov() is called on the result.

#include <cstdint>

#include "core/camera.h"

namespace egocap::synth {

struct FisheyeLensOptions {
  int width = 1280;   ///< pixels
  int height = 1024;  ///< pixels
  /// Image-circle diameter of the 180° field of view, pixels (scaled with the image).
  double circle_diameter_px = 1000;
  /// pol and invpol are fitted up to this angle from the optical axis (95°: a 190° lens).
  double fit_max_angle_rad = 95.0 * 3.14159265358979323846 / 180.0;
  int pol_degree = 4;                  ///< toolbox default (a0, 0, a2, a3, a4)
  double invpol_tolerance_px = 0.01;   ///< toolbox findinvpoly tolerance
  Vec2 centre_offset_px = {3.2, -4.1};  ///< (row, column) offset of the centre from the image centre
  double c = 1.0004, d = 0.0003, e = -0.0002;  ///< affine part (c_aff, d, e)
};

/// Fits the OCam model described above. Throws JobError if the fit cannot
/// reach the tolerance (does not happen for the documented defaults).
OCamCamera make_fisheye_lens(const FisheyeLensOptions& options);

/// The physical lens radius ρ(α) (pixels) that make_fisheye_lens approximates.
double fisheye_lens_radius_px(const FisheyeLensOptions& options, double alpha_rad);

}  // namespace egocap::synth
