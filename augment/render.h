#pragma once
// One augmented sample: its parameters (every random choice, drawn from
// (job seed, sample key) and stored as JSON, schemas/augment-params.schema.json)
// and the pure function that renders it from a source frame.
//
// Pipeline (all at the output size, 640×512 by default):
//   per frame (shared by the K samples of a frame, computed once):
//     source (flipped first if the source is a mirrored camera view) →
//     resize (cv::INTER_AREA) → chroma key (matte.h) → premultiplied, spill-free
//     foreground → intrinsic decomposition + garment map (recolour.h)
//   per sample:
//     recolour garments → composite over the placed background inside the
//     image circle (outside stays black) → gamma (8-bit table) → scale about
//     the centre and mirror (jitter.h) → labels transformed the same way.
//   Per sample the work is one fused pass: the placed background (one
//   cv::warpAffine of the cached canvas on the image circle's bounding box) goes through a per-channel table
//   (gain·tint, then gamma) inside the image circle's row spans only (outside
//   is black), and only the foreground's row spans are recoloured and blended
//   (α > 0 there); then the jitter warp.
// Rendering is deterministic: the same frame and parameters give the same
// bytes (no hidden randomness; OpenCV's k-means RNG is seeded per frame).

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "augment/backgrounds.h"
#include "augment/jitter.h"
#include "augment/matte.h"
#include "augment/recolour.h"

namespace egocap::augment {

/// Deterministic processing settings (not random); stored with each sample.
struct AugmentSettings {
  cv::Size output{640, 512};
  KeyOptions key;
  RecolourOptions recolour;
  void validate(const std::string& where) const;
  nlohmann::json to_json() const;
  static AugmentSettings from_json(const nlohmann::json& j, const std::string& where);
};

/// Ranges the random choices are drawn from.
struct DrawOptions {
  double gamma_min = 0.5, gamma_max = 2.0;        ///< log-uniform (paper: γ ∈ [0.5, 2])
  double scale_min = 0.85, scale_max = 1.15;      ///< uniform (paper: ±15 %)
  double mirror_probability = 0.5;
  double recolour_probability = 0.7;              ///< per garment
  double saturation_min = 0.15, saturation_max = 0.8;
  double brightness_min = 0.6, brightness_max = 1.5;  ///< log-uniform
  double texture_keep_min = 0.5, texture_keep_max = 1.0;
  double background_scale_max = 1.5;              ///< uniform in [1, max]
  double background_gain_min = 0.7, background_gain_max = 1.3;
  double background_tint = 0.08;                  ///< per-channel factor in [1 − t, 1 + t]
  void validate(const std::string& where) const;
  nlohmann::json to_json() const;
};

/// Everything random about one sample, plus what it was drawn from.
struct SampleParams {
  uint64_t job_seed = 0;    ///< < 2^53 (exact in every JSON reader)
  std::string sample_key;   ///< stable identity of the sample (hashed with the job seed)
  uint64_t rng_seed = 0;    ///< sample_seed(job_seed, fnv1a64(sample_key)), for reference
  BackgroundRef background;
  BackgroundPlacement placement;
  RecolourPlan recolour{};
  double gamma = 1;
  GeometricJitter geometry;

  nlohmann::json to_json() const;
  /// Validates against schemas/augment-params.schema.json then parses.
  static SampleParams from_json(const nlohmann::json& j, const std::string& where);
};

/// Where a sample's pixels come from.
struct SampleSource {
  std::string image;             ///< the source frame's stored path, a still or "<video>#<frame>" (core/frame_source.h), absolute or relative to the cwd
  bool flip = false;             ///< a mirrored camera view: the image is mirrored (see below)
  /// How a mirrored view is mirrored: false (documents before session 25):
  /// the image first, then keyed and decomposed; true: the image keyed and
  /// decomposed as it is, then the prepared frame mirrored
  /// (mirror_prepared_frame), so that a camera's own view and the mirrored
  /// view made from it share one preparation. The two differ in the last bits
  /// (k-means sampling, summation order), so a document says which it was.
  bool flip_after_prepare = false;
  std::string garment_mask;      ///< optional garment-id mask path (synth truth); empty = k-means
  std::vector<int> skin_ids;     ///< ids of skin in that mask
  nlohmann::json context = nlohmann::json::object();  ///< session, sequence, frame_index, camera, image_camera
};

/// The document stored in samples.params (schemas/augment-params.schema.json).
struct SampleDocument {
  SampleParams params;
  AugmentSettings settings;
  SampleSource source;
  std::string output_format = "png";  ///< "png" or "jpg"
  nlohmann::json to_json() const;
  /// Validates against the schema (field path in the message), then parses.
  static SampleDocument from_json(const nlohmann::json& j, const std::string& where);
};

/// Draws a sample's parameters. `library` supplies the background choice.
SampleParams draw_sample_params(uint64_t job_seed, const std::string& sample_key, const DrawOptions& draw,
                                const BackgroundLibrary& library, cv::Size output);

/// The per-frame products shared by the samples of one source image.
struct PreparedFrame {
  cv::Mat resized;       ///< BGR 8-bit at the output size
  Matte matte;
  cv::Mat foreground;    ///< premultiplied αF, CV_32FC3
  IntrinsicFrame intrinsic;
  Keypoints labels;      ///< in `resized` pixels
  cv::Size source_size;  ///< the source image's size (labels are mapped from it)
  // Per row, for the compositing loop: the image circle's span (a filled
  // circle: one run per row) and the span holding every pixel with α > 0.
  std::vector<RowSpan> circle_rows, foreground_rows;
};

/// Source of a frame: the image as stored and its labels in that image.
struct SourceFrame {
  cv::Mat image;                 ///< BGR 8-bit, any size
  bool flip_source = false;      ///< a mirrored view (labels already refer to the mirrored image)
  bool flip_after_prepare = false;  ///< mirror the prepared frame, not the image (SampleSource)
  Keypoints labels;              ///< in (flipped) source pixels
  cv::Mat garment_mask;          ///< optional CV_8U ids at the source size (flipped with the image)
  std::vector<int> skin_ids;
};

void prepare_frame(const SourceFrame& source, const AugmentSettings& settings, PreparedFrame& frame,
                   const std::string& where = "frame");

/// The prepared frame of the mirror image: every per-pixel product of
/// `unmirrored` mirrored left to right (the image circle and the boxes with
/// them), the garments' statistics as they are, and `labels` (in the
/// mirrored source image's pixels) mapped to the output. `out` must not be
/// `unmirrored`.
void mirror_prepared_frame(const PreparedFrame& unmirrored, const Keypoints& labels, PreparedFrame& out);

/// Reusable per-thread buffers of render_sample (fresh full-size allocations
/// per sample cost ~10× the time in page faults, measured).
struct RenderBuffers {
  cv::Mat background, composite;
  std::vector<RowSpan> nonzero_rows;  ///< per row of `composite`: the span outside which it is black
};

/// Renders one sample: `out` BGR 8-bit at the output size, labels in `out`.
void render_sample(const PreparedFrame& frame, const SampleParams& params, const cv::Mat& background_canvas,
                   const AugmentSettings& settings, RenderBuffers& buffers, cv::Mat& out, Keypoints& labels);

}  // namespace egocap::augment
