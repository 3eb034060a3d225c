#pragma once
// Constants of the Gaussian body's closed-form optical depth and of the
// Gauss–Legendre march over it, shared by the renderer (render.cpp,
// render_integrate.inc), the energy (energy.cpp, energy_march.inc) and the
// exact segment transmittance (transmittance.h). Internal to tracker/.

#include <array>
#include <string>

#include "core/error.h"

namespace egocap::tracker {

inline constexpr double kSqrtHalfPi = 1.25331413731550025121;  // √(π/2)
inline constexpr double kInvSqrt2 = 0.70710678118654752440;
/// |u| beyond which erf(u) is ±1 to 7.5e-7 (erfc(3.5) = 7.4e-7).
inline constexpr double kErfSaturation = 3.5;

// Gauss–Legendre rules on [-1, 1] with n = 2..8 nodes (exact to degree 2n − 1).
struct GlRule {
  int n;
  std::array<double, 8> x, w;
};
inline constexpr std::array<GlRule, 7> kGl = {{
    {2, {-0.57735026918962576451, 0.57735026918962576451}, {1.0, 1.0}},
    {3, {-0.77459666924148337704, 0.0, 0.77459666924148337704}, {5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0}},
    {4, {-0.86113631159405257522, -0.33998104358485626480, 0.33998104358485626480, 0.86113631159405257522},
     {0.34785484513745385737, 0.65214515486254614263, 0.65214515486254614263, 0.34785484513745385737}},
    {5, {-0.90617984593866399280, -0.53846931010568309104, 0.0, 0.53846931010568309104, 0.90617984593866399280},
     {0.23692688505618908751, 0.47862867049936646804, 0.56888888888888888889, 0.47862867049936646804,
      0.23692688505618908751}},
    {6, {-0.93246951420315202781, -0.66120938646626451366, -0.23861918608319690863, 0.23861918608319690863,
         0.66120938646626451366, 0.93246951420315202781},
     {0.17132449237917034504, 0.36076157304813860757, 0.46791393078498044623, 0.46791393078498044623,
      0.36076157304813860757, 0.17132449237917034504}},
    {7, {-0.94910791234275852453, -0.74153118559939443986, -0.40584515137739716691, 0.0, 0.40584515137739716691,
         0.74153118559939443986, 0.94910791234275852453},
     {0.12948496616886969327, 0.27970539148927666790, 0.38183005050511894495, 0.41795918367346938776,
      0.38183005050511894495, 0.27970539148927666790, 0.12948496616886969327}},
    {8, {-0.96028985649753623168, -0.79666647741362673959, -0.52553240991632898582, -0.18343464249564980494,
         0.18343464249564980494, 0.52553240991632898582, 0.79666647741362673959, 0.96028985649753623168},
     {0.10122853629037625915, 0.22238103445337447054, 0.31370664587788728734, 0.36268378337836198297,
      0.36268378337836198297, 0.31370664587788728734, 0.22238103445337447054, 0.10122853629037625915}},
}};

/// The march's three options, which the renderer and the energy both take:
/// InputError "<where>: <field> must be in ..." when one is out of range.
inline void validate_march_options(double cull_sigmas, double panel_sigmas, double min_transmittance,
                                   const std::string& where) {
  if (!(cull_sigmas >= 1.0 && cull_sigmas <= 10.0))
    throw_input_error(where, "cull_sigmas must be in [1, 10], got {}", cull_sigmas);
  if (!(panel_sigmas > 0.0 && panel_sigmas <= 8.0))
    throw_input_error(where, "panel_sigmas must be in (0, 8], got {}", panel_sigmas);
  if (!(min_transmittance >= 0.0 && min_transmittance < 1.0))
    throw_input_error(where, "min_transmittance must be in [0, 1), got {}", min_transmittance);
}

}  // namespace egocap::tracker
