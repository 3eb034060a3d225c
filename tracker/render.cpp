#include "tracker/render.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <map>
#include <mutex>
#include <thread>

#include "core/error.h"
#include "tracker/gauss_legendre.h"
#include "tracker/transmittance.h"

// The 8-lane helpers of render_integrate.inc are internal and always inlined:
// their ABI (the baseline target passes 32-byte vectors in memory) never
// crosses a call. GCC reports it at the end of the file, hence file scope.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wpsabi"
#endif

namespace egocap::tracker {
namespace {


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
  const RayGaussianTerms t = ray_gaussian_terms(b, d2, g.sigma, g.k, g.inv_2s2, g.density);
  r.pk = t.peak;
  r.a = t.a;
  r.e0 = t.e0;
  r.lo = std::max(0.0, b - kSupportSigmas * g.sigma);
  r.hi = hi;
  r.slot = slot;
  out.push_back(r);
}

// The march (render_integrate.inc) in three builds of the same source: the
// baseline target, AVX2 and AVX-512 (x86-64 GCC only), chosen once at run
// time. Same bits from all (see the .inc; checked against the former
// 4-lane SSE renderer byte for byte on fisheye and pinhole body views).
namespace baseline {
#include "tracker/render_integrate.inc"
}  // namespace baseline
#if defined(__GNUC__) && !defined(__clang__) && (defined(__x86_64__) || defined(__i386__))
#define EGOCAP_RENDER_AVX2 1
#pragma GCC push_options
#pragma GCC target("avx2")
namespace avx2 {
#include "tracker/render_integrate.inc"
}  // namespace avx2
#pragma GCC pop_options
#pragma GCC push_options
#pragma GCC target("avx2,avx512f,avx512dq")
// AVX-512F brings FMA with it: keep products and sums separately rounded,
// as in the other two builds (GCC contracts a*b + c otherwise).
#pragma GCC optimize("fp-contract=off")
#define EGOCAP_INTEGRATE_PAIRS 1
namespace avx512 {
#include "tracker/render_integrate.inc"
}  // namespace avx512
#undef EGOCAP_INTEGRATE_PAIRS
#pragma GCC pop_options
#endif

int detect_march_isa() {
#ifdef EGOCAP_RENDER_AVX2
  if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq")) return 2;
  if (__builtin_cpu_supports("avx2")) return 1;
#endif
  return 0;
}
std::atomic<int>& selected_isa() {
  static std::atomic<int> isa{detect_march_isa()};
  return isa;
}

/// Integrates one ray: fills vis[i] (aligned with `gs`) and returns alpha.
/// `gs` is sorted here by support start.
double integrate(std::vector<RayG>& gs, std::vector<double>& vis, double panel_sigmas, int nodes, double min_t) {
#ifdef EGOCAP_RENDER_AVX2
  const int isa = selected_isa().load(std::memory_order_relaxed);
  if (isa == 2) return avx512::integrate(gs, vis, panel_sigmas, nodes, min_t);
  if (isa == 1) return avx2::integrate(gs, vis, panel_sigmas, nodes, min_t);
#endif
  return baseline::integrate(gs, vis, panel_sigmas, nodes, min_t);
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

void RenderOptions::validate(const std::string& where) const {
  const RenderOptions& o = *this;
  if (o.supersample < 1 || o.supersample > 8)
    throw_input_error(where, "supersample must be in [1, 8], got {}", o.supersample);
  validate_march_options(o.cull_sigmas, o.panel_sigmas, o.min_transmittance, where);
  if (o.quadrature_nodes < 2 || o.quadrature_nodes > 8)
    throw_input_error(where, "quadrature_nodes must be in [2, 8], got {}", o.quadrature_nodes);
  if (o.num_threads < 0) throw_input_error(where, "num_threads must be >= 0, got {}", o.num_threads);
}

MarchIsa best_march_isa() { return static_cast<MarchIsa>(detect_march_isa()); }
void set_march_isa(MarchIsa isa) {
  selected_isa().store(std::min(static_cast<int>(isa), detect_march_isa()));
}
MarchIsa march_isa() { return static_cast<MarchIsa>(selected_isa().load()); }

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
  options.validate();
  check_gaussians(gaussians);
  return render(gaussians, *cached_ray_table(camera, options.supersample), cam_from_world, options);
}

RenderResult render(const PosedBody& body, const CameraModel& camera, const Rigid3& cam_from_world,
                    const RenderOptions& options) {
  return render(std::span<const PosedGaussian>(body.gaussians), camera, cam_from_world, options);
}

RenderResult render(std::span<const PosedGaussian> gaussians, const RayTable& rays,
                    const Rigid3& cam_from_world, const RenderOptions& options) {
  RenderResult out;
  render_into(gaussians, rays, cam_from_world, options, out);
  return out;
}

void render_into(std::span<const PosedGaussian> gaussians, const RayTable& rays, const Rigid3& cam_from_world,
                 const RenderOptions& options, RenderResult& out) {
  options.validate();
  const int w = rays.width(), h = rays.height(), ss = rays.supersample();
  out.rays_integrated = 0;
  out.gaussian_ray_pairs = 0;
  if (options.want_colour)
    out.colour_bgr8.create(h, w, CV_8UC3);
  else
    out.colour_bgr8.release();
  out.alpha.create(h, w, CV_32F);
  out.garment_id.create(h, w, CV_8U);
  out.gaussian_id.create(h, w, CV_16U);
  out.valid.create(h, w, CV_8U);
  if (options.want_premultiplied)
    out.premultiplied_bgr.create(h, w, CV_32FC3);
  else
    out.premultiplied_bgr.release();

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
  const int n_samples = ss * ss;
  const double inv_samples = 1.0 / n_samples;
  const bool want_pm = options.want_premultiplied, want_colour = options.want_colour;

  // One output pixel: `n_valid` of its samples have a ray; premult and alpha
  // are the means over all samples (zero where no Gaussian was hit). Samples
  // without a ray show `outside`, the rest the body over the background.
  struct Row {
    cv::Vec3b* col;
    float* al;
    std::uint8_t* va;
    std::uint16_t* gi;
    std::uint8_t* ga;
    cv::Vec3f* pm;
  };
  const auto row_of = [&](int v) {
    return Row{want_colour ? out.colour_bgr8.ptr<cv::Vec3b>(v) : nullptr, out.alpha.ptr<float>(v), out.valid.ptr<std::uint8_t>(v),
               out.gaussian_id.ptr<std::uint16_t>(v), out.garment_id.ptr<std::uint8_t>(v),
               want_pm ? out.premultiplied_bgr.ptr<cv::Vec3f>(v) : nullptr};
  };
  const auto write_pixel = [&](const Row& row, int u, int n_valid, bool any_hit, const Vec3& premult, double alpha,
                               std::uint16_t gid, std::uint8_t garment) {
    if (!row.col) {
      // colour not requested
    } else if (!any_hit && n_valid == n_samples) {
      row.col[u] = bg_px;
    } else if (n_valid == 0) {
      row.col[u] = outside_px;
    } else {
      const double f_valid = n_valid * inv_samples;
      row.col[u] = to_bgr8(premult + (f_valid - alpha) * bg + (1.0 - f_valid) * outside);
    }
    row.al[u] = static_cast<float>(std::clamp(alpha, 0.0, 1.0));
    row.va[u] = n_valid > 0 ? 255 : 0;
    row.gi[u] = gid;
    row.ga[u] = garment;
    if (row.pm) row.pm[u] = cv::Vec3f(float(premult[2]), float(premult[1]), float(premult[0]));
  };
  const auto valid_samples = [&](int u, int v) {
    int n_valid = 0;
    for (int j = 0; j < ss; ++j)
      for (int i = 0; i < ss; ++i) n_valid += rays.valid(u, v, i, j) ? 1 : 0;
    return n_valid;
  };

  parallel_for(rays.tiles_x() * rays.tiles_y(), thread_count(options.num_threads), [&](int t) {
    const int tx = t % rays.tiles_x(), ty = t / rays.tiles_x();
    const int u0 = tx * RayTable::kTile, v0 = ty * RayTable::kTile;
    const int u1 = std::min(w, u0 + RayTable::kTile), v1 = std::min(h, v0 + RayTable::kTile);
    const auto& cone = rays.tile_cone(tx, ty);
    // Gaussians whose cull cone meets the tile's ray cone.
    thread_local std::vector<int> list;
    list.clear();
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
      // No Gaussian can reach a ray of this tile: background, no body. The
      // same bytes as write_pixel(row, u, n_valid, false, 0, 0, 0, 0), by rows
      // (most of a static view's tiles).
      const std::size_t n = static_cast<std::size_t>(u1 - u0);
      for (int v = v0; v < v1; ++v) {
        const Row row = row_of(v);
        std::memset(row.al + u0, 0, n * sizeof(float));
        std::memset(row.gi + u0, 0, n * sizeof(std::uint16_t));
        std::memset(row.ga + u0, 0, n);
        if (row.pm) std::memset(static_cast<void*>(row.pm + u0), 0, n * sizeof(cv::Vec3f));
        if (ss == 1 && !row.col) {
          for (int u = u0; u < u1; ++u) row.va[u] = rays.valid(u, v) ? 255 : 0;
        } else {
          for (int u = u0; u < u1; ++u) write_pixel(row, u, valid_samples(u, v), false, Vec3::Zero(), 0.0, 0, 0);
        }
      }
      return;
    }
    thread_local std::vector<CamGaussian> tile_gs;
    tile_gs.clear();
    for (const int q : list) tile_gs.push_back(cam[static_cast<std::size_t>(q)]);
    thread_local std::vector<RayG> active;
    thread_local std::vector<double> vis;
    thread_local std::vector<double> acc;  // Σ V over a pixel's samples, per listed Gaussian
    acc.assign(list.size(), 0.0);
    std::int64_t local_rays = 0, local_pairs = 0;
    for (int v = v0; v < v1; ++v) {
      const Row row = row_of(v);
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
        const double alpha = alpha_sum * inv_samples;
        premult *= inv_samples;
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
        write_pixel(row, u, n_valid, any_hit, premult, alpha, gid, garment);
      }
    }
    rays_integrated += local_rays;
    pairs += local_pairs;
  });
  out.rays_integrated = rays_integrated.load();
  out.gaussian_ray_pairs = pairs.load();
}

RayIntegral integrate_ray(std::span<const PosedGaussian> gaussians, const Vec3& origin, const Vec3& direction,
                          const RenderOptions& options) {
  options.validate();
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
