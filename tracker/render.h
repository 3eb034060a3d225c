#pragma once
// Ray-casting image formation of the Gaussian body (paper, "Egocentric
// Volumetric Ray-Casting Model", eq. PreciseGaussianVisibility; Rhodin et al.
// 2015), for any core camera model — fisheye rays come from the OCamCalib
// model's own unproject(), never from an undistorted pinhole.
//
// Along a pixel's ray o + s·n (s ≥ 0, n unit, camera frame) an isotropic
// Gaussian (μ, σ, c) is the 1-D Gaussian
//   g_q(s) = c̄_q exp(−(s − μ̄_q)² / 2σ_q²),  μ̄_q = (μ_q − o)·n,
//   c̄_q = c_q exp(−(|μ_q − o|² − μ̄_q²) / 2σ_q²).
// Optical depth and transmittance in closed form:
//   τ(s) = Σ_i c̄_i σ_i √(π/2) [erf((s − μ̄_i)/(√2 σ_i)) + erf(μ̄_i/(√2 σ_i))],
//   T(s) = exp(−τ(s)),  alpha = 1 − T(∞)  (exact).
// Visibility of each Gaussian  V_q = ∫_0^∞ T(s) g_q(s) ds  by a composite
// Gauss–Legendre quadrature (8 nodes per panel) marching front to back over
// the union of the supports [μ̄_i − 4σ_i, μ̄_i + 4σ_i]; a panel is never wider
// than kPanelSigmas × the smallest σ of the Gaussians it overlaps, and
// supports starting inside a panel can only shrink it. At each node one pass
// over the ray's Gaussians gives τ (erf) and, from the same exp, g_i of every
// Gaussian within ±4.95σ, so a Gaussian hidden behind another is integrated
// over its visible front tail too. The march stops once T falls below
// min_transmittance (what lies behind changes the colour by less than that:
// 1e-3 = 0.26 of an 8-bit level). erf in the march is Abramowitz–Stegun
// 7.1.26 (|error| 1.5e-7) sharing the exp with g_i; the nodes are evaluated
// in float (8-lane vectors, a Cephes-style exp), relative to the panel start.
// The march is compiled for the baseline target, AVX2 and AVX-512 (two
// Gaussians per 16-lane vector) and picked at run time; all three do the
// same separately rounded float operations per lane (no FMA), so the image
// is the same bit for bit on any x86-64 CPU (tracker/render_integrate.inc).
// Σ_q V_q equals alpha up to the quadrature error (tests/tracker bound both).
//   colour = Σ_q V_q a_q + T(∞) · background
//   dominant Gaussian = argmax_q V_q, garment = argmax_g Σ_{q in g} V_q
//
// Culling: a Gaussian whose centre is farther than cull_sigmas·σ from a ray
// is skipped for that ray (its optical depth there is below
// 5·exp(−cull_sigmas²/2), i.e. < 1.7e-3 for the default body at 4σ).
// Gaussians are binned per 16×16-pixel image tile by cones: each tile keeps
// the cone of its pixels' rays (axis and half-angle, from the ray table), each
// Gaussian the cone of directions that pass within cull_sigmas·σ of its
// centre; a Gaussian is listed for a tile when the cones intersect. This is
// exact and conservative for any projection (fisheye included), no image-space
// bounding box is needed.
//
// Threads: tiles are shared by `num_threads` std::threads (0 = all cores);
// the result does not depend on the thread count (tested, byte for byte).
// Cost (bench/synth.cpp, process CPU, loaded 2-core machine): a synth
// fisheye view ≈ 0.6 s CPU (was 1.8 s with 6 double nodes per 3σ panel), a
// static view ≈ 0.1 s CPU (was 0.36 s) with the 4-lane SSE march; the
// AVX-512 march renders the body ≈ 1.35x faster again (same bits).
//
// Output images (all width × height of the camera):
//   colour_bgr8   CV_8UC3  BGR, colour composited over `background_rgb`,
//                 round(255·v); pixels without a ray get `outside_rgb`
//   alpha         CV_32F   1 − T(∞), in [0, 1] (0 where there is no ray)
//   garment_id    CV_8U    Garment of the dominant garment where alpha ≥
//                 id_min_alpha, else 0 (Garment::kNone)
//   gaussian_id   CV_16U   1 + index of the dominant Gaussian where alpha ≥
//                 id_min_alpha, else 0
//   valid         CV_8U    255 where the pixel has a ray (inside a fisheye
//                 lens's valid field of view), else 0
//   premultiplied_bgr CV_32FC3 Σ V_q a_q (BGR, no background) — only when
//                 RenderOptions::want_premultiplied; lets a caller composite
//                 any background: I = premultiplied + (1 − alpha)·background.
// With supersample = k, each pixel averages k×k rays at offsets
// ((i + 0.5)/k − 0.5) px; ids take the argmax of V summed over the k² rays.

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/geometry.h"
#include "tracker/body_model.h"

namespace egocap::tracker {

/// Panel width of the visibility quadrature, in units of the smallest σ of
/// the Gaussians a panel overlaps, and Gauss–Legendre nodes per panel: 8
/// nodes on 4σ (2 nodes per σ) give a worst relative error of 2.2e-4 on the
/// test rays (tests/tracker/render_test.cpp, QuadratureRuleTable; the floor
/// set by the ±4σ support is 1.6e-4). The 8 nodes of a panel are evaluated
/// as two 4-lane float vectors, so 5..8 nodes cost the same and wide panels
/// are what saves work: 8 on 4σ needs 3/4 of the panels of the former 6 on
/// 3σ. 8 nodes on 5σ (1.0e-3 on the test rays) is too coarse on a real
/// opaque limb: 2 of 255 levels off (OpaqueSingleGarmentRegionHasTheGarmentColour).
constexpr double kPanelSigmas = 4.0;
constexpr int kQuadratureNodes = 8;
/// Half-width, in σ, of the support over which g_q is integrated.
constexpr double kSupportSigmas = 4.0;

struct RenderOptions {
  Vec3 background_rgb = Vec3(0, 0, 0);  ///< behind the body, RGB in [0, 1]
  Vec3 outside_rgb = Vec3(0, 0, 0);     ///< pixels with no ray (outside a fisheye circle)
  double cull_sigmas = 4.0;             ///< ray–centre distance beyond which a Gaussian is skipped
  int supersample = 1;                  ///< k×k rays per pixel (1 = pixel centres only)
  int num_threads = 0;                  ///< 0 = std::thread::hardware_concurrency()
  double min_transmittance = 1e-3;      ///< stop marching a ray below this T
  double panel_sigmas = kPanelSigmas;   ///< quadrature panel width, in σ (see kPanelSigmas)
  int quadrature_nodes = kQuadratureNodes;  ///< Gauss–Legendre nodes per panel, 2..8
  double id_min_alpha = 0.5;            ///< ids are written where alpha ≥ this
  bool want_premultiplied = false;      ///< also fill RenderResult::premultiplied_bgr
  bool want_colour = true;              ///< fill RenderResult::colour_bgr8 (false: left empty)

  /// Throws InputError "<where>: <field> ..." when an option is out of range.
  void validate(const std::string& where = "RenderOptions") const;
};

struct RenderResult {
  cv::Mat colour_bgr8;        ///< CV_8UC3
  cv::Mat alpha;              ///< CV_32F
  cv::Mat garment_id;         ///< CV_8U  (Garment values)
  cv::Mat gaussian_id;        ///< CV_16U (1 + Gaussian index, 0 = none)
  cv::Mat valid;              ///< CV_8U  (255 = pixel has a ray)
  cv::Mat premultiplied_bgr;  ///< CV_32FC3, only with want_premultiplied
  std::int64_t rays_integrated = 0;    ///< rays with at least one Gaussian after culling
  std::int64_t gaussian_ray_pairs = 0; ///< Σ over those rays of Gaussians kept
};

/// Unit ray directions (camera frame, OpenCV axes) of every pixel (and
/// sub-pixel sample) of a camera, from core unproject(), plus the per-tile ray
/// cones used for culling. Build once per camera; immutable afterwards.
class RayTable {
 public:
  static constexpr int kTile = 16;  ///< tile side, pixels
  RayTable(const CameraModel& camera, int supersample = 1);

  int width() const { return width_; }
  int height() const { return height_; }
  int supersample() const { return supersample_; }
  int tiles_x() const { return tiles_x_; }
  int tiles_y() const { return tiles_y_; }
  /// Ray of sample (i, j) (i, j in [0, supersample)) of pixel (u, v); valid()
  /// tells whether it exists (a zero vector otherwise).
  const Eigen::Vector3f& ray(int u, int v, int i = 0, int j = 0) const {
    return rays_[index(u, v, i, j)];
  }
  bool valid(int u, int v, int i = 0, int j = 0) const { return valid_[index(u, v, i, j)] != 0; }
  /// True if any sample of the pixel has a ray.
  bool pixel_valid(int u, int v) const;
  /// CV_8U image of pixel_valid(): 255 where a pixel has a ray, else 0.
  const cv::Mat& valid_mask() const { return valid_mask_; }

  struct TileCone {
    Eigen::Vector3d axis;  ///< unit
    double cos_half = 1.0, sin_half = 0.0;  ///< of the half-angle containing every ray
    bool empty = true;     ///< no valid ray in the tile
  };
  const TileCone& tile_cone(int tx, int ty) const { return cones_[static_cast<std::size_t>(ty * tiles_x_ + tx)]; }

 private:
  std::size_t index(int u, int v, int i, int j) const {
    return ((static_cast<std::size_t>(v) * static_cast<std::size_t>(width_) + static_cast<std::size_t>(u)) *
                static_cast<std::size_t>(supersample_) + static_cast<std::size_t>(j)) *
               static_cast<std::size_t>(supersample_) + static_cast<std::size_t>(i);
  }
  int width_ = 0, height_ = 0, supersample_ = 1, tiles_x_ = 0, tiles_y_ = 0;
  std::vector<Eigen::Vector3f> rays_;
  std::vector<std::uint8_t> valid_;
  std::vector<TileCone> cones_;
  cv::Mat valid_mask_;
};

/// The ray table of a camera, built on first use and cached (process-wide,
/// thread-safe, keyed by every parameter of the model and the supersampling).
std::shared_ptr<const RayTable> cached_ray_table(const CameraModel& camera, int supersample = 1);

/// Renders Gaussians (world frame) seen by a camera at cam_from_world.
/// Throws InputError if options are out of range (supersample < 1, …).
RenderResult render(std::span<const PosedGaussian> gaussians, const CameraModel& camera,
                    const Rigid3& cam_from_world, const RenderOptions& options = RenderOptions());
RenderResult render(const PosedBody& body, const CameraModel& camera, const Rigid3& cam_from_world,
                    const RenderOptions& options = RenderOptions());
/// Same with an explicit ray table (its supersampling overrides options.supersample).
RenderResult render(std::span<const PosedGaussian> gaussians, const RayTable& rays,
                    const Rigid3& cam_from_world, const RenderOptions& options = RenderOptions());
/// Same, writing into `out`: its images are reused where they already have
/// the right size and type (cv::Mat::create), so a caller rendering view
/// after view saves the allocation and page faults of ~30 MB per 1280×1024
/// view. Every pixel of every requested image is written. Images that `out`
/// shares with others (e.g. handed out to a caller) are overwritten too —
/// release those first.
void render_into(std::span<const PosedGaussian> gaussians, const RayTable& rays, const Rigid3& cam_from_world,
                 const RenderOptions& options, RenderResult& out);

/// The builds of the visibility march (see the file comment): baseline
/// target, AVX2, AVX-512. They give the same bits; tests check that.
enum class MarchIsa { kBaseline = 0, kAvx2 = 1, kAvx512 = 2 };
/// The fastest build this CPU (and compiler) supports.
MarchIsa best_march_isa();
/// The build render()/integrate_ray() use from now on, process-wide
/// (clamped to best_march_isa()); for tests and benchmarks. Default: best.
void set_march_isa(MarchIsa isa);
MarchIsa march_isa();

/// One ray, for tests and the tracker's energy: visibility V_q of every
/// Gaussian (same order as the input), alpha = 1 − T(∞), and the
/// premultiplied colour Σ V_q a_q (RGB). Origin and direction in the
/// Gaussians' frame; direction need not be unit (it is normalised).
struct RayIntegral {
  std::vector<double> visibility;
  double alpha = 0.0;
  Vec3 colour_rgb = Vec3::Zero();
};
RayIntegral integrate_ray(std::span<const PosedGaussian> gaussians, const Vec3& origin, const Vec3& direction,
                          const RenderOptions& options = RenderOptions());

}  // namespace egocap::tracker
