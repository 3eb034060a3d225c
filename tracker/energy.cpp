#include "tracker/energy.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/random.h"
#include "tracker/colour.h"
#include "tracker/gauss_legendre.h"
#include "tracker/transmittance.h"

// The 8-lane helpers of energy_march.inc never cross a call (always inlined);
// GCC's note on the vector ABI is noise (as in render.cpp).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wpsabi"
#endif

namespace egocap::tracker {
namespace {

constexpr double kSupport = 4.0;  // σ, as render.h kSupportSigmas
constexpr int kTile = 8;          // cells per tile side


/// A Gaussian along one ray (energy_march.inc).
struct EnergyRayG {
  double b, sigma, k, pk, a, e0, e0b, d, inv_s2, lo, hi;
  int slot;            // index in the tile's list
  bool keep_gradient;  // false: dropped from the gradient for this ray
};

namespace baseline {
#include "tracker/energy_march.inc"
}  // namespace baseline
#if defined(__GNUC__) && !defined(__clang__) && (defined(__x86_64__) || defined(__i386__))
#define EGOCAP_ENERGY_AVX2 1
#pragma GCC push_options
#pragma GCC target("avx2,fma")
namespace avx2 {
#include "tracker/energy_march.inc"
}  // namespace avx2
#pragma GCC pop_options
#pragma GCC push_options
#pragma GCC target("avx2,fma,avx512f,avx512dq")
#define EGOCAP_ENERGY_PAIRS 1
namespace avx512 {
#include "tracker/energy_march.inc"
}  // namespace avx512
#undef EGOCAP_ENERGY_PAIRS
#pragma GCC pop_options
#endif

double march(std::vector<EnergyRayG>& gs, std::vector<double>& ga, std::vector<double>& gb, double panel_sigmas,
             double min_t, bool want_gradient, std::vector<double>* visibility = nullptr) {
#ifdef EGOCAP_ENERGY_AVX2
  static const bool has_avx512 = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq");
  static const bool has_avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  if (has_avx512) return avx512::march_energy(gs, ga, gb, panel_sigmas, min_t, want_gradient, visibility);
  if (has_avx2) return avx2::march_energy(gs, ga, gb, panel_sigmas, min_t, want_gradient, visibility);
#endif
  return baseline::march_energy(gs, ga, gb, panel_sigmas, min_t, want_gradient, visibility);
}

/// The stochastic draws: the n-th uniform of the stream `key`, a pure function of
/// both (core/random.h's counter-based SplitMix64), so threads draw in any order.
inline double unit_draw(std::uint64_t key, std::uint64_t n) { return unit_interval(splitmix64_at(key, n)); }

double pseudo_huber(double x) { return std::sqrt(1.0 + x * x) - 1.0; }
double pseudo_huber_derivative(double x) { return x / std::sqrt(1.0 + x * x); }

}  // namespace

// ------------------------------------------------------------------ options --

void EnergyOptions::validate(const std::string& where) const {
  const EnergyOptions& o = *this;
  if (o.resolution < 16 || o.resolution > 1024)
    throw_input_error(where, "resolution must be in [16, 1024], got {}", o.resolution);
  const auto non_negative = [&](const char* name, double v) {
    if (!(v >= 0.0) || !std::isfinite(v)) throw_input_error(where, "{} must be finite and >= 0, got {}", name, v);
  };
  non_negative("colour_weight", o.colour_weight);
  non_negative("lambda_limit", o.lambda_limit);
  non_negative("lambda_pose", o.lambda_pose);
  non_negative("lambda_smooth", o.lambda_smooth);
  non_negative("lambda_detection", o.lambda_detection);
  if (!(o.zeta >= 0.0 && o.zeta <= 1.0)) throw_input_error(where, "zeta must be in [0, 1], got {}", o.zeta);
  validate_march_options(o.cull_sigmas, o.panel_sigmas, o.min_transmittance, where);
  if (o.num_threads < 0) throw_input_error(where, "num_threads must be >= 0, got {}", o.num_threads);
  if (o.colour_term == ColourTerm::kComposite && !o.background_rgb)
    throw_input_error(where, "the composite colour term needs background_rgb (the backdrop's colour)");
  if (o.background_rgb && (!o.background_rgb->allFinite() || o.background_rgb->minCoeff() < 0.0 ||
                           o.background_rgb->maxCoeff() > 1.0))
    throw_input_error(where, "background_rgb must be RGB in [0, 1]");
}

// -------------------------------------------------------------- prior terms --

double pose_prior_energy(const Pose& pose, const EnergyOptions& o, PoseGradient* gradient) {
  const auto& dofs = pose_dofs();
  double e = 0.0;
  for (int k = 0; k < kNumPoseParams; ++k) {
    const double t = pose[k];
    const double over = std::max(0.0, t - dofs[static_cast<std::size_t>(k)].max_rad);
    const double under = std::max(0.0, dofs[static_cast<std::size_t>(k)].min_rad - t);
    e += o.lambda_limit * (over * over + under * under) + o.lambda_pose * pseudo_huber(t);
    if (gradient)
      (*gradient)[static_cast<std::size_t>(k)] +=
          o.lambda_limit * 2.0 * (over - under) + o.lambda_pose * pseudo_huber_derivative(t);
  }
  return e;
}

double smoothness_energy(const Pose& pose, const Pose& p1, const Pose& p2, const EnergyOptions& o,
                         PoseGradient* gradient) {
  double e = 0.0;
  for (int k = 0; k < kNumPoseParams; ++k) {
    const double r = p1[k] + o.zeta * (p1[k] - p2[k]) - pose[k];
    e += o.lambda_smooth * pseudo_huber(r);
    if (gradient) (*gradient)[static_cast<std::size_t>(k)] -= o.lambda_smooth * pseudo_huber_derivative(r);
  }
  return e;
}

// -------------------------------------------------------------------- views --

struct TileResult {
  double energy = 0;
  std::int64_t pairs = 0;
  std::vector<std::pair<int, Vec3>> grad;
};

struct PoseEnergy::View {
  mutable std::vector<TileResult> results;  // per tile, reused by each evaluation
  int n = 0;                      // grid side
  Vec3 origin = Vec3::Zero();     // camera centre, head frame
  std::vector<Eigen::Vector3d> ray;   // per cell, unit, head frame (zero when invalid)
  std::vector<std::uint8_t> valid;    // per cell
  int n_colours = 0;
  std::vector<float> dissimilarity;   // per cell × colour
  std::vector<float> background_dissimilarity;  // per cell; empty without EnergyOptions::background_rgb
  std::vector<Eigen::Vector3f> cell_rgb;        // per cell, RGB in [0, 1] (the composite term)
  struct Tile {
    int u0, v0, u1, v1;
    Eigen::Vector3d axis;
    double cos_half = 1, sin_half = 0;
    bool empty = true;
  };
  std::vector<Tile> tiles;
};

PoseEnergy::PoseEnergy(const BodyModel& body, std::span<const TrackerView> views, const EnergyOptions& options)
    : body_(body), options_(options) {
  options_.validate();
  if (views.empty()) throw InputError("tracker: no fisheye view given");
  // Distinct Gaussian colours: d is computed once per cell and colour.
  std::vector<Vec3> colours;
  std::vector<int> colour_of;
  for (const BodyGaussian& g : body_.gaussians()) {
    const Vec3 c = body_.appearance().colour_rgb[static_cast<std::size_t>(g.garment)];
    auto it = std::find_if(colours.begin(), colours.end(), [&](const Vec3& x) { return x == c; });
    if (it == colours.end()) {
      colours.push_back(c);
      it = colours.end() - 1;
    }
    colour_of.push_back(static_cast<int>(it - colours.begin()));
  }
  colour_index_ = colour_of;
  for (const BodyGaussian& g : body_.gaussians())
    gaussian_rgb_.push_back(body_.appearance().colour_rgb[static_cast<std::size_t>(g.garment)]);
  std::vector<Hsv> colour_hsv;
  for (const Vec3& c : colours) colour_hsv.push_back(rgb_to_hsv(c));

  const int n = options_.resolution;
  for (std::size_t vi = 0; vi < views.size(); ++vi) {
    const TrackerView& tv = views[vi];
    const int w = image_width(tv.camera), h = image_height(tv.camera);
    const std::string where = fmt::format("tracker view {}", vi);
    if (tv.image_bgr8.empty()) throw_input_error(where, "no image");
    if (tv.image_bgr8.type() != CV_8UC3 || tv.image_bgr8.cols != w || tv.image_bgr8.rows != h)
      throw_input_error(where, "expected a {}x{} BGR 8-bit image (the camera's size), got {}x{} with {} channels", w,
                        h, tv.image_bgr8.cols, tv.image_bgr8.rows, tv.image_bgr8.channels());
    cameras_.push_back(tv.camera);
    head_from_camera_.push_back(tv.head_from_camera);
    auto view = std::make_unique<View>();
    view->n = n;
    view->origin = tv.head_from_camera.translation;
    // The square crop around the lens.
    Vec2 centre(0.5 * (w - 1), 0.5 * (h - 1));
    std::optional<ImageCircle> circle;
    std::visit(
        [&](const auto& m) {
          using T = std::decay_t<decltype(m)>;
          if constexpr (std::is_same_v<T, OCamCamera>) {
            circle = m.image_circle;
            centre = circle ? circle->centre_px : Vec2(m.yc, m.xc);
          } else {
            centre = Vec2(m.cx, m.cy);
          }
        },
        tv.camera);
    const int side = std::min(w, h);
    const int u0 = std::clamp(static_cast<int>(std::lround(centre.x() + 0.5 - 0.5 * side)), 0, w - side);
    const int v0 = std::clamp(static_cast<int>(std::lround(centre.y() + 0.5 - 0.5 * side)), 0, h - side);
    cv::Mat cells;
    cv::resize(tv.image_bgr8(cv::Rect(u0, v0, side, side)), cells, cv::Size(n, n), 0, 0, cv::INTER_AREA);
    const double step = static_cast<double>(side) / n;
    const Mat3 r_hc = tv.head_from_camera.rotation_matrix();
    const std::size_t cells_n = static_cast<std::size_t>(n) * static_cast<std::size_t>(n);
    view->ray.assign(cells_n, Eigen::Vector3d::Zero());
    view->valid.assign(cells_n, 0);
    view->n_colours = static_cast<int>(colours.size());
    view->dissimilarity.assign(cells_n * colours.size(), 0.0f);
    int valid_cells = 0;
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const Vec2 uv(u0 - 0.5 + (i + 0.5) * step, v0 - 0.5 + (j + 0.5) * step);
        if (!in_image(tv.camera, uv)) continue;
        if (circle && !circle->contains(uv)) continue;
        const auto ray = unproject(tv.camera, uv);
        if (!ray || !ray->allFinite() || !(ray->norm() > 0.0)) continue;
        const std::size_t c = static_cast<std::size_t>(j) * static_cast<std::size_t>(n) + static_cast<std::size_t>(i);
        view->ray[c] = r_hc * ray->normalized();
        view->valid[c] = 1;
        ++valid_cells;
        const cv::Vec3b px = cells.at<cv::Vec3b>(j, i);
        const Hsv pixel = rgb_to_hsv(Vec3(px[2], px[1], px[0]) / 255.0);
        if (view->cell_rgb.empty()) view->cell_rgb.assign(cells_n, Eigen::Vector3f::Zero());
        view->cell_rgb[c] = Eigen::Vector3f(px[2], px[1], px[0]) / 255.0f;
        for (std::size_t k = 0; k < colours.size(); ++k)
          view->dissimilarity[c * colours.size() + k] = static_cast<float>(colour_dissimilarity(colour_hsv[k], pixel));
        if (options_.background_rgb) {
          if (view->background_dissimilarity.empty()) view->background_dissimilarity.assign(cells_n, 0.0f);
          view->background_dissimilarity[c] =
              static_cast<float>(colour_dissimilarity(rgb_to_hsv(*options_.background_rgb), pixel));
        }
      }
    if (valid_cells == 0) throw_input_error(where, "no pixel of the view lies inside the lens's field of view");
    lens_pixels_ += valid_cells;
    for (int ty = 0; ty < n; ty += kTile)
      for (int tx = 0; tx < n; tx += kTile) {
        View::Tile t{tx, ty, std::min(n, tx + kTile), std::min(n, ty + kTile), Eigen::Vector3d::Zero()};
        Eigen::Vector3d sum = Eigen::Vector3d::Zero();
        for (int v = t.v0; v < t.v1; ++v)
          for (int u = t.u0; u < t.u1; ++u) sum += view->ray[static_cast<std::size_t>(v * n + u)];
        if (sum.norm() > 0.0) {
          t.axis = sum.normalized();
          double min_cos = 1.0;
          for (int v = t.v0; v < t.v1; ++v)
            for (int u = t.u0; u < t.u1; ++u) {
              const std::size_t c = static_cast<std::size_t>(v * n + u);
              if (view->valid[c]) min_cos = std::min(min_cos, t.axis.dot(view->ray[c]));
            }
          const double half = std::acos(std::clamp(min_cos, -1.0, 1.0)) + 1e-9;
          t.cos_half = std::cos(half);
          t.sin_half = std::sin(half);
          t.empty = false;
        }
        view->tiles.push_back(t);
      }
    views_.push_back(std::move(view));
  }
}

PoseEnergy::~PoseEnergy() = default;

void PoseEnergy::set_previous_poses(const std::optional<Pose>& t1, const std::optional<Pose>& t2) {
  if (t1.has_value() != t2.has_value())
    throw InputError("tracker: the smoothness term needs both previous poses or neither");
  prev1_ = t1;
  prev2_ = t2;
}

void PoseEnergy::set_detections(const std::vector<std::vector<Detection>>& per_view) {
  if (per_view.size() != cameras_.size())
    throw_input_error("detections", "expected one list per view ({}), got {}", cameras_.size(), per_view.size());
  std::vector<DetectionRay> rays;
  for (std::size_t v = 0; v < per_view.size(); ++v)
    for (const Detection& d : per_view[v]) {
      const std::string_view name = label_name(d.label);
      if (!(d.confidence >= 0.0 && d.confidence <= 1.0))
        throw_input_error("detections", "view {}, {}: confidence must be in [0, 1], got {}", v, name, d.confidence);
      if (!d.pixel.allFinite()) throw_input_error("detections", "view {}, {}: the pixel is not finite", v, name);
      if (d.confidence == 0.0) continue;
      const auto ray = unproject(cameras_[v], d.pixel);
      if (!ray || !ray->allFinite())
        throw_input_error("detections", "view {}, {}: pixel ({}, {}) has no ray in the camera model", v, name,
                          d.pixel.x(), d.pixel.y());
      rays.push_back({d.label, head_from_camera_[v].translation,
                      head_from_camera_[v].rotation * ray->normalized(), d.confidence});
    }
  detections_ = std::move(rays);
}

int PoseEnergy::lens_pixels() const { return lens_pixels_; }
std::int64_t PoseEnergy::last_pairs() const { return last_pairs_; }

double PoseEnergy::colour_energy(std::span<const Vec3> mu, std::vector<Vec3>* gradient_mu,
                                 const Sampling* sampling) const {
  const auto& model = body_.gaussians();
  const std::size_t nq = model.size();
  if (mu.size() != nq) throw_input_error("tracker", "expected {} Gaussian centres, got {}", nq, mu.size());
  for (std::size_t q = 0; q < nq; ++q)
    if (!mu[q].allFinite()) throw_input_error("tracker", "Gaussian {}: centre is not finite", q);
  if (sampling && (!(sampling->pixel_fraction > 0.0 && sampling->pixel_fraction <= 1.0) ||
                   !(sampling->gaussian_dropout >= 0.0 && sampling->gaussian_dropout < 1.0)))
    throw InputError("tracker: sampling needs pixel_fraction in (0, 1] and gaussian_dropout in [0, 1)");
  const bool want_grad = gradient_mu != nullptr;
  std::vector<Vec3> grad_mu(want_grad ? nq : 0, Vec3::Zero());
  const double fraction = sampling ? sampling->pixel_fraction : 1.0;
  const double dropout = sampling ? sampling->gaussian_dropout : 0.0;
  const double scale = options_.colour_weight / lens_pixels_ / fraction;
  const double grad_scale = scale / (1.0 - dropout);
  const std::uint64_t seed = sampling ? sampling->seed : 0;
  double colour = 0.0;
  std::int64_t pairs = 0;

  for (std::size_t vi = 0; vi < views_.size(); ++vi) {
    const View& view = *views_[vi];
    // The view's two streams of draws (core/random.h): which cells of a tile,
    // and which Gaussians of a cell leave the gradient; a tile and a cell take
    // their own stream from these by counter, in any thread.
    const std::uint64_t tile_streams = stream_seed(seed, "energy tile cells", vi);
    const std::uint64_t cell_streams = stream_seed(seed, "energy cell gaussians", vi);
    // Per Gaussian: the cone of directions from the camera within the cull radius.
    struct Cone {
      Vec3 axis;
      double cos_a, sin_a;
      bool contains_origin;
      double cull_r2;
    };
    std::vector<Cone> cones(nq);
    for (std::size_t q = 0; q < nq; ++q) {
      const Vec3 m = mu[q] - view.origin;
      const double r = options_.cull_sigmas * model[q].sigma_m;
      const double dist = m.norm();
      Cone& c = cones[q];
      c.cull_r2 = r * r;
      c.contains_origin = dist <= r;
      c.axis = c.contains_origin ? Vec3::UnitZ() : Vec3(m / dist);
      c.sin_a = c.contains_origin ? 0.0 : r / dist;
      c.cos_a = c.contains_origin ? -1.0 : std::sqrt(std::max(0.0, 1.0 - c.sin_a * c.sin_a));
    }
    // Reused between calls (their capacity stays): no allocation per tile.
    std::vector<TileResult>& results = view.results;
    results.resize(view.tiles.size());
    for (TileResult& r : results) {
      r.energy = 0;
      r.pairs = 0;
      r.grad.clear();
    }
    const int n = view.n;
    const auto run_tile = [&](int ti) {
      const View::Tile& tile = view.tiles[static_cast<std::size_t>(ti)];
      TileResult& out = results[static_cast<std::size_t>(ti)];
      if (tile.empty) return;
      thread_local std::vector<int> list;
      list.clear();
      for (std::size_t q = 0; q < nq; ++q) {
        const Cone& c = cones[q];
        if (!c.contains_origin && tile.axis.dot(c.axis) < tile.cos_half * c.cos_a - tile.sin_half * c.sin_a) continue;
        list.push_back(static_cast<int>(q));
      }
      const bool has_bg = !view.background_dissimilarity.empty();
      const bool composite = options_.colour_term == ColourTerm::kComposite;
      const Vec3 bg = options_.background_rgb.value_or(Vec3::Zero());
      thread_local std::vector<double> vis;
      if (list.empty() && !has_bg) return;
      thread_local std::vector<Vec3> tile_grad;
      tile_grad.assign(list.size(), Vec3::Zero());
      thread_local std::vector<EnergyRayG> gs;
      thread_local std::vector<double> ga, gb;
      // The tile's cells in order; with sampling, the gap to the next drawn
      // cell is geometric (each cell drawn with probability `fraction`), so
      // the cost follows the drawn cells, not all of them.
      const int tile_w = tile.u1 - tile.u0, tile_cells = tile_w * (tile.v1 - tile.v0);
      const double log_skip = fraction < 1.0 ? std::log1p(-fraction) : 0.0;
      const std::uint64_t tile_key = splitmix64_at(tile_streams, static_cast<std::uint64_t>(ti));
      std::uint64_t draws = 0;
      const auto next_cell = [&](int c) {
        if (fraction >= 1.0) return c + 1;
        const double r = 1.0 - unit_draw(tile_key, draws++);  // (0, 1]
        return c + 1 + static_cast<int>(std::min(1e6, std::floor(std::log(r) / log_skip)));
      };
      for (int k = next_cell(-1); k < tile_cells; k = next_cell(k)) {
          const int v = tile.v0 + k / tile_w, u = tile.u0 + k % tile_w;
          const std::size_t cell = static_cast<std::size_t>(v * n + u);
          if (!view.valid[cell]) continue;
          const std::uint64_t key = dropout == 0.0 ? 0 : splitmix64_at(cell_streams, cell);
          const Vec3& dir = view.ray[cell];
          gs.clear();
          for (std::size_t l = 0; l < list.size(); ++l) {
            const std::size_t q = static_cast<std::size_t>(list[l]);
            const Vec3 m = mu[q] - view.origin;
            const double b = m.dot(dir);
            const double d2 = std::max(0.0, m.squaredNorm() - b * b);
            if (d2 > cones[q].cull_r2) continue;
            const double sigma = model[q].sigma_m;
            const double hi = b + kSupport * sigma;
            if (hi <= 0.0) continue;
            EnergyRayG g;
            g.b = b;
            g.sigma = sigma;
            g.k = kInvSqrt2 / sigma;
            g.inv_s2 = 1.0 / (sigma * sigma);
            // 0.5 · inv_s2 is 1/(2σ²) to the bit (a power-of-two scale).
            const RayGaussianTerms t =
                ray_gaussian_terms(b, d2, sigma, g.k, 0.5 * g.inv_s2, model[q].density_per_m);
            g.pk = t.peak;
            g.a = t.a;
            g.e0 = t.e0;
            // Its b-derivative's e^{−(bk)²} = 0 to 1.1e-7 where e0 = 1: no libm call either.
            const double bk = b * g.k;
            g.e0b = bk > 4.0 ? 0.0 : std::exp(-bk * bk);
            g.d = view.dissimilarity[cell * static_cast<std::size_t>(view.n_colours) +
                                     static_cast<std::size_t>(colour_index_[q])];
            g.lo = std::max(0.0, b - kSupport * sigma);
            g.hi = hi;
            g.slot = static_cast<int>(l);
            g.keep_gradient = dropout == 0.0 || unit_draw(key, q) >= dropout;
            gs.push_back(g);
          }
          double d_bg = has_bg ? view.background_dissimilarity[cell] : 0.0;
          if (composite) {
            // |C − I|², C = Σ V_q a_q + T(∞) background: a first march gives
            // C; the gradient march then weighs each Gaussian by
            // ∂|C − I|²/∂V_q = 2 (C − I)·a_q and the background by 2 (C − I)·bg.
            const Vec3 pixel = view.cell_rgb[cell].cast<double>();
            if (gs.empty()) {
              out.energy += (bg - pixel).squaredNorm();
              continue;
            }
            out.pairs += static_cast<std::int64_t>(gs.size());
            march(gs, ga, gb, options_.panel_sigmas, options_.min_transmittance, false, &vis);
            double tau_inf = 0.0;
            Vec3 c = Vec3::Zero();
            for (std::size_t i = 0; i < gs.size(); ++i) {
              tau_inf += gs[i].a * (1.0 + gs[i].e0);
              c += vis[i] * gaussian_rgb_[static_cast<std::size_t>(list[static_cast<std::size_t>(gs[i].slot)])];
            }
            c += std::exp(-tau_inf) * bg;
            const Vec3 residual = c - pixel;
            out.energy += residual.squaredNorm();
            if (!want_grad) continue;
            for (EnergyRayG& g : gs)
              g.d = 2.0 * residual.dot(gaussian_rgb_[static_cast<std::size_t>(list[static_cast<std::size_t>(g.slot)])]);
            d_bg = 2.0 * residual.dot(bg);
            march(gs, ga, gb, options_.panel_sigmas, options_.min_transmittance, true);
          } else {
            if (gs.empty()) {
              out.energy += d_bg;
              continue;
            }
            out.pairs += static_cast<std::int64_t>(gs.size());
            out.energy += march(gs, ga, gb, options_.panel_sigmas, options_.min_transmittance, want_grad);
          }
          // The background behind the body: d_bg · T(∞), T(∞) in closed form.
          double t_inf = 0.0;
          if (has_bg) {
            double tau_inf = 0.0;
            for (const EnergyRayG& g : gs) tau_inf += g.a * (1.0 + g.e0);
            t_inf = std::exp(-tau_inf);
            if (!composite) out.energy += d_bg * t_inf;
          }
          if (!want_grad) continue;
          for (std::size_t i = 0; i < gs.size(); ++i) {
            const EnergyRayG& g = gs[i];
            if (!g.keep_gradient) continue;
            const std::size_t l = static_cast<std::size_t>(g.slot);
            const Vec3 m = mu[static_cast<std::size_t>(list[l])] - view.origin;
            const Vec3 perp = m - g.b * dir;
            double a = ga[i], b = gb[i];
            if (has_bg) {
              // ∂T(∞)/∂μ_j = −T(∞) [n p_j e^{−b²/2σ²} − r⊥ τ_j(∞)/σ²]
              const double w = d_bg * t_inf;
              a -= w * g.pk * g.e0b;
              b += w * g.a * (1.0 + g.e0);
            }
            tile_grad[l] += a * dir + (b * g.inv_s2) * perp;
          }
        }
      if (want_grad)
        for (std::size_t l = 0; l < list.size(); ++l)
          if (!tile_grad[l].isZero(0.0)) out.grad.emplace_back(list[l], tile_grad[l]);
    };
    const int n_tiles = static_cast<int>(view.tiles.size());
    if (options_.num_threads == 1) {
      for (int t = 0; t < n_tiles; ++t) run_tile(t);
    } else {
      const int threads = options_.num_threads > 0 ? options_.num_threads : cv::getNumThreads();
      cv::parallel_for_(
          cv::Range(0, n_tiles),
          [&](const cv::Range& r) {
            for (int t = r.start; t < r.end; ++t) run_tile(t);
          },
          std::max(1, threads) * 4.0);
    }
    for (const TileResult& r : results) {
      colour += r.energy;
      pairs += r.pairs;
      for (const auto& [q, g] : r.grad) grad_mu[static_cast<std::size_t>(q)] += g;
    }
  }
  last_pairs_ = pairs;
  if (gradient_mu) {
    for (Vec3& g : grad_mu) g *= grad_scale;
    *gradient_mu = std::move(grad_mu);
  }
  return colour * scale;
}

EnergyTerms PoseEnergy::evaluate(const Pose& pose, PoseGradient* gradient, std::vector<Vec3>* colour_gradient_mu,
                                 const Sampling* sampling) const {
  for (int k = 0; k < kNumPoseParams; ++k)
    if (!std::isfinite(pose[k]))
      throw_input_error("tracker", "pose parameter {} ({}) is not finite", k, pose_dofs()[static_cast<std::size_t>(k)].name);
  const bool want_grad = gradient != nullptr || colour_gradient_mu != nullptr;
  std::array<Vec3, kNumPoseParams> axes;
  const auto frames = body_.joint_poses(Rigid3::identity(), pose, want_grad ? &axes : nullptr);
  const auto& model = body_.gaussians();
  const std::size_t nq = model.size();
  std::vector<Vec3> mu(nq);
  for (std::size_t q = 0; q < nq; ++q)
    mu[q] = frames[static_cast<std::size_t>(model[q].joint)] * model[q].centre_in_joint_m;
  std::vector<Vec3> grad_mu;
  EnergyTerms terms;
  terms.colour = colour_energy(mu, want_grad ? &grad_mu : nullptr, sampling);
  if (colour_gradient_mu) *colour_gradient_mu = grad_mu;
  // E_detection: label points (and the gradient of the term in them).
  std::array<Vec3, kNumLabels> grad_label;
  grad_label.fill(Vec3::Zero());
  std::array<Vec3, kNumLabels> label_point;
  if (!detections_.empty()) {
    double total_confidence = 0.0;
    for (const DetectionRay& d : detections_) total_confidence += d.confidence;
    const double inv_2s2 = 1.0 / (2.0 * kDetectionSigma * kDetectionSigma);
    for (int l = 0; l < kNumLabels; ++l)
      label_point[static_cast<std::size_t>(l)] =
          frames[static_cast<std::size_t>(kLabelJoint[static_cast<std::size_t>(l)])] * body_.label_offset(static_cast<Label>(l));
    for (const DetectionRay& d : detections_) {
      const std::size_t l = static_cast<std::size_t>(d.label);
      const Vec3 m = label_point[l] - d.origin;
      const Vec3 perp = m - m.dot(d.direction) * d.direction;
      const double tau = kDetectionDepth * std::exp(-perp.squaredNorm() * inv_2s2);
      const double w = options_.lambda_detection * d.confidence / total_confidence;
      terms.detection -= w * -std::expm1(-tau);
      // ∂(−w V)/∂p = −w e^{−τ} ∂τ/∂p = w e^{−τ} τ r⊥/σ²
      grad_label[l] += (w * std::exp(-tau) * tau * 2.0 * inv_2s2) * perp;
    }
  }
  if (gradient) {
    gradient->fill(0.0);
    // Force and moment of each joint's Gaussians, then summed up the tree
    // (parents precede children in core's joint order).
    std::array<Vec3, kNumJoints> force, moment;
    force.fill(Vec3::Zero());
    moment.fill(Vec3::Zero());
    for (std::size_t q = 0; q < nq; ++q) {
      const std::size_t j = static_cast<std::size_t>(model[q].joint);
      force[j] += grad_mu[q];
      moment[j] += mu[q].cross(grad_mu[q]);
    }
    if (!detections_.empty())
      for (int l = 0; l < kNumLabels; ++l) {
        const std::size_t j = static_cast<std::size_t>(kLabelJoint[static_cast<std::size_t>(l)]);
        force[j] += grad_label[static_cast<std::size_t>(l)];
        moment[j] += label_point[static_cast<std::size_t>(l)].cross(grad_label[static_cast<std::size_t>(l)]);
      }
    for (int j = kNumJoints - 1; j >= 1; --j) {
      const std::size_t p = static_cast<std::size_t>(kJointParent[static_cast<std::size_t>(j)]);
      force[p] += force[static_cast<std::size_t>(j)];
      moment[p] += moment[static_cast<std::size_t>(j)];
    }
    const auto& dofs = pose_dofs();
    for (int k = 0; k < kNumPoseParams; ++k) {
      const std::size_t j = static_cast<std::size_t>(dofs[static_cast<std::size_t>(k)].joint);
      const Vec3& pivot = frames[j].translation;
      (*gradient)[static_cast<std::size_t>(k)] =
          axes[static_cast<std::size_t>(k)].dot(moment[j] - pivot.cross(force[j]));
    }
  }
  terms.pose = pose_prior_energy(pose, options_, gradient);
  if (prev1_ && prev2_) terms.smooth = smoothness_energy(pose, *prev1_, *prev2_, options_, gradient);
  return terms;
}

}  // namespace egocap::tracker
