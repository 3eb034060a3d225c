#pragma once
// EgoCap's tracking energy (paper, section 4, eq. objective):
//   E(θ) = E_color(θ) + E_pose(θ) + E_smooth(θ)  [+ E_detection, tracker/detections.h]
// over the 37 twist parameters θ of the head-rooted body (tracker/body_model.h),
// with analytic gradients ∂E/∂θ and ∂E_color/∂μ_q (the Gaussians' centres).
//
// Frames and units. Everything is in the HEAD frame (body_model.h: x forward,
// y left, z up, metres): the skeleton is rooted at the head and the fisheye
// cameras move rigidly with it (paper, "Egocentric Ray-Casting Model"), so a
// view is a camera model plus head_from_camera, and the pose has no global part.
//
// E_color (eq. ColorTermSingle, summed over the views):
//   E_color = colour_weight / N · Σ_views Σ_pixels Σ_q d(I(u, v), a_q) · V_q(ray(u, v), θ)
// V_q the visibility of Gaussian q along the pixel's ray — the closed-form
// transmittance and Gauss–Legendre march of tracker/render.h (the same
// formulas, panels and culling; nodes in float) — d the appendix's HSV
// dissimilarity (tracker/colour.h) of the Gaussian's colour and the pixel's.
// N is the number of lens pixels of all views: the paper gives its weights
// (λ_limit, λ_pose, λ_smooth) for 128×128 views without saying how E_color
// is scaled; dividing by N makes E_color a mean in [−1, 1] per pixel, the same
// at any resolution, and the weights below then act as they are named.
// With a known backdrop (EnergyOptions::background_rgb, a studio's green
// screen) the background is one more layer behind the Gaussians: each pixel
// adds d(I, background) · T(∞), T(∞) = exp(−Σ τ_j(∞)) in closed form. Without
// it (the paper), a pixel the body covers only partly — a silhouette edge,
// and at 128×128 a whole shin is one or two pixels wide — is dissimilar to
// every Gaussian (d > 0), so the energy pays for covering it and is lowest
// with thin limbs hidden behind the torso or out of view: on the renderer's
// own images the truth is not a minimum (tests/tracker/energy_test.cpp,
// SolvePose). With the backdrop layer a mixed pixel costs the same whoever
// covers it, and an uncovered body pixel costs d(I, background) ≈ 1.
// ColourTerm::kComposite replaces d by the image-formation residual: per
// pixel |C − I|² with C = Σ_q V_q a_q + T(∞) · background the renderer's
// colour (tracker/render.h). It is zero at the true pose on images the model
// could have made, whatever the resolution, so the pose it finds is not
// pulled by mixed pixels; its gradient is the march's with the weights
// d_q := 2 (C − I)·a_q and d_bg := 2 (C − I)·background (one march for C,
// one for the gradient). It needs the backdrop's colour.
// The pixels: each view is sampled on a square grid of `resolution`² cells
// over the square of side min(width, height) centred on the lens's image
// circle (or the distortion centre); a cell's colour is the area average of
// the full image over it (cv::INTER_AREA), its ray the full model's
// unproject() of the cell centre. Cells whose centre lies outside the image
// circle, the valid field of view or the image take no part.
//
// The gradient. Along a ray o + s·n a Gaussian j has b_j = (μ_j − o)·n,
// r⊥ = μ_j − o − b_j n, peak p_j = c_j exp(−|r⊥|²/2σ²), g_j(s) = p_j e^{−(s−b)²/2σ²}
// and optical depth τ_j(s) = ∫_0^s g_j. With D(s) = Σ_q d_q g_q(s) and
// T(s) = exp(−Σ_j τ_j(s)), the ray's term is E_ray = ∫ T D ds, and
//   ∂E_ray/∂μ_j = n   ∫ T [−D (p_j e^{−b²/2σ²} − g_j) + d_j g_j (s − b_j)/σ²] ds
//              + r⊥/σ² ∫ T [D τ_j − d_j g_j] ds,
// both integrals taken by the same quadrature as the energy (one march gives
// all of them in O(Gaussians) per node). Through the kinematics,
// ∂E/∂θ_k = a_k · Σ_{j below k} (μ_j − p_k) × ∂E/∂μ_j (a_k the axis, p_k the
// joint: body_model.h joint_poses).
//
// E_detection (paper, "Body-Part Detection Energy"): for each 2D detection
// of label l in a view (pixel (û, v̂), confidence w ∈ [0, 1]) a Gaussian of
// σ_det = kDetectionSigma and central optical depth kDetectionDepth sits at
// the label's 3D point; the term is its agreement with the detection's ray
// ("as E_color, with d replaced by the confidence"), from that Gaussian alone
// — V_l = 1 − exp(−τ_l), τ_l = kDetectionDepth · exp(−d_l²/2σ_det²), d_l the
// distance of the label point from the ray (its support lies in front of the
// camera, so the erf factor is 1):
//   E_detection = −λ_detection / M · Σ_detections w · V_l,    M = Σ w
// A mean in [−1, 0] like E_color's per-pixel mean (the paper sums both over
// pixels without giving their scales); λ_detection = 1/3 as the paper.
// The body's own Gaussians do not hide a detection Gaussian: a detector that
// fires on a hidden wrist has seen through the torso, and the term should
// pull the wrist there rather than make it visible.
//
// E_pose = λ_limit Σ_k (max(0, θ_k − upper_k)² + max(0, lower_k − θ_k)²)
//        + λ_pose Σ_k ψ(θ_k),                  ψ(x) = √(1 + x²) − 1 (pseudo-Huber)
// E_smooth = λ_smooth Σ_k ψ(θ_{t−1,k} + ζ (θ_{t−1,k} − θ_{t−2,k}) − θ_k), only
// when the two previous poses are set (set_previous_poses).
//
// Stochastic evaluation (paper, "Real-Time Optimization"): a Sampling draws
// each pixel with probability pixel_fraction and, per drawn pixel, leaves each
// Gaussian out of the gradient with probability gaussian_dropout; sums are
// divided by those probabilities, so energy and gradient are unbiased. The
// draws are a hash of (seed, view, pixel, Gaussian): the same Sampling gives
// the same numbers on any thread count.
//
// Threads: pixels are split by 8×8 tiles over a cv::parallel_for_ (OpenCV's
// thread pool); per-tile sums are added in tile order, so the result does not
// depend on the thread count.

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <vector>

#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/geometry.h"
#include "tracker/body_model.h"

namespace egocap::tracker {

/// One fisheye view of a frame.
struct TrackerView {
  CameraModel camera;        ///< the full-resolution calibration
  Rigid3 head_from_camera;   ///< camera (OpenCV axes) in the head frame
  cv::Mat image_bgr8;        ///< the frame, CV_8UC3, camera's width × height
};

/// Which colour term E_color is (see the file comment).
enum class ColourTerm {
  kDissimilarity,  ///< the paper's Σ d(I, a_q) V_q
  kComposite,      ///< |Σ V_q a_q + T(∞) background − I|² per pixel (needs background_rgb)
};

/// The detection Gaussians' size and central optical depth (E_detection).
constexpr double kDetectionSigma = 0.04;
constexpr double kDetectionDepth = 1.0;

/// One 2D detection of a label in a view: full-resolution pixel, confidence.
struct Detection {
  Label label;
  Vec2 pixel;               ///< OpenCV pixel coordinates of the view's camera
  double confidence = 1.0;  ///< [0, 1]
};

struct EnergyOptions {
  ColourTerm colour_term = ColourTerm::kDissimilarity;
  int resolution = 128;          ///< grid cells per side of each view (16..1024)
  double colour_weight = 1.0;    ///< multiplies the mean E_color
  double lambda_limit = 0.1;     ///< paper
  double lambda_pose = 1e-4;     ///< paper
  double lambda_smooth = 0.1;    ///< paper
  double lambda_detection = 1.0 / 3.0;  ///< paper
  double zeta = 0.25;            ///< paper: the smoothness term's damping
  double cull_sigmas = 4.0;      ///< as RenderOptions::cull_sigmas
  /// As RenderOptions::panel_sigmas, coarser than the renderer's 4: the
  /// iteration is 14 % cheaper, and the gradient stays within 0.2 % (of its
  /// largest entry) of the exact integral's (at 8σ: 4.5 %; tests/tracker).
  double panel_sigmas = 6.0;
  double min_transmittance = 1e-3;  ///< as RenderOptions::min_transmittance
  int num_threads = 0;           ///< 0: OpenCV's default (all cores)
  /// A known backdrop (a green screen), RGB in [0, 1]: adds the background
  /// behind the body to E_color as one more layer (see the file comment).
  std::optional<Vec3> background_rgb;

  /// Throws InputError "<where>: <field> ..." when an option is out of range.
  void validate(const std::string& where = "tracker options") const;
};

/// The energy's terms at a pose (each already weighted).
struct EnergyTerms {
  double colour = 0, detection = 0, pose = 0, smooth = 0;
  double total() const { return colour + detection + pose + smooth; }
};

/// What a stochastic iteration draws (see the file comment).
struct Sampling {
  double pixel_fraction = 1.0;    ///< (0, 1]
  double gaussian_dropout = 0.0;  ///< [0, 1)
  std::uint64_t seed = 0;         ///< vary per iteration
};

using PoseGradient = std::array<double, kNumPoseParams>;

/// Not thread-safe: one evaluate() at a time per PoseEnergy (it reuses its
/// buffers; the evaluation itself runs on all cores).
class PoseEnergy {
 public:
  /// Views are sampled once here (rays, cell colours, dissimilarities); the
  /// body's Gaussian colours are its appearance's. Throws InputError for a
  /// view without an image, an image of the wrong size or type, or a view
  /// with no lens pixel.
  PoseEnergy(const BodyModel& body, std::span<const TrackerView> views, const EnergyOptions& options = {});
  ~PoseEnergy();
  PoseEnergy(const PoseEnergy&) = delete;
  PoseEnergy& operator=(const PoseEnergy&) = delete;

  /// The frame's detections, one list per view (same order as the views);
  /// empty lists: no E_detection. Throws InputError for a wrong view count, a
  /// confidence outside [0, 1], a non-finite pixel, or a pixel whose ray the
  /// camera model does not have (naming the view and label).
  void set_detections(const std::vector<std::vector<Detection>>& per_view);

  /// θ_{t−1} and θ_{t−2} for E_smooth (both or neither).
  void set_previous_poses(const std::optional<Pose>& t_minus_1, const std::optional<Pose>& t_minus_2);

  /// Terms at `pose`; with `gradient`, ∂E/∂θ of the total; with
  /// `colour_gradient_mu`, ∂E_color/∂μ_q per Gaussian (head frame, model
  /// order). `sampling` null: every pixel and Gaussian. Throws InputError for
  /// a pose with a non-finite entry.
  EnergyTerms evaluate(const Pose& pose, PoseGradient* gradient = nullptr,
                       std::vector<Vec3>* colour_gradient_mu = nullptr, const Sampling* sampling = nullptr) const;

  /// E_color alone for Gaussians at `centres_in_head` (model order; σ, density
  /// and colour the body's), with ∂E_color/∂μ_q into `gradient` when given —
  /// what evaluate() computes after the kinematics, exposed for the shape fit
  /// and for tests. Throws InputError for a wrong count or a non-finite centre.
  double colour_energy(std::span<const Vec3> centres_in_head, std::vector<Vec3>* gradient = nullptr,
                       const Sampling* sampling = nullptr) const;

  /// Lens pixels over all views (N of the file comment).
  int lens_pixels() const;
  /// Gaussian–ray pairs the last evaluate() integrated (for benchmarks).
  std::int64_t last_pairs() const;
  const BodyModel& body() const { return body_; }
  const EnergyOptions& options() const { return options_; }

 private:
  struct View;
  BodyModel body_;
  EnergyOptions options_;
  std::vector<std::unique_ptr<View>> views_;
  std::vector<int> colour_index_;  // per Gaussian: its colour's column in View::dissimilarity
  std::vector<Vec3> gaussian_rgb_; // per Gaussian: its colour, RGB in [0, 1]
  std::optional<Pose> prev1_, prev2_;
  struct DetectionRay {
    Label label;
    Vec3 origin, direction;  // head frame, unit direction
    double confidence;
  };
  std::vector<DetectionRay> detections_;
  std::vector<CameraModel> cameras_;
  std::vector<Rigid3> head_from_camera_;
  int lens_pixels_ = 0;
  mutable std::int64_t last_pairs_ = 0;
};

/// E_pose and its gradient (added into `gradient` when given).
double pose_prior_energy(const Pose& pose, const EnergyOptions& options, PoseGradient* gradient);
/// E_smooth and its gradient (added into `gradient` when given).
double smoothness_energy(const Pose& pose, const Pose& t_minus_1, const Pose& t_minus_2,
                         const EnergyOptions& options, PoseGradient* gradient);

}  // namespace egocap::tracker
