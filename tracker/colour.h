#pragma once
// The colour dissimilarity of EgoCap's energy (paper, appendix "Color
// Dissimilarity"): model colour m (a Gaussian's) against image colour i (a
// pixel's), both in HSV with every channel in [0, 1].
//
//   d_s = min(1, (Δh / kHueSpan)²)   saturated colours: the squared minimum
//                        angular hue distance Δh ∈ [0, 0.5] (a fraction of a
//                        turn) in units of kHueSpan = 1/6 (60°, red to yellow),
//                        saturating at 1. The paper does not give the scale.
//                        Read literally (Δh² with hue in [0, 1]) it stays below
//                        0.25, so φ calls hues 97° apart (the default blue shirt
//                        against the green screen: Δh 0.27, d = −0.9) nearly
//                        identical. With 60° as the full span, shades of one
//                        garment (Δh < 0.03 under the renderer's lighting) stay
//                        similar and distinct garments differ.
//   d_d = 2·(m_v − i_v)²  dark colours: value only
//   d_g = |m_v − i_v| + |m_s − i_s|   grey colours: value and saturation
//   w_s = √m_s, w_d = max(0, 0.5 − m_v), w_g = max(0, 0.5 − m_s), divided by
//   their sum (the model colour decides which components count)
//   d = φ(clamp(w_s d_s + w_d d_d + w_g d_g, 0, 1)),  φ(x) = 1 − (1 − x)⁴ (8x + 2)
//
// φ is the smooth step from φ(0) = −1 to φ(1) = 1 with φ' = 0 at both ends:
// the energy is two-sided, similar colours pull (d → −1), dissimilar ones
// push (d → 1). The appendix writes the grey term as "w_g w_g", a typo for
// w_g d_g. The sum is clamped to [0, 1] because φ is a step only there (the
// dark and grey components reach 2).

#include "core/geometry.h"

namespace egocap::tracker {

/// Hue difference (fraction of a turn) at which d_s reaches 1 (see above).
constexpr double kHueSpan = 1.0 / 6.0;

/// HSV, every channel in [0, 1]: hue as a fraction of a turn (0 = red).
struct Hsv {
  double h = 0, s = 0, v = 0;
};

/// From RGB in [0, 1] (values outside are clamped). Grey (s = 0) has h = 0.
Hsv rgb_to_hsv(const Vec3& rgb);

/// The smooth step φ(x) = 1 − (1 − x)⁴ (8x + 2) on [0, 1].
double smooth_step(double x);

/// d(m, i) ∈ [−1, 1] of the appendix (see the file comment).
double colour_dissimilarity(const Hsv& model, const Hsv& image);

}  // namespace egocap::tracker
