#pragma once
// Intrinsic recolouring of clothing (after Meka et al. 2016, without the
// neural network): the foreground is split into shading and reflectance, the
// reflectance of selected garments is replaced, and the shading is put back,
// so folds and fall-off survive while the colour changes. Skin is never touched.
//
// Decomposition (Retinex-style, per frame), on the unpremultiplied foreground
// F = αF / α where α ≥ `min_alpha`, with Y = luminance (Rec. 601, as
// cv::COLOR_BGR2GRAY) in 0..255:
//     S = exp(G(log Y))      shading: an edge-preserving (self-guided filter)
//                            smoothing of log-luminance, radius `shading_radius_px`
//     R = F / S              reflectance (3 channels, ≈ 1 in luminance)
// Garments: the pixels are clustered in CIE Lab (k-means, L weighted by
// `lightness_weight`) inside the matte, or taken from a garment-id mask when
// one is given (synth writes one as truth). A cluster is skin when its Lab
// centre falls inside the skin-tone prior (L, chroma and hue-angle ranges
// below); with a mask, the ids listed as skin are.
//
// Recolouring one garment g with target colour c (BGR in [0,1], from hue and
// saturation), brightness b and texture keep β ∈ [0, 1]:
//     F' = b · ĉ · ℓ(m_g) · (ℓ(R) / ℓ(m_g))^β · S,    ĉ = c / ℓ(c)
// where ℓ is luminance and m_g the garment's mean reflectance. So ℓ(F') =
// b · Y at β = 1 (shading and reflectance texture both kept) and b·ℓ(m_g)·S at
// β = 0 (flat new albedo, shading kept). ĉ is desaturated toward grey just
// enough that the garment's 98th-percentile pixel stays ≤ 255 (no clipping,
// which would flatten the shading).

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "augment/filters.h"

namespace egocap::augment {

constexpr int kMaxGarments = 16;  ///< garment slots 1..15 (0 = no garment)

struct RecolourOptions {
  int clusters = 5;                ///< k of k-means (used without a mask), 2..15
  int max_cluster_samples = 6000;  ///< pixels fed to k-means (a fixed stride subsample)
  double lightness_weight = 0.5;   ///< weight of L against a, b in the clustering
  double min_alpha = 0.5;          ///< pixels clustered / recoloured need at least this α
  int shading_radius_px = 6;
  double shading_eps = 0.002;      ///< guided-filter regulariser in (log-luminance)²
  // skin-tone prior on a cluster's Lab centre
  double skin_min_l = 25, skin_max_l = 92;
  double skin_min_chroma = 6, skin_max_chroma = 48;
  double skin_min_hue_deg = 15, skin_max_hue_deg = 80;
  /// Throws InputError "<where>: <field> ...".
  void validate(const std::string& where) const;
};

/// Per-frame decomposition and garment map (computed once, used by every sample).
struct GarmentInfo {
  int pixels = 0;
  cv::Vec3f lab_centre{0, 0, 0};
  bool skin = false;
  float mean_reflectance_luma = 1;  ///< ℓ(m_g)
  float p98_luma = 0;               ///< 98th percentile of Y over the garment
};
struct IntrinsicFrame {
  cv::Mat shading;       ///< CV_32F, S (luminance units 0..255); 0 where α < min_alpha
  cv::Mat log_rel;       ///< CV_32F, log(ℓ(R)/ℓ(m_g)) per garment pixel
  cv::Mat garment;       ///< CV_8U, garment slot per pixel (0 = none)
  std::array<GarmentInfo, kMaxGarments> garments{};
  // scratch
  cv::Mat luma, log_luma, work;
  std::vector<cv::Vec3f> samples;
  GuidedScratch scratch;
  /// Per row: the span from the first to one past the last pixel with α ≥
  /// min_alpha (x0 == x1 when none), and the span log/exp are evaluated on.
  std::vector<int> span0, span1, ext0, ext1;
  /// The foreground pixels (α ≥ min_alpha) in raster order: x, Y, Lab and the
  /// garment slot; row y's are [row_begin[y − box top], row_begin[y − box top + 1])
  /// (the arrays may be longer: they only grow).
  std::vector<int> fg_x, row_begin;
  std::vector<float> fg_y, fg_l, fg_a, fg_b, fg_d;
  std::vector<uint8_t> fg_id;
  std::vector<float> tmp[3];  ///< row buffers
};

/// One garment's new look (drawn per sample; stored in its parameters).
struct GarmentRecolour {
  bool enabled = false;
  double hue_deg = 0;        ///< [0, 360)
  double saturation = 0.5;   ///< [0, 1]
  double brightness = 1;     ///< b > 0
  double texture_keep = 1;   ///< β in [0, 1]
};
using RecolourPlan = std::array<GarmentRecolour, kMaxGarments>;

/// Decomposes the premultiplied foreground (CV_32FC3, 0..255) with its α.
/// `garment_mask`: optional CV_8U id image (same size), ids < kMaxGarments;
/// `skin_ids`: the ids in it that are skin. Without a mask, k-means is used
/// (seeded deterministically: the result depends on the image only).
/// Cost: the per-pixel work (Y, log, exp, Lab, nearest centre, statistics)
/// runs on the foreground pixels only, gathered once in raster order (Lab is
/// computed once per pixel and the k-means samples are taken from it); only
/// the guided filter and the fills cover the padded bounding box.
void decompose_foreground(const cv::Mat& premultiplied, const cv::Mat& alpha,
                          const RecolourOptions& options, IntrinsicFrame& frame,
                          const cv::Mat& garment_mask = {}, const std::vector<int>& skin_ids = {});

/// What a plan does to one garment slot, resolved against the frame (the
/// formula above): F' = min(255·α, α · scale · S · exp(β · log_rel) · c).
struct RecolourTarget {
  bool on = false;          ///< false: the slot's pixels are left unchanged
  float c[3] = {1, 1, 1};   ///< ĉ after the anti-clipping desaturation (BGR)
  float scale = 1;          ///< b · ℓ(m_g)
  float beta = 1;           ///< texture keep
};
using RecolourTargets = std::array<RecolourTarget, kMaxGarments>;
/// Resolves a plan; returns whether any slot is on.
bool recolour_targets(const IntrinsicFrame& frame, const RecolourPlan& plan, RecolourTargets& targets);

/// Applies a plan: writes the recoloured premultiplied foreground into `out`
/// (same type/size). Pixels of skin, of disabled garments, of no garment, or
/// with α < min_alpha are copied unchanged.
void recolour_foreground(const cv::Mat& premultiplied, const cv::Mat& alpha, const IntrinsicFrame& frame,
                         const RecolourPlan& plan, const RecolourOptions& options, cv::Mat& out);

/// The k-means centres (k × 3, CV_32F) of 3-vectors that
/// cv::kmeans(samples, k, labels, TermCriteria(EPS + COUNT, max_iter, eps),
/// attempts, KMEANS_PP_CENTERS, centres) gives with cv::theRNG() = cv::RNG(seed)
/// — the same draws and float arithmetic, bit for bit — at ~5× less cost
/// (inlined squared distances over structure-of-arrays samples). 1 ≤ k ≤
/// kMaxGarments ≤ samples.size(). decompose_foreground clusters with it.
cv::Mat kmeans_pp_centres(const std::vector<cv::Vec3f>& samples, int k, int max_iter, double eps, int attempts,
                          uint64_t seed);

/// Luminance (Rec. 601, BGR order) of a BGR triple.
inline float luma(float b, float g, float r) { return 0.114f * b + 0.587f * g + 0.299f * r; }

}  // namespace egocap::augment
