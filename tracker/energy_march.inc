// The energy's march along one ray (tracker/energy.cpp), included there once
// per ISA (baseline, AVX2+FMA, AVX-512 with two Gaussians per 16-lane
// vector: EGOCAP_ENERGY_PAIRS), each inside its own namespace, like the
// renderer's render_integrate.inc. It walks the same panels as the renderer
// (support ±4σ, width panel_sigmas × the smallest σ overlapping, supports
// starting inside a panel shrink it, 8 Gauss–Legendre nodes in float relative
// to the panel start) and at each node gets, in one pass over the ray's
// Gaussians, τ, T = exp(−τ), g_j, τ_j and D = Σ d_j g_j; a second pass adds
// each Gaussian's two gradient integrals (energy.h):
//   A_j = ∫ T [−D (p_j e^{−b²/2σ²} − g_j) + d_j g_j (s − b_j)/σ²] ds
//   B_j = ∫ T [D τ_j − d_j g_j] ds
// Gaussians saturated over a panel (wholly behind or ahead of it) keep a
// constant τ_j there and no g_j: they take −p_j e^{−b²/2σ²} W and τ_j W,
// with W = ∫_panel T D. Unlike the renderer, bits may differ between the two
// builds (FMA): the tracker needs no cross-CPU identity, only thread-count
// independence, which each build keeps.
//
// Expects EnergyRayG, GlRule, kGl, kErfSaturation from the including file.

#include "tracker/simd_float.inc"

#ifdef EGOCAP_ENERGY_PAIRS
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

/// Returns ∫ T D ds along the ray and adds A_j, B_j into a[i], b[i] (aligned
/// with `gs` after sorting; only where gs[i].keep_gradient). `gs` is sorted
/// here by support start. `want_gradient` false: energy only. `visibility`:
/// also V_j = ∫ T g_j ds per Gaussian (the renderer's, aligned with `gs`).
double march_energy(std::vector<EnergyRayG>& gs, std::vector<double>& grad_a, std::vector<double>& grad_b,
                    double panel_sigmas, double min_t, bool want_gradient, std::vector<double>* visibility) {
  const GlRule& rule = kGl[6];  // 8 nodes
  const std::size_t m = gs.size();
  grad_a.assign(m, 0.0);
  grad_b.assign(m, 0.0);
  if (visibility) visibility->assign(m, 0.0);
  if (m == 0) return 0.0;
  for (std::size_t i = 1; i < m; ++i) {
    const EnergyRayG x = gs[i];
    std::size_t j = i;
    while (j > 0 && gs[j - 1].lo > x.lo) {
      gs[j] = gs[j - 1];
      --j;
    }
    gs[j] = x;
  }
  double hi_max = 0.0;
  for (const EnergyRayG& g : gs) hi_max = std::max(hi_max, g.hi);
  thread_local std::vector<std::uint32_t> act, sat;
  thread_local std::vector<float> sat_tau;
  // Per active Gaussian: g_j and τ_j at the 8 nodes (floats, unaligned: memcpy).
  thread_local std::vector<float> gval, tval;
  act.resize(m);
  sat.resize(m);
  sat_tau.resize(m);
  gval.resize(8 * m);
  tval.resize(8 * m);
  float xs[8], ws[8];
  for (int q = 0; q < 8; ++q) {
    xs[q] = static_cast<float>(0.5 * (1.0 + rule.x[static_cast<std::size_t>(q)]));
    ws[q] = static_cast<float>(0.5 * rule.w[static_cast<std::size_t>(q)]);
  }
  const v8f xs8{xs[0], xs[1], xs[2], xs[3], xs[4], xs[5], xs[6], xs[7]};
  const v8f ws8{ws[0], ws[1], ws[2], ws[3], ws[4], ws[5], ws[6], ws[7]};
  double energy = 0.0;
  std::size_t first_open = 0;
  double s = gs[0].lo;
  while (s < hi_max) {
    while (first_open < m && gs[first_open].hi <= s) ++first_open;
    double h = 1e300;
    bool covered = false;
    double next_lo = 1e300;
    for (std::size_t i = first_open; i < m; ++i) {
      const EnergyRayG& g = gs[i];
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
    for (std::size_t i = first_open; i < m && gs[i].lo < s + h; ++i)
      if (gs[i].lo > s) h = std::min(h, std::max(panel_sigmas * gs[i].sigma, gs[i].lo - s));
    double tau_const = 0.0;
    std::size_t n_act = 0, n_sat = 0;
    for (std::size_t i = 0; i < m; ++i) {
      const EnergyRayG& g = gs[i];
      double c;
      if ((s - g.b) * g.k > kErfSaturation) {
        c = g.a * (1.0 + g.e0);
      } else if ((s + h - g.b) * g.k < -kErfSaturation) {
        c = g.a * (g.e0 - 1.0);
      } else {
        act[n_act++] = static_cast<std::uint32_t>(i);
        continue;
      }
      tau_const += c;
      sat[n_sat] = static_cast<std::uint32_t>(i);
      sat_tau[n_sat++] = static_cast<float>(c);
    }
    const float hf = static_cast<float>(h);
    const v8f x = xs8 * splat(hf);
    v8f tau = splat(static_cast<float>(tau_const));
    v8f dsum = splat(0.0f);
    std::size_t a0 = 0;
#ifdef EGOCAP_ENERGY_PAIRS
    // Two Gaussians per 16-lane vector: lanes 0–7 the nodes of one, 8–15 of the next.
    const v16f x16 = concat(x, x);
    for (; a0 + 1 < n_act; a0 += 2) {
      const EnergyRayG& g = gs[act[a0]];
      const EnergyRayG& g2 = gs[act[a0 + 1]];
      const auto pair = [](double v, double v2) { return concat(splat(static_cast<float>(v)), splat(static_cast<float>(v2))); };
      const v16f u = (x16 - pair(g.b - s, g2.b - s)) * pair(g.k, g2.k);
      const v16f e = exp_nonpositive<v16f, v16i>(-(u * u));
      const v16f tj = pair(g.a, g2.a) * (erf_from_exp<v16f, v16i>(u, e) + pair(g.e0, g2.e0));
      const v16f gj = pair(g.pk, g2.pk) * e;
      const v16f dg = pair(g.d, g2.d) * gj;
      tau += low_half(tj) + high_half(tj);
      dsum += low_half(dg) + high_half(dg);
      std::memcpy(&gval[8 * a0], &gj, sizeof gj);
      std::memcpy(&tval[8 * a0], &tj, sizeof tj);
    }
#endif
    for (std::size_t a = a0; a < n_act; ++a) {
      const EnergyRayG& g = gs[act[a]];
      const v8f db = splat(static_cast<float>(g.b - s));
      const v8f u = (x - db) * splat(static_cast<float>(g.k));
      const v8f e = exp_nonpositive<v8f, v8i>(-(u * u));
      const v8f tj = splat(static_cast<float>(g.a)) * (erf_from_exp<v8f, v8i>(u, e) + splat(static_cast<float>(g.e0)));
      const v8f gj = splat(static_cast<float>(g.pk)) * e;
      tau += tj;
      dsum += splat(static_cast<float>(g.d)) * gj;
      std::memcpy(&gval[8 * a], &gj, sizeof gj);
      std::memcpy(&tval[8 * a], &tj, sizeof tj);
    }
    const v8f t = exp_nonpositive<v8f, v8i>(-tau);
    const v8f wt = t * ws8 * splat(hf);
    const v8f wtd = wt * dsum;
    const double w_panel = static_cast<double>(hsum(wtd));
    energy += w_panel;
    if (visibility)
      for (std::size_t a = 0; a < n_act; ++a) {
        v8f gj;
        std::memcpy(&gj, &gval[8 * a], sizeof gj);
        (*visibility)[act[a]] += static_cast<double>(hsum(wt * gj));
      }
    if (want_gradient) {
      std::size_t b0 = 0;
#ifdef EGOCAP_ENERGY_PAIRS
      const v16f wt16 = concat(wt, wt), wtd16 = concat(wtd, wtd), x16b = concat(x, x);
      for (; b0 + 1 < n_act; b0 += 2) {
        const std::size_t i = act[b0], i2 = act[b0 + 1];
        const EnergyRayG& g = gs[i];
        const EnergyRayG& g2 = gs[i2];
        const auto pair = [](double v, double v2) { return concat(splat(static_cast<float>(v)), splat(static_cast<float>(v2))); };
        v16f gj, tj;
        std::memcpy(&gj, &gval[8 * b0], sizeof gj);
        std::memcpy(&tj, &tval[8 * b0], sizeof tj);
        const v16f d = pair(g.d, g2.d);
        const v16f xb = x16b - pair(g.b - s, g2.b - s);
        const v16f pe = pair(g.pk * g.e0b, g2.pk * g2.e0b);
        const v16f dg = d * gj;
        const v16f ia = wt16 * (dg * xb * pair(g.inv_s2, g2.inv_s2)) - wtd16 * (pe - gj);
        const v16f ib = wtd16 * tj - wt16 * dg;
        if (g.keep_gradient) {
          grad_a[i] += static_cast<double>(hsum(low_half(ia)));
          grad_b[i] += static_cast<double>(hsum(low_half(ib)));
        }
        if (g2.keep_gradient) {
          grad_a[i2] += static_cast<double>(hsum(high_half(ia)));
          grad_b[i2] += static_cast<double>(hsum(high_half(ib)));
        }
      }
#endif
      for (std::size_t a = b0; a < n_act; ++a) {
        const std::size_t i = act[a];
        const EnergyRayG& g = gs[i];
        if (!g.keep_gradient) continue;
        v8f gj, tj;
        std::memcpy(&gj, &gval[8 * a], sizeof gj);
        std::memcpy(&tj, &tval[8 * a], sizeof tj);
        const v8f d = splat(static_cast<float>(g.d));
        const v8f xb = x - splat(static_cast<float>(g.b - s));
        const v8f pe = splat(static_cast<float>(g.pk * g.e0b));
        const v8f ia = wt * (d * gj * xb * splat(static_cast<float>(g.inv_s2))) - wtd * (pe - gj);
        const v8f ib = wtd * tj - wt * d * gj;
        grad_a[i] += static_cast<double>(hsum(ia));
        grad_b[i] += static_cast<double>(hsum(ib));
      }
      for (std::size_t q = 0; q < n_sat; ++q) {
        const std::size_t i = sat[q];
        const EnergyRayG& g = gs[i];
        if (!g.keep_gradient) continue;
        grad_a[i] -= g.pk * g.e0b * w_panel;
        grad_b[i] += static_cast<double>(sat_tau[q]) * w_panel;
      }
    }
    const double t_last = t[7];
    s += h;
    if (t_last < min_t) break;
  }
  return energy;
}
