#pragma once
// Chroma keying of green-screen fisheye frames: a soft alpha matte, the clean
// key plate behind the subject, and the spill-free premultiplied foreground.
//
// Colour difference keying. With k the key colour's dominant channel (G for a
// green screen) and a, b the other two:
//     D(I) = I_k − max(I_a, I_b)            (8-bit units)
// D is large on the screen, ≤ 0 on most foregrounds (skin, cloth) and, for a
// pixel mixing foreground F and screen B with coverage α, close to
// α·D(F) + (1 − α)·D(B). The screen is not uniform (floor gradient, fall-off,
// noise), so D is normalised by the *local* screen strength D(P(x)), where the
// key plate P is estimated from confidently-screen pixels by normalised
// convolution at low resolution (two widths: near the subject and far inside
// it). Then with d = D(I) / D(P):
//     α = clamp((t_background − d) / (t_background − t_foreground), 0, 1)
// For a neutral foreground (D(F) ≈ 0) this is unbiased around α = 0.5.
//
// Clean-up: the hard mask α ≥ 0.5 is opened (morphology), foreground islands
// and background holes smaller than `min_component_area_px` are removed; away
// from the mask's edge band α is set to exactly 0 or 1; inside the band the
// soft α is smoothed by a guided filter (He et al.) whose guide is the
// normalised difference d, on the band's bounding box only.
//
// Edge band (unmix_foreground): d's α is biased for strongly coloured
// foregrounds (D(F) ≪ 0, and D is not linear in the mix where the max
// channel switches). With F the local opaque foreground colour (a plate of
// the hard mask eroded past the band, like P's), each band pixel is fitted in
// least squares as I = u·F + v·P (3 equations, 2 unknowns: the plane of F
// and P through black, so a shaded foreground, I ∝ F, still reads as
// opaque) and α = clamp((1 − s − v)/(1 − 2s), 0, 1) with s = unmix_snap.
// Where F and P are nearly parallel (sin² of their angle ≤ unmix_min_sin2)
// it falls back to the colour difference unmixed against F:
//     α from d' = (D(I) − D(F)) / (D(P) − D(F))   (same thresholds as d).
// Measured (tests/augment/matte_test.cpp, synth_matte_test.cpp): soft-edge
// |α error| 0.060 → 0.040 on the synthetic frames, 0.117 → 0.104 on synth's
// Gaussian-body frames, whose falloff (~35 px) is wider than the band:
// beyond it α is the hard mask's 0 or 1.
//
// The fisheye image circle: outside it the sensor is black (D = 0 would read
// as foreground), so α = 0 there. It is given or detected (largest bright
// region, minimum enclosing circle).
//
// Spill: the premultiplied foreground is unmixed against the plate,
//     αF = I − (1 − α)·P, clamped to [0, 255·α],
// and then "limit" despilled, (αF)_k ≤ max((αF)_a, (αF)_b), so neither a
// green fringe nor green bounce light survives compositing.
//
// All images: OpenCV pixel convention, BGR 8-bit inputs, α CV_32F in [0, 1].

#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "augment/filters.h"

namespace egocap::augment {

/// The lens' image circle, pixels (OpenCV convention).
struct ImageCircle {
  double cx_px = 0, cy_px = 0, radius_px = 0;
  bool contains(double x, double y) const {
    const double dx = x - cx_px, dy = y - cy_px;
    return dx * dx + dy * dy <= radius_px * radius_px;
  }
};

/// Detects the image circle: pixels whose brightest channel exceeds
/// `black_level` form the exposed region; returns the minimum enclosing circle
/// of its largest connected part shrunk by `margin_px`. For an image without a
/// black border that circle encloses the whole image.
ImageCircle detect_image_circle(const cv::Mat& bgr, int black_level = 12, double margin_px = 1.0);

struct KeyOptions {
  cv::Vec3b key_bgr{40, 170, 40};   ///< nominal key colour (BGR); its dominant channel is keyed
  double t_background = 0.85;       ///< d ≥ this: α = 0 (screen)
  double t_foreground = 0.15;       ///< d ≤ this: α = 1 (subject)
  /// A pixel is "confidently screen" for the plate estimate when its chroma
  /// ratio D/I_k is at least this fraction of the key's and I_k ≥ 16.
  double plate_ratio_fraction = 0.6;
  int plate_downscale = 8;          ///< plate estimated at 1/this resolution
  double min_plate_difference = 10; ///< floor on D(P) (8-bit units) against division blow-up
  int morph_radius_px = 1;          ///< opening radius of the hard mask; 0 = none
  double min_component_area_px = 40;///< islands/holes smaller than this are removed/filled
  int edge_band_px = 6;             ///< soft α kept within this distance of the mask edge (6: soft
                                    ///< Gaussian-body edges of the studio keep their falloff, measured)
  int guided_radius_px = 2;         ///< guided filter radius in the band; 0 = no filtering
  double guided_eps = 0.01;         ///< guided filter regulariser, in units of d²
  bool suppress_spill = true;
  /// Estimate α in the edge band against the local foreground colour F too
  /// (see "Edge band" above); false: the plain d = D(I)/D(P) of the header.
  bool unmix_foreground = true;
  /// Band α from the plane fit I = u·F + v·P: α = clamp((1 − s − v)/(1 − 2s)),
  /// s = this snap (noise of ~0.03 in v reads as exactly 0 or 1 near the ends;
  /// 0.06 measured best of 0 / 0.03 / 0.06 / 0.1 on the matte tests' frames).
  double unmix_snap = 0.06;
  /// The plane fit is used where sin² of the angle between F and P exceeds
  /// this (else the colour-difference unmixing: F nearly the screen's hue).
  /// 1: never (sin² ≤ 1), i.e. the band's α as before the plane fit existed
  /// (session 5: settings documents without this field mean that).
  double unmix_min_sin2 = 0.1;
  std::optional<ImageCircle> circle;///< empty: detect_image_circle()
  double circle_margin_px = 1.0;    ///< shrink of a detected circle

  /// Throws InputError "<where>: <field> ..." when a setting is out of range.
  void validate(const std::string& where) const;
};

/// The keyer's settings for a silhouette compared as a whole with a model's
/// (annotate's girth fit), not composited: KeyOptions{} with an edge band of
/// 2 % of the image height (20 px at 1024 rows, 10 at 512; 1..20). The
/// default 6 px band suits compositing (a sharp edge, and α exactly 0 or 1
/// beyond it); but where an edge falls off over tens of pixels (synth's
/// Gaussian body, ~35 px at 1024 rows; motion blur, defocus), α beyond the
/// band is the hard mask's step, placed where the colour difference reads
/// α = 0.5 — which for a saturated foreground (D(F) ≪ 0, a blue shirt) is
/// nearer the screen than the true half-coverage. The wide band lets the
/// foreground unmixing describe the falloff instead. It scales with the
/// image because the falloff does: a fixed 20 px at 512 rows erodes the local
/// foreground colour's plate (edge band + 2 px) past thin limbs and fitted
/// one 640x512 subject's girth 6 % thin. Measured against synth's true alpha
/// (4 walk frames x 2 fisheye views at 1280x1024, pixels within 30 px of the
/// body): keyed/true silhouette area 1.107 -> 1.073 on seed 3 (blue shirt),
/// 1.065 -> 1.061 on seed 4; mean |alpha error| at the edge 0.206 -> 0.163 and
/// 0.188 -> 0.153.
KeyOptions silhouette_key_options(cv::Size image);

/// The matte of one frame. Buffers are reused when the object is reused.
struct Matte {
  cv::Mat alpha;        ///< CV_32F in [0, 1], 0 outside the circle
  cv::Mat plate;        ///< CV_32FC3, the estimated clean screen behind each pixel (0..255)
  ImageCircle circle;
  cv::Mat circle_mask;  ///< CV_8U, 255 inside the image circle
  cv::Rect fg_box;      ///< α = 0 outside this box (the hard mask's box padded past the edge band)
  // scratch
  cv::Mat fg_plate;     ///< CV_32FC3 at 1/plate_downscale: local foreground colour (meaningful near the edge only)
  cv::Mat diff, hard, band, work1, work2, low1, low2, guide, plate_low, cc_labels, cc_stats, cc_centroids;
  std::vector<cv::Vec2i> circle_rows;  ///< per row, the circle's columns [x0, x1)
  GuidedScratch scratch;
};

/// Computes the matte of a BGR 8-bit frame. Throws InputError for an empty or
/// non-BGR image (`where` names it).
void compute_matte(const cv::Mat& bgr, const KeyOptions& options, Matte& matte,
                   const std::string& where = "image");

/// The premultiplied foreground αF (CV_32FC3, 0..255), unmixed against the
/// plate and despilled (see above). Zero where α = 0.
void extract_foreground(const cv::Mat& bgr, const Matte& matte, const KeyOptions& options,
                        cv::Mat& premultiplied);

/// Colour difference D of one pixel for the key's dominant channel.
inline float colour_difference(const float* bgr, int k) {
  const int a = (k + 1) % 3, b = (k + 2) % 3;
  return bgr[k] - (bgr[a] > bgr[b] ? bgr[a] : bgr[b]);
}
/// Index (0 = B, 1 = G, 2 = R) of the dominant channel of a key colour.
int key_channel(const cv::Vec3b& key_bgr);

}  // namespace egocap::augment
