#include "tracker/render.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <map>
#include <mutex>
#include <thread>

#include "core/error.h"

namespace egocap::tracker {
namespace {

constexpr double kSqrtHalfPi = 1.25331413731550025121;  // √(π/2)
constexpr double kInvSqrt2 = 0.70710678118654752440;
/// |u| beyond which erf(u) is ±1 to 7.5e-7 (erfc(3.5) = 7.4e-7).
constexpr double kErfSaturation = 3.5;

// Gauss–Legendre rules on [-1, 1] with n = 2..6 nodes (exact to degree 2n − 1).
struct GlRule {
  int n;
  std::array<double, 6> x, w;
};
constexpr std::array<GlRule, 5> kGl = {{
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
}};

/// erf by Abramowitz & Stegun 7.1.26 (|error| ≤ 1.5e-7): one exp instead of
/// glibc's erf, in the per-node optical depth only (a 1.5e-7 error in erf
/// changes τ by < 1e-6, far below the quadrature's 2e-4).
/// `exp_minus_x2` = exp(−x²), which the caller also needs for g(x).
inline double erf_from_exp(double x, double exp_minus_x2) {
  const double ax = std::abs(x);
  const double t = 1.0 / (1.0 + 0.3275911 * ax);
  const double poly =
      t * (0.254829592 + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))));
  const double y = 1.0 - poly * exp_minus_x2;
  return x < 0.0 ? -y : y;
}

/// A Gaussian in the camera frame, with what every ray needs.
struct CamGaussian {
  Vec3 mu;
  double mu2;         // |μ|²
  double sigma;
  double inv_2s2;     // 1 / (2σ²)
  double k;           // 1 / (√2 σ)
  double density;
  double cull_r2;     // (cull_sigmas σ)²
  Vec3 cone_axis;     // μ / |μ|
  double cos_a = -1, sin_a = 0;  // half-angle of the directions within cull radius
  bool contains_origin = false;  // the camera lies within the cull radius
  Vec3 colour;        // RGB
  int garment;
};

/// A Gaussian along one ray.
struct RayG {
  double b, sigma, k, pk, a, e0, lo, hi;
  int slot;  // caller's index
};

CamGaussian to_camera(const PosedGaussian& g, const Rigid3& cam_from_world, double cull_sigmas) {
  CamGaussian c;
  c.mu = cam_from_world * g.centre_in_world;
  c.mu2 = c.mu.squaredNorm();
  c.sigma = g.sigma_m;
  c.inv_2s2 = 1.0 / (2.0 * g.sigma_m * g.sigma_m);
  c.k = kInvSqrt2 / g.sigma_m;
  c.density = g.density_per_m;
  const double r = cull_sigmas * g.sigma_m;
  c.cull_r2 = r * r;
  const double dist = std::sqrt(c.mu2);
  if (dist <= r) {
    c.contains_origin = true;
    c.cone_axis = Vec3::UnitZ();
  } else {
    c.cone_axis = c.mu / dist;
    c.sin_a = r / dist;
    c.cos_a = std::sqrt(std::max(0.0, 1.0 - c.sin_a * c.sin_a));
  }
  c.colour = g.colour_rgb;
  c.garment = static_cast<int>(g.garment);
  return c;
}

/// Adds a Gaussian to a ray's list if it passes within the cull radius and
/// part of its support lies in front of the origin. n is unit.
inline void consider(const CamGaussian& g, const Vec3& o, const Vec3& n, int slot, std::vector<RayG>& out) {
  const Vec3 m = g.mu - o;
  const double b = m.dot(n);
  const double m2 = (o.squaredNorm() == 0.0) ? g.mu2 : m.squaredNorm();
  const double d2 = std::max(0.0, m2 - b * b);
  if (d2 > g.cull_r2) return;
  const double hi = b + kSupportSigmas * g.sigma;
  if (hi <= 0.0) return;
  RayG r;
  r.b = b;
  r.sigma = g.sigma;
  r.k = g.k;
  r.pk = g.density * std::exp(-d2 * g.inv_2s2);
  r.a = r.pk * g.sigma * kSqrtHalfPi;
  r.e0 = std::erf(b * g.k);
  r.lo = std::max(0.0, b - kSupportSigmas * g.sigma);
  r.hi = hi;
  r.slot = slot;
  out.push_back(r);
}

/// Integrates one ray: fills vis[i] (aligned with `gs`) and returns alpha.
/// `gs` is sorted here by support start.
double integrate(std::vector<RayG>& gs, std::vector<double>& vis, double panel_sigmas, int nodes, double min_t) {
  const GlRule& rule = kGl[static_cast<std::size_t>(nodes - 2)];
  const std::size_t m = gs.size();
  vis.assign(m, 0.0);
  if (m == 0) return 0.0;
  std::sort(gs.begin(), gs.end(), [](const RayG& x, const RayG& y) { return x.lo < y.lo; });
  double tau_inf = 0.0;
  for (const RayG& g : gs) tau_inf += g.a * (1.0 + g.e0);
  const double alpha = -std::expm1(-tau_inf);

  // The march: panels [s, s + h] with h = panel_sigmas × the smallest σ of
  // the Gaussians whose support ±4σ overlaps the panel; gaps with no support
  // are skipped. At every node x one pass over the ray's Gaussians gives the
  // optical depth in closed form (erf; saturated to ±1 beyond ±4.95σ) and,
  // from the same exp(−u²), g_i(x) of every Gaussian within ±4.95σ — so a
  // Gaussian hidden behind another is integrated over its visible front tail
  // too. What lies beyond ±4σ of a lone Gaussian (6.3e-5 of its mass) is lost.
  double hi_max = 0.0;
  for (const RayG& g : gs) hi_max = std::max(hi_max, g.hi);
  thread_local std::vector<double> gval;
  thread_local std::vector<std::uint8_t> in_window;
  thread_local std::vector<std::size_t> act;
  act.resize(m);
  gval.assign(m, 0.0);
  in_window.assign(m, 0);
  const std::size_t mm = m;
  std::size_t first_open = 0;  // Gaussians before it have hi <= s
  double s = gs[0].lo;
  while (s < hi_max) {
    while (first_open < mm && gs[first_open].hi <= s) ++first_open;
    double h = 1e300;
    bool covered = false;
    double next_lo = 1e300;
    for (std::size_t i = first_open; i < mm; ++i) {
      const RayG& g = gs[i];
      if (g.lo > s) {
        next_lo = std::min(next_lo, g.lo);
        continue;
      }
      if (g.hi > s) {
        covered = true;
        h = std::min(h, panel_sigmas * g.sigma);
      }
    }
    if (!covered) {
      if (next_lo >= 1e300) break;
      s = next_lo;
      continue;
    }
    // Supports starting inside the panel may shrink it (sorted by lo).
    for (std::size_t i = first_open; i < mm && gs[i].lo < s + h; ++i)
      if (gs[i].lo > s) h = std::min(h, std::max(panel_sigmas * gs[i].sigma, gs[i].lo - s));
    // Gaussians saturated over the whole panel add a constant to τ; only the
    // others are visited at the nodes.
    double tau_const = 0.0;
    std::size_t n_act = 0;
    for (std::size_t i = 0; i < mm; ++i) {
      const RayG& g = gs[i];
      if ((s - g.b) * g.k > kErfSaturation) {
        tau_const += g.a * (1.0 + g.e0);
      } else if ((s + h - g.b) * g.k < -kErfSaturation) {
        tau_const += g.a * (g.e0 - 1.0);
      } else {
        act[n_act++] = i;
      }
    }
    // A lone unsaturated Gaussian: while every other one stays saturated,
    // dτ/dx = g(x) exactly, so ∫ T g dx = T(s) − T(E) in closed form up to
    // E = b + 4.95σ, where it saturates (halo rays grazing one Gaussian, the
    // front and back tails of a surface).
    if (n_act == 1) {
      const RayG& g = gs[act[0]];
      const double end = g.b + kErfSaturation / g.k;
      bool alone = true;
      for (std::size_t i = 0; i < mm && alone; ++i)
        if (i != act[0] && !((s - gs[i].b) * gs[i].k > kErfSaturation) && !((end - gs[i].b) * gs[i].k < -kErfSaturation))
          alone = false;
      if (alone) {
        const double u_s = (s - g.b) * g.k;
        const double erf_s = u_s < -kErfSaturation ? -1.0 : std::erf(u_s);
        const double tau_s = tau_const + g.a * (erf_s + g.e0);
        const double d_tau = g.a * (1.0 - erf_s);
        const double t_s = std::exp(-tau_s);
        vis[act[0]] += -t_s * std::expm1(-d_tau);
        s = end;
        if (t_s * std::exp(-d_tau) < min_t) break;
        continue;
      }
    }
    double t_last = 1.0;
    for (std::size_t q = 0; q < static_cast<std::size_t>(rule.n); ++q) {
      const double x = s + 0.5 * h * (1.0 + rule.x[q]);
      const double wt = 0.5 * h * rule.w[q];
      double tau = tau_const;
      for (std::size_t a = 0; a < n_act; ++a) {
        const std::size_t i = act[a];
        const RayG& g = gs[i];
        const double u = (x - g.b) * g.k;
        if (u > kErfSaturation) {
          tau += g.a * (1.0 + g.e0);
          in_window[i] = 0;
        } else if (u < -kErfSaturation) {
          tau += g.a * (g.e0 - 1.0);
          in_window[i] = 0;
        } else {
          const double e = std::exp(-u * u);
          tau += g.a * (erf_from_exp(u, e) + g.e0);
          gval[i] = g.pk * e;
          in_window[i] = 1;
        }
      }
      const double t = std::exp(-tau);
      for (std::size_t a = 0; a < n_act; ++a) {
        const std::size_t i = act[a];
        if (in_window[i]) vis[i] += wt * t * gval[i];
      }
      t_last = t;
    }
    s += h;
    if (t_last < min_t) break;
  }
  return alpha;
}

void validate(const RenderOptions& o) {
  if (o.supersample < 1 || o.supersample > 8)
    throw_input_error("RenderOptions", "supersample must be in [1, 8], got {}", o.supersample);
  if (!(o.cull_sigmas >= 1.0 && o.cull_sigmas <= 10.0))
    throw_input_error("RenderOptions", "cull_sigmas must be in [1, 10], got {}", o.cull_sigmas);
  if (!(o.panel_sigmas > 0.0 && o.panel_sigmas <= 4.0))
    throw_input_error("RenderOptions", "panel_sigmas must be in (0, 4], got {}", o.panel_sigmas);
  if (!(o.min_transmittance >= 0.0 && o.min_transmittance < 1.0))
    throw_input_error("RenderOptions", "min_transmittance must be in [0, 1), got {}", o.min_transmittance);
  if (o.quadrature_nodes < 2 || o.quadrature_nodes > 6)
    throw_input_error("RenderOptions", "quadrature_nodes must be in [2, 6], got {}", o.quadrature_nodes);
  if (o.num_threads < 0) throw_input_error("RenderOptions", "num_threads must be >= 0, got {}", o.num_threads);
}

void check_gaussians(std::span<const PosedGaussian> gaussians) {
  for (std::size_t q = 0; q < gaussians.size(); ++q) {
    const auto& g = gaussians[q];
    if (!(g.sigma_m > 0.0) || !(g.density_per_m >= 0.0) || !g.centre_in_world.allFinite())
      throw_input_error("render", "Gaussian {}: expected a finite centre, sigma > 0 and density >= 0 (got sigma {}, density {})",
                        q, g.sigma_m, g.density_per_m);
  }
}

int thread_count(int requested) {
  if (requested > 0) return requested;
  const unsigned hw = std::thread::hardware_concurrency();
  return hw == 0 ? 1 : static_cast<int>(hw);
}

template <typename F>
void parallel_for(int n, int threads, F&& f) {
  std::atomic<int> counter{0};
  auto worker = [&] {
    for (int i = counter.fetch_add(1); i < n; i = counter.fetch_add(1)) f(i);
  };
  threads = std::max(1, std::min(threads, n));
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& th : pool) th.join();
}

std::vector<double> camera_key(const CameraModel& camera, int supersample) {
  std::vector<double> key;
  std::visit(
      [&](const auto& m) {
        using T = std::decay_t<decltype(m)>;
        if constexpr (std::is_same_v<T, PinholeCamera>) {
          key = {0.0, double(m.width), double(m.height), m.fx, m.fy, m.cx, m.cy};
          key.insert(key.end(), m.distortion.begin(), m.distortion.end());
        } else {
          key = {1.0, double(m.width), double(m.height), m.xc, m.yc, m.c, m.d, m.e, m.max_angle_rad,
                 double(m.pol.size())};
          key.insert(key.end(), m.pol.begin(), m.pol.end());
          key.insert(key.end(), m.invpol.begin(), m.invpol.end());
        }
      },
      camera);
  key.push_back(double(supersample));
  return key;
}

}  // namespace

// ---------------------------------------------------------------- RayTable --

RayTable::RayTable(const CameraModel& camera, int supersample)
    : width_(image_width(camera)), height_(image_height(camera)), supersample_(supersample) {
  if (width_ <= 0 || height_ <= 0)
    throw_input_error("camera", "image size must be positive, got {}x{}", width_, height_);
  if (supersample < 1 || supersample > 8)
    throw_input_error("RayTable", "supersample must be in [1, 8], got {}", supersample);
  const std::size_t n = static_cast<std::size_t>(width_) * static_cast<std::size_t>(height_) *
                        static_cast<std::size_t>(supersample) * static_cast<std::size_t>(supersample);
  rays_.assign(n, Eigen::Vector3f::Zero());
  valid_.assign(n, 0);
  tiles_x_ = (width_ + kTile - 1) / kTile;
  tiles_y_ = (height_ + kTile - 1) / kTile;
  cones_.assign(static_cast<std::size_t>(tiles_x_ * tiles_y_), TileCone{});
  const int ss = supersample;
  parallel_for(tiles_x_ * tiles_y_, thread_count(0), [&](int t) {
    const int tx = t % tiles_x_, ty = t / tiles_x_;
    const int u0 = tx * kTile, v0 = ty * kTile;
    const int u1 = std::min(width_, u0 + kTile), v1 = std::min(height_, v0 + kTile);
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (int v = v0; v < v1; ++v)
      for (int u = u0; u < u1; ++u)
        for (int j = 0; j < ss; ++j)
          for (int i = 0; i < ss; ++i) {
            const Vec2 uv(u + (i + 0.5) / ss - 0.5, v + (j + 0.5) / ss - 0.5);
            const auto ray = egocap::unproject(camera, uv);
            if (!ray || !ray->allFinite()) continue;
            const std::size_t k = index(u, v, i, j);
            rays_[k] = ray->normalized().cast<float>();
            valid_[k] = 1;
            sum += rays_[k].cast<double>();
          }
    TileCone& cone = cones_[static_cast<std::size_t>(t)];
    if (sum.norm() == 0.0) return;
    cone.axis = sum.normalized();
    double min_cos = 1.0;
    for (int v = v0; v < v1; ++v)
      for (int u = u0; u < u1; ++u)
        for (int j = 0; j < ss; ++j)
          for (int i = 0; i < ss; ++i) {
            const std::size_t k = index(u, v, i, j);
            if (valid_[k]) min_cos = std::min(min_cos, cone.axis.dot(rays_[k].cast<double>().normalized()));
          }
    // Widen by 1e-5 rad for the float storage of the rays.
    const double half = std::acos(std::clamp(min_cos, -1.0, 1.0)) + 1e-5;
    cone.cos_half = std::cos(half);
    cone.sin_half = std::sin(half);
    cone.empty = false;
  });
  valid_mask_.create(height_, width_, CV_8U);
  for (int v = 0; v < height_; ++v) {
    auto* row = valid_mask_.ptr<std::uint8_t>(v);
    for (int u = 0; u < width_; ++u) row[u] = pixel_valid(u, v) ? 255 : 0;
  }
}

bool RayTable::pixel_valid(int u, int v) const {
  for (int j = 0; j < supersample_; ++j)
    for (int i = 0; i < supersample_; ++i)
      if (valid(u, v, i, j)) return true;
  return false;
}

std::shared_ptr<const RayTable> cached_ray_table(const CameraModel& camera, int supersample) {
  static std::mutex mutex;
  static std::map<std::vector<double>, std::shared_ptr<const RayTable>> cache;
  const auto key = camera_key(camera, supersample);
  {
    std::lock_guard lock(mutex);
    if (auto it = cache.find(key); it != cache.end()) return it->second;
  }
  auto table = std::make_shared<const RayTable>(camera, supersample);
  std::lock_guard lock(mutex);
  if (cache.size() >= 32) cache.clear();  // bounded: a studio has ~10 cameras
  cache.emplace(key, table);
  return table;
}

// ---------------------------------------------------------------- render --

RenderResult render(std::span<const PosedGaussian> gaussians, const CameraModel& camera,
                    const Rigid3& cam_from_world, const RenderOptions& options) {
  validate(options);
  check_gaussians(gaussians);
  return render(gaussians, *cached_ray_table(camera, options.supersample), cam_from_world, options);
}

RenderResult render(const PosedBody& body, const CameraModel& camera, const Rigid3& cam_from_world,
                    const RenderOptions& options) {
  return render(std::span<const PosedGaussian>(body.gaussians), camera, cam_from_world, options);
}

RenderResult render(std::span<const PosedGaussian> gaussians, const RayTable& rays,
                    const Rigid3& cam_from_world, const RenderOptions& options) {
  validate(options);
  const int w = rays.width(), h = rays.height(), ss = rays.supersample();
  RenderResult out;
  out.colour_bgr8.create(h, w, CV_8UC3);
  out.alpha.create(h, w, CV_32F);
  out.garment_id.create(h, w, CV_8U);
  out.gaussian_id.create(h, w, CV_16U);
  out.valid.create(h, w, CV_8U);
  if (options.want_premultiplied) out.premultiplied_bgr.create(h, w, CV_32FC3);

  check_gaussians(gaussians);
  std::vector<CamGaussian> cam;
  cam.reserve(gaussians.size());
  for (const auto& g : gaussians) cam.push_back(to_camera(g, cam_from_world, options.cull_sigmas));
  const Vec3 bg = options.background_rgb, outside = options.outside_rgb;
  std::atomic<std::int64_t> rays_integrated{0}, pairs{0};

  // Colour of a pixel with no body: a fraction f_valid of its samples has a ray.
  const auto to_bgr8 = [](const Vec3& rgb) {
    cv::Vec3b px;
    for (int c = 0; c < 3; ++c)
      px[c] = static_cast<std::uint8_t>(std::lround(255.0 * std::clamp(rgb[2 - c], 0.0, 1.0)));
    return px;
  };
  const cv::Vec3b bg_px = to_bgr8(bg), outside_px = to_bgr8(outside);

  parallel_for(rays.tiles_x() * rays.tiles_y(), thread_count(options.num_threads), [&](int t) {
    const int tx = t % rays.tiles_x(), ty = t / rays.tiles_x();
    const int u0 = tx * RayTable::kTile, v0 = ty * RayTable::kTile;
    const int u1 = std::min(w, u0 + RayTable::kTile), v1 = std::min(h, v0 + RayTable::kTile);
    const auto& cone = rays.tile_cone(tx, ty);
    // Gaussians whose cull cone meets the tile's ray cone.
    std::vector<int> list;
    if (!cone.empty)
      for (int q = 0; q < static_cast<int>(cam.size()); ++q) {
        const CamGaussian& g = cam[static_cast<std::size_t>(q)];
        if (!g.contains_origin) {
          const double cos_sum = cone.cos_half * g.cos_a - cone.sin_half * g.sin_a;
          if (cone.axis.dot(g.cone_axis) < cos_sum) continue;
        }
        list.push_back(q);
      }
    if (list.empty()) {
      // No Gaussian can reach a ray of this tile: background, no body.
      for (int v = v0; v < v1; ++v) {
        auto* col = out.colour_bgr8.ptr<cv::Vec3b>(v);
        auto* al = out.alpha.ptr<float>(v);
        auto* va = out.valid.ptr<std::uint8_t>(v);
        auto* gi = out.gaussian_id.ptr<std::uint16_t>(v);
        auto* ga = out.garment_id.ptr<std::uint8_t>(v);
        cv::Vec3f* pm = options.want_premultiplied ? out.premultiplied_bgr.ptr<cv::Vec3f>(v) : nullptr;
        for (int u = u0; u < u1; ++u) {
          int n_valid = 0;
          for (int j = 0; j < ss; ++j)
            for (int i = 0; i < ss; ++i) n_valid += rays.valid(u, v, i, j) ? 1 : 0;
          if (n_valid == ss * ss) {
            col[u] = bg_px;
          } else if (n_valid == 0) {
            col[u] = outside_px;
          } else {
            const double f_valid = n_valid / static_cast<double>(ss * ss);
            col[u] = to_bgr8(f_valid * bg + (1.0 - f_valid) * outside);
          }
          al[u] = 0.0f;
          va[u] = n_valid > 0 ? 255 : 0;
          gi[u] = 0;
          ga[u] = 0;
          if (pm) pm[u] = cv::Vec3f(0, 0, 0);
        }
      }
      return;
    }
    std::vector<CamGaussian> tile_gs;
    tile_gs.reserve(list.size());
    for (const int q : list) tile_gs.push_back(cam[static_cast<std::size_t>(q)]);
    std::vector<RayG> active;
    std::vector<double> vis;
    std::vector<double> acc(list.size(), 0.0);  // Σ V over a pixel's samples, per listed Gaussian
    std::int64_t local_rays = 0, local_pairs = 0;
    for (int v = v0; v < v1; ++v) {
      auto* col = out.colour_bgr8.ptr<cv::Vec3b>(v);
      auto* al = out.alpha.ptr<float>(v);
      auto* va = out.valid.ptr<std::uint8_t>(v);
      auto* gi = out.gaussian_id.ptr<std::uint16_t>(v);
      auto* ga = out.garment_id.ptr<std::uint8_t>(v);
      cv::Vec3f* pm = options.want_premultiplied ? out.premultiplied_bgr.ptr<cv::Vec3f>(v) : nullptr;
      for (int u = u0; u < u1; ++u) {
        Vec3 premult = Vec3::Zero();
        double alpha_sum = 0.0;
        int n_valid = 0;
        bool any_hit = false;
        for (int j = 0; j < ss; ++j)
          for (int i = 0; i < ss; ++i) {
            if (!rays.valid(u, v, i, j)) continue;
            ++n_valid;
            const Vec3 n = rays.ray(u, v, i, j).cast<double>();
            active.clear();
            for (std::size_t l = 0; l < tile_gs.size(); ++l)
              consider(tile_gs[l], Vec3::Zero(), n, static_cast<int>(l), active);
            if (active.empty()) continue;
            if (!any_hit) {
              std::fill(acc.begin(), acc.end(), 0.0);
              any_hit = true;
            }
            ++local_rays;
            local_pairs += static_cast<std::int64_t>(active.size());
            alpha_sum += integrate(active, vis, options.panel_sigmas, options.quadrature_nodes, options.min_transmittance);
            for (std::size_t a = 0; a < active.size(); ++a) {
              const std::size_t l = static_cast<std::size_t>(active[a].slot);
              acc[l] += vis[a];
              premult += vis[a] * tile_gs[l].colour;
            }
          }
        const double inv = 1.0 / (ss * ss);
        const double alpha = alpha_sum * inv;
        premult *= inv;
        // Samples without a ray show `outside`; the rest the body over bg.
        const double f_valid = n_valid * inv;
        col[u] = to_bgr8(premult + (f_valid - alpha) * bg + (1.0 - f_valid) * outside);
        al[u] = static_cast<float>(std::clamp(alpha, 0.0, 1.0));
        va[u] = n_valid > 0 ? 255 : 0;
        if (pm) pm[u] = cv::Vec3f(float(premult[2]), float(premult[1]), float(premult[0]));
        std::uint16_t gid = 0;
        std::uint8_t garment = 0;
        if (any_hit && alpha >= options.id_min_alpha) {
          std::array<double, kNumGarments> per_garment{};
          std::size_t best = 0;
          for (std::size_t l = 0; l < list.size(); ++l) {
            if (acc[l] > acc[best]) best = l;
            per_garment[static_cast<std::size_t>(tile_gs[l].garment)] += acc[l];
          }
          gid = static_cast<std::uint16_t>(list[best] + 1);
          garment = static_cast<std::uint8_t>(
              std::max_element(per_garment.begin() + 1, per_garment.end()) - per_garment.begin());
        }
        gi[u] = gid;
        ga[u] = garment;
      }
    }
    rays_integrated += local_rays;
    pairs += local_pairs;
  });
  out.rays_integrated = rays_integrated.load();
  out.gaussian_ray_pairs = pairs.load();
  return out;
}

RayIntegral integrate_ray(std::span<const PosedGaussian> gaussians, const Vec3& origin, const Vec3& direction,
                          const RenderOptions& options) {
  validate(options);
  if (!(direction.norm() > 0.0) || !direction.allFinite() || !origin.allFinite())
    throw_input_error("integrate_ray", "origin must be finite and direction non-zero");
  check_gaussians(gaussians);
  const Vec3 n = direction.normalized();
  std::vector<RayG> active;
  for (std::size_t q = 0; q < gaussians.size(); ++q) {
    const CamGaussian g = to_camera(gaussians[q], Rigid3::identity(), options.cull_sigmas);
    consider(g, origin, n, static_cast<int>(q), active);
  }
  std::vector<double> vis;
  RayIntegral out;
  out.visibility.assign(gaussians.size(), 0.0);
  out.alpha = integrate(active, vis, options.panel_sigmas, options.quadrature_nodes, options.min_transmittance);
  for (std::size_t a = 0; a < active.size(); ++a) {
    const std::size_t q = static_cast<std::size_t>(active[a].slot);
    out.visibility[q] = vis[a];
    out.colour_rgb += vis[a] * gaussians[q].colour_rgb;
  }
  return out;
}

}  // namespace egocap::tracker
