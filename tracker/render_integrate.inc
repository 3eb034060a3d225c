// The visibility march of tracker/render.cpp, included there three times:
// for the baseline target (x86-64: SSE2, each 8-lane vector below is lowered
// to two 4-lane halves), inside `#pragma GCC target("avx2")` (one 256-bit
// vector) and inside an AVX-512 target with EGOCAP_INTEGRATE_PAIRS (two
// Gaussians per 512-bit vector), selected at run time. Both compile the same source with
// the same IEEE operations in the same order per lane and no FMA (the AVX2
// and AVX-512 targets do not enable it, and the float code is written without fused
// operations), so both give the same bits: the image does not depend on the
// CPU the renderer runs on, nor on the thread count.
//
// Expects RayG, GlRule, kGl, kErfSaturation from the including file.

#include "tracker/simd_float.inc"

#ifdef EGOCAP_INTEGRATE_PAIRS
// Two Gaussians per 16-lane vector (AVX-512): lanes 0–7 the nodes of one,
// 8–15 of the next; each lane computes exactly what the 8-lane loop does, and
// τ takes the two halves in the loop's order, so the bits are the same.
using v16f = float __attribute__((vector_size(64)));
using v16i = std::int32_t __attribute__((vector_size(64)));
[[gnu::always_inline]] inline v16f concat(v8f a, v8f b) {
  return __builtin_shufflevector(a, b, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
}
[[gnu::always_inline]] inline v8f low_half(v16f a) { return __builtin_shufflevector(a, a, 0, 1, 2, 3, 4, 5, 6, 7); }
[[gnu::always_inline]] inline v8f high_half(v16f a) {
  return __builtin_shufflevector(a, a, 8, 9, 10, 11, 12, 13, 14, 15);
}
#endif

/// Integrates one ray: fills vis[i] (aligned with `gs`) and returns alpha.
/// `gs` is sorted here by support start.
double integrate(std::vector<RayG>& gs, std::vector<double>& vis, double panel_sigmas, int nodes, double min_t) {
  const GlRule& rule = kGl[static_cast<std::size_t>(nodes - 2)];
  const std::size_t m = gs.size();
  vis.assign(m, 0.0);
  if (m == 0) return 0.0;
  // Insertion sort by support start (a ray keeps a handful of Gaussians).
  for (std::size_t i = 1; i < m; ++i) {
    const RayG x = gs[i];
    std::size_t j = i;
    while (j > 0 && gs[j - 1].lo > x.lo) {
      gs[j] = gs[j - 1];
      --j;
    }
    gs[j] = x;
  }
  double tau_inf = 0.0;
  for (const RayG& g : gs) tau_inf += g.a * (1.0 + g.e0);
  const double alpha = -std::expm1(-tau_inf);

  // The march: panels [s, s + h] with h = panel_sigmas × the smallest σ of
  // the Gaussians whose support ±4σ overlaps the panel; gaps with no support
  // are skipped. At every node x one pass over the ray's Gaussians gives the
  // optical depth in closed form (erf) and, from the same exp(−u²), g_i(x) of
  // every Gaussian — so a Gaussian hidden behind another is integrated over
  // its visible front tail too. What lies beyond ±4σ of a lone Gaussian
  // (6.3e-5 of its mass) is lost. The nodes of a panel are evaluated 4 at a
  // time in float, relative to the panel start (|x − s| ≤ a few cm, so float
  // keeps u = (x − μ̄)/(√2σ) to ~1e-6).
  double hi_max = 0.0;
  for (const RayG& g : gs) hi_max = std::max(hi_max, g.hi);
  thread_local std::vector<std::size_t> act;
  thread_local std::vector<float> gval;  // per active Gaussian: g at its 8 nodes (unaligned, memcpy)
  act.resize(m);
  gval.resize(8 * m);
  // The per-ray constants of each Gaussian, rounded to float once per ray
  // (the same values the nodes used when they were converted per panel).
  struct Gf {
    float k, a, e0, pk;
  };
  thread_local std::vector<Gf> gf;
  gf.resize(m);
  for (std::size_t i = 0; i < m; ++i)
    gf[i] = {static_cast<float>(gs[i].k), static_cast<float>(gs[i].a), static_cast<float>(gs[i].e0),
             static_cast<float>(gs[i].pk)};
  // Node offsets (in units of h) and weights (in units of h), padded to 8
  // lanes with zero weight at the panel centre.
  float xs[8], ws[8];
  for (int q = 0; q < 8; ++q) {
    xs[q] = q < rule.n ? static_cast<float>(0.5 * (1.0 + rule.x[static_cast<std::size_t>(q)])) : 0.5f;
    ws[q] = q < rule.n ? static_cast<float>(0.5 * rule.w[static_cast<std::size_t>(q)]) : 0.0f;
  }
  const v8f xs8{xs[0], xs[1], xs[2], xs[3], xs[4], xs[5], xs[6], xs[7]};
  const v8f ws8{ws[0], ws[1], ws[2], ws[3], ws[4], ws[5], ws[6], ws[7]};
  const int last_lane = rule.n - 1;
  std::size_t first_open = 0;  // Gaussians before it have hi <= s
  double s = gs[0].lo;
  while (s < hi_max) {
    while (first_open < m && gs[first_open].hi <= s) ++first_open;
    double h = 1e300;
    bool covered = false;
    double next_lo = 1e300;
    for (std::size_t i = first_open; i < m; ++i) {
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
    for (std::size_t i = first_open; i < m && gs[i].lo < s + h; ++i)
      if (gs[i].lo > s) h = std::min(h, std::max(panel_sigmas * gs[i].sigma, gs[i].lo - s));
    // Gaussians saturated over the whole panel add a constant to τ; only the
    // others are visited at the nodes.
    double tau_const = 0.0;
    std::size_t n_act = 0;
    for (std::size_t i = 0; i < m; ++i) {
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
      for (std::size_t i = 0; i < m && alone; ++i)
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
    const float hf = static_cast<float>(h);
    const v8f x = xs8 * splat(hf);  // node offsets from s, metres
    v8f tau = splat(static_cast<float>(tau_const));
    std::size_t a = 0;
#ifdef EGOCAP_INTEGRATE_PAIRS
    const v16f x16 = concat(x, x);
    for (; a + 1 < n_act; a += 2) {
      const Gf& g = gf[act[a]];
      const Gf& g2 = gf[act[a + 1]];
      const auto pair = [](float v, float v2) { return concat(splat(v), splat(v2)); };
      const v16f db = pair(static_cast<float>(gs[act[a]].b - s), static_cast<float>(gs[act[a + 1]].b - s));
      const v16f k = pair(g.k, g2.k), ga = pair(g.a, g2.a), ge0 = pair(g.e0, g2.e0), pk = pair(g.pk, g2.pk);
      const v16f u = (x16 - db) * k;
      const v16f e = exp_nonpositive<v16f, v16i>(-(u * u));
      const v16f term = ga * (erf_from_exp<v16f, v16i>(u, e) + ge0);
      tau += low_half(term);
      tau += high_half(term);
      const v16f ge = pk * e;
      std::memcpy(&gval[8 * a], &ge, sizeof ge);
    }
#endif
    for (; a < n_act; ++a) {
      const Gf& g = gf[act[a]];
      const v8f db = splat(static_cast<float>(gs[act[a]].b - s)), k = splat(g.k);
      const v8f ga = splat(g.a), ge0 = splat(g.e0), pk = splat(g.pk);
      const v8f u = (x - db) * k;
      const v8f e = exp_nonpositive<v8f, v8i>(-(u * u));
      tau += ga * (erf_from_exp<v8f, v8i>(u, e) + ge0);
      const v8f ge = pk * e;
      std::memcpy(&gval[8 * a], &ge, sizeof ge);
    }
    const v8f t = exp_nonpositive<v8f, v8i>(-tau);
    const v8f wt = t * ws8 * splat(hf);
    for (std::size_t a = 0; a < n_act; ++a) {
      v8f ge;
      std::memcpy(&ge, &gval[8 * a], sizeof ge);
      vis[act[a]] += static_cast<double>(hsum(wt * ge));
    }
    const double t_last = t[last_lane];
    s += h;
    if (t_last < min_t) break;
  }
  return alpha;
}

