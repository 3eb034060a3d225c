#include "augment/recolour.h"

#include <algorithm>
#include <cfloat>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "augment/filters.h"
#include "core/error.h"

namespace egocap::augment {

void RecolourOptions::validate(const std::string& where) const {
  if (clusters < 2 || clusters >= kMaxGarments)
    throw_input_error(where, "recolour.clusters must be in [2, {}], got {}", kMaxGarments - 1, clusters);
  if (max_cluster_samples < 100)
    throw_input_error(where, "recolour.max_cluster_samples must be >= 100, got {}", max_cluster_samples);
  if (!(min_alpha > 0 && min_alpha <= 1))
    throw_input_error(where, "recolour.min_alpha must be in (0, 1], got {}", min_alpha);
  if (shading_radius_px < 1 || shading_radius_px > 64)
    throw_input_error(where, "recolour.shading_radius_px must be in [1, 64], got {}", shading_radius_px);
  if (!(shading_eps > 0)) throw_input_error(where, "recolour.shading_eps must be > 0, got {}", shading_eps);
  if (!(lightness_weight >= 0)) throw_input_error(where, "recolour.lightness_weight must be >= 0");
}

namespace {

bool skin_prior(const RecolourOptions& o, const cv::Vec3f& lab) {
  const double chroma = std::hypot(lab[1], lab[2]);
  const double hue = std::atan2(lab[2], lab[1]) * 180.0 / 3.14159265358979323846;
  return lab[0] >= o.skin_min_l && lab[0] <= o.skin_max_l && chroma >= o.skin_min_chroma &&
         chroma <= o.skin_max_chroma && hue >= o.skin_min_hue_deg && hue <= o.skin_max_hue_deg;
}

cv::Vec3f hsv_unit_bgr(double h, double s) {
  cv::Mat3f px(1, 1, cv::Vec3f(float(h), float(s), 1.f)), out;
  cv::cvtColor(px, out, cv::COLOR_HSV2BGR);
  return out(0, 0);
}

// Squared distance of a 3-vector from a centre, in float, summed left to right
// (((t0² + t1²) + t2²), each step rounded: what cv::hal::normL2Sqr_ gives for
// three floats).
inline float dist3(float x0, float x1, float x2, const float* c) {
  const float t0 = x0 - c[0], t1 = x1 - c[1], t2 = x2 - c[2];
  return t0 * t0 + t1 * t1 + t2 * t2;
}

// Lloyd's k-means of 3-vectors with k-means++ seeding, the same computation as
// cv::kmeans(data, K, labels, TermCriteria(EPS + COUNT, max_iter, eps),
// attempts, KMEANS_PP_CENTERS, centres) with `rng` as OpenCV's RNG: the same
// random draws (first seed (unsigned)rng % N; each further seed the best of 3
// candidates drawn with probability ∝ the squared distance to the nearest
// seed, candidate sum of squared distances lowest wins), the same float
// arithmetic (centre sums in float in sample order, squared distances as
// dist3, nearest centre = first of the smallest), the same stopping rule
// (after `max_iter` assignment rounds or when no centre moved more than eps),
// the same empty-cluster repair (the farthest member of the largest cluster
// moves), and the attempt with the lowest compactness (cv::sum of the squared
// distances) wins. So the centres are cv::kmeans's, without its per-sample
// function calls and AoS loops (~5× less, FIELD-NOTES). Writes K × 3 centres.
void kmeans3(const std::vector<cv::Vec3f>& pts, int K, int max_iter, double eps, int attempts, cv::RNG& rng,
             float* best_centres) {
  const int N = static_cast<int>(pts.size());
  CV_Assert(K >= 1 && K <= kMaxGarments && N >= K);
  std::vector<float> x0(N), x1(N), x2(N), dist(N), tdist(N), tdist2(N);
  for (int i = 0; i < N; ++i) x0[i] = pts[i][0], x1[i] = pts[i][1], x2[i] = pts[i][2];
  std::vector<int> labels(N);
  std::vector<double> d2(N);
  max_iter = std::min(std::max(max_iter, 2), 100);
  const double eps2 = std::max(eps, 0.0) * std::max(eps, 0.0);
  if (K == 1) attempts = 1, max_iter = 2;
  double best = DBL_MAX;
  float c[3 * kMaxGarments], old[3 * kMaxGarments];
  int count[kMaxGarments];
  auto assign = [&] {
    for (int i = 0; i < N; ++i) {
      float bd = dist3(x0[i], x1[i], x2[i], c);
      int bk = 0;
      for (int k = 1; k < K; ++k) {
        const float d = dist3(x0[i], x1[i], x2[i], c + 3 * k);
        if (d < bd) bd = d, bk = k;
      }
      labels[i] = bk;
    }
  };
  for (int a = 0; a < std::max(attempts, 1); ++a) {
    // k-means++ seeding
    {
      int seed[kMaxGarments];
      seed[0] = static_cast<int>(static_cast<unsigned>(rng) % static_cast<unsigned>(N));
      double sum0 = 0;
      for (int i = 0; i < N; ++i) {
        const float p[3] = {x0[seed[0]], x1[seed[0]], x2[seed[0]]};
        dist[i] = dist3(x0[i], x1[i], x2[i], p);
        sum0 += dist[i];
      }
      float* cur = dist.data();
      float* best_t = tdist.data();
      float* cand = tdist2.data();
      for (int k = 1; k < K; ++k) {
        double best_sum = DBL_MAX;
        int best_i = -1;
        for (int trial = 0; trial < 3; ++trial) {
          double p = double(rng) * sum0;
          int ci = 0;
          for (; ci < N - 1; ++ci)
            if ((p -= cur[ci]) <= 0) break;
          const float q[3] = {x0[ci], x1[ci], x2[ci]};
          double s = 0;
          for (int i = 0; i < N; ++i) cand[i] = std::min(dist3(x0[i], x1[i], x2[i], q), cur[i]);
          for (int i = 0; i < N; ++i) s += cand[i];
          if (s < best_sum) best_sum = s, best_i = ci, std::swap(best_t, cand);
        }
        seed[k] = best_i;
        sum0 = best_sum;
        std::swap(cur, best_t);
      }
      for (int k = 0; k < K; ++k) c[3 * k] = x0[seed[k]], c[3 * k + 1] = x1[seed[k]], c[3 * k + 2] = x2[seed[k]];
    }
    for (int iter = 1;; ++iter) {
      if (iter > 1) {
        // new centres: member means (float sums in sample order)
        std::copy(c, c + 3 * K, old);
        std::fill(c, c + 3 * K, 0.f);
        std::fill(count, count + K, 0);
        for (int i = 0; i < N; ++i) {
          float* ce = c + 3 * labels[i];
          ce[0] += x0[i], ce[1] += x1[i], ce[2] += x2[i];
          ++count[labels[i]];
        }
        for (int k = 0; k < K; ++k) {
          if (count[k]) continue;
          // empty: the farthest member of the largest cluster moves here
          int big = 0;
          for (int k1 = 1; k1 < K; ++k1)
            if (count[big] < count[k1]) big = k1;
          const float inv = 1.f / float(count[big]);
          const float m[3] = {c[3 * big] * inv, c[3 * big + 1] * inv, c[3 * big + 2] * inv};
          double far_d = 0;
          int far_i = -1;
          for (int i = 0; i < N; ++i) {
            if (labels[i] != big) continue;
            const double d = dist3(x0[i], x1[i], x2[i], m);
            if (far_d <= d) far_d = d, far_i = i;
          }
          --count[big], ++count[k];
          labels[far_i] = k;
          const float v[3] = {x0[far_i], x1[far_i], x2[far_i]};
          for (int j = 0; j < 3; ++j) c[3 * big + j] -= v[j], c[3 * k + j] += v[j];
        }
      }
      double shift = iter == 1 ? DBL_MAX : 0.0;
      if (iter > 1)
        for (int k = 0; k < K; ++k) {
          const float inv = 1.f / float(count[k]);
          double d = 0;
          for (int j = 0; j < 3; ++j) {
            c[3 * k + j] *= inv;
            const double t = c[3 * k + j] - old[3 * k + j];
            d += t * t;
          }
          shift = std::max(shift, d);
        }
      if (iter == max_iter || shift <= eps2) break;
      assign();
    }
    for (int i = 0; i < N; ++i) d2[i] = dist3(x0[i], x1[i], x2[i], c + 3 * labels[i]);
    const double compactness = cv::sum(cv::Mat(1, N, CV_64F, d2.data()))[0];
    if (compactness < best) {
      best = compactness;
      std::copy(c, c + 3 * K, best_centres);
    }
  }
}

}  // namespace

cv::Mat kmeans_pp_centres(const std::vector<cv::Vec3f>& samples, int k, int max_iter, double eps, int attempts,
                          uint64_t seed) {
  cv::Mat centres(k, 3, CV_32F);
  cv::RNG rng(seed);
  kmeans3(samples, k, max_iter, eps, attempts, rng, centres.ptr<float>());
  return centres;
}

void decompose_foreground(const cv::Mat& fg, const cv::Mat& alpha, const RecolourOptions& o,
                          IntrinsicFrame& f, const cv::Mat& garment_mask, const std::vector<int>& skin_ids) {
  CV_Assert(fg.type() == CV_32FC3 && alpha.type() == CV_32F && fg.size() == alpha.size());
  if (!garment_mask.empty() && (garment_mask.type() != CV_8U || garment_mask.size() != fg.size()))
    throw_input_error("garment mask", "expected an 8-bit id image of {}x{}, got type {} {}x{}", fg.cols,
                      fg.rows, garment_mask.type(), garment_mask.cols, garment_mask.rows);
  const int W = fg.cols, H = fg.rows;
  const float amin = float(o.min_alpha);
  // The foreground (α ≥ min_alpha): its bounding box first (a scan of α only).
  int x_lo = W, x_hi = -1, y_lo = H, y_hi = -1;
  for (int y = 0; y < H; ++y) {
    const float* a = alpha.ptr<float>(y);
    int x0 = 0, x1 = W;
    while (x0 < W && !(a[x0] >= amin)) ++x0;
    if (x0 == W) continue;
    while (!(a[x1 - 1] >= amin)) --x1;
    x_lo = std::min(x_lo, x0), x_hi = std::max(x_hi, x1 - 1), y_lo = std::min(y_lo, y), y_hi = y;
  }
  // Everything below works on the foreground's bounding box, padded by the
  // guided filter's reach (2r): outside it there is no foreground. Scratch
  // images (luma, log_luma) are valid on the box only.
  cv::Rect roi(0, 0, std::min(W, 1), std::min(H, 1));
  if (x_hi >= 0) {
    const int pad = 2 * o.shading_radius_px + 2;
    roi = cv::Rect(x_lo - pad, y_lo - pad, x_hi - x_lo + 1 + 2 * pad, y_hi - y_lo + 1 + 2 * pad) &
          cv::Rect(0, 0, W, H);
  }
  const int x0 = roi.x, x1 = roi.x + roi.width, y0 = roi.y, y1 = roi.y + roi.height;
  // Y of the unpremultiplied foreground (≥ 1) on its pixels, 0 elsewhere.
  f.luma.create(fg.size(), CV_32F);
  int64_t n_fg = 0;
  for (int y = y0; y < y1; ++y) {
    const float* p = fg.ptr<float>(y);
    const float* a = alpha.ptr<float>(y);
    float* l = f.luma.ptr<float>(y);
    for (int x = x0; x < x1; ++x) {
      const bool in = a[x] >= amin;
      l[x] = in ? std::max(1.f, luma(p[3 * x], p[3 * x + 1], p[3 * x + 2]) / a[x]) : 0.f;
      n_fg += in;
    }
  }
  // log Y (vectorised cv::log) on the box; outside the foreground the mean log Y
  // (a neutral value for the guided filter).
  f.log_luma.create(fg.size(), CV_32F);
  {
    cv::Mat lum = f.luma(roi), lg = f.log_luma(roi);
    cv::max(lum, 1.f, lg);  // ≥ 1 so that the log is finite; off-foreground values are replaced just below
    cv::log(lg, lg);
    double sum_log = 0;
    for (int y = 0; y < roi.height; ++y) {
      const float* l = lum.ptr<float>(y);
      const float* g = lg.ptr<float>(y);
      for (int x = 0; x < roi.width; ++x)
        if (l[x] > 0) sum_log += g[x];
    }
    const float mean_log = n_fg ? float(sum_log / double(n_fg)) : 0.f;
    for (int y = 0; y < roi.height; ++y) {
      const float* l = lum.ptr<float>(y);
      float* g = lg.ptr<float>(y);
      for (int x = 0; x < roi.width; ++x) g[x] = l[x] > 0 ? g[x] : mean_log;
    }
  }
  // Shading S = exp(G(log Y)); f.work holds G(log Y) on the box.
  guided_filter_gray(f.log_luma(roi), f.log_luma(roi), o.shading_radius_px, o.shading_eps, f.work, f.scratch);
  f.shading.create(fg.size(), CV_32F);
  f.shading.setTo(0);
  {
    cv::Mat sh = f.shading(roi);
    cv::exp(f.work, sh);
    for (int y = 0; y < roi.height; ++y) {
      const float* l = f.luma.ptr<float>(y + roi.y) + roi.x;
      float* s = sh.ptr<float>(y);
      for (int x = 0; x < roi.width; ++x) s[x] = l[x] > 0 ? s[x] : 0.f;
    }
  }

  // Garment map.
  f.garment.create(fg.size(), CV_8U);
  f.garment.setTo(0);
  f.garments = {};
  // CIE Lab (D65, sRGB primaries and transfer: cv::COLOR_BGR2Lab's
  // definition, L in 0..100, a and b unscaled) of the unpremultiplied
  // foreground rounded to 8 bits, on its pixels only: the transfer through a
  // 256-entry table, the cube root through a 4096-segment linear table
  // (error < 1e-3 in L, far below the cluster and skin-prior scales). ~10×
  // cheaper than cv::cvtColor's 8-bit Lab on the foreground's box.
  static const auto tables = [] {
    struct T {
      std::array<float, 256> linear;
      std::array<float, 4098> cbrt;  // f(t) at t = i / 4096, one spare entry
    } t{};
    for (int v = 0; v < 256; ++v) {
      const double c = v / 255.0;
      t.linear[v] = float(c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4));
    }
    for (int i = 0; i < 4098; ++i) {
      const double x = i / 4096.0;
      t.cbrt[i] = float(x > 0.008856 ? std::cbrt(x) : 7.787 * x + 16.0 / 116.0);
    }
    return t;
  }();
  auto lab_f = [](float t) {
    const float u = std::clamp(t, 0.f, 1.f) * 4096.f;
    const int i = static_cast<int>(u);
    return tables.cbrt[i] + (u - float(i)) * (tables.cbrt[i + 1] - tables.cbrt[i]);
  };
  auto lab_of = [&](const float* p, float a) {
    const float inv = 1.f / a;
    float c[3];
    for (int ch = 0; ch < 3; ++ch) c[ch] = tables.linear[cv::saturate_cast<uchar>(std::min(255.f, p[ch] * inv))];
    const float B = c[0], G = c[1], R = c[2];
    const float X = (0.412453f * R + 0.357580f * G + 0.180423f * B) * (1.f / 0.950456f);
    const float Y = 0.212671f * R + 0.715160f * G + 0.072169f * B;
    const float Z = (0.019334f * R + 0.119193f * G + 0.950227f * B) * (1.f / 1.088754f);
    const float fx = lab_f(X), fy = lab_f(Y), fz = lab_f(Z);
    return cv::Vec3f(116.f * fy - 16.f, 500.f * (fx - fy), 200.f * (fy - fz));
  };
  const float wl = float(o.lightness_weight);

  // Without a mask: k-means on a fixed-stride subsample of the foreground
  // pixels (in raster order), seeded deterministically so that the clusters
  // depend on the image only (reproducible re-rendering).
  const bool use_mask = !garment_mask.empty();
  int k = 0;
  std::array<float, 3 * kMaxGarments> centres{};
  if (use_mask) {
    for (int id : skin_ids)
      if (id > 0 && id < kMaxGarments) f.garments[id].skin = true;
  } else if (x_hi >= 0) {
    const int64_t stride = std::max<int64_t>(1, n_fg / o.max_cluster_samples);
    std::vector<cv::Vec3f>& samples = f.samples;
    samples.clear();
    samples.reserve(n_fg / stride + 1);
    int64_t i = 0;
    for (int y = y0; y < y1; ++y) {
      const float* l = f.luma.ptr<float>(y);
      const float* p = fg.ptr<float>(y);
      const float* a = alpha.ptr<float>(y);
      for (int x = x0; x < x1; ++x)
        if (l[x] > 0 && (i++ % stride) == 0) {
          const cv::Vec3f lab = lab_of(p + 3 * x, a[x]);
          samples.emplace_back(wl * lab[0], lab[1], lab[2]);
        }
    }
    k = std::min<int>(o.clusters, static_cast<int>(samples.size()));
    cv::RNG rng(0x9e3779b97f4a7c15ull);
    kmeans3(samples, k, 30, 0.05, 2, rng, centres.data());
  }

  // One pass over the foreground: Lab, garment slot (mask id or nearest
  // centre, the first of the nearest), per-garment statistics (Lab centre,
  // mean reflectance luminance, histogram of Y for the p98).
  std::array<double, kMaxGarments> sum_l{}, sum_a{}, sum_b{}, sum_r{};
  std::vector<std::array<int, 256>> hist(kMaxGarments);
  for (auto& h : hist) h.fill(0);
  for (int y = y0; y < y1 && x_hi >= 0; ++y) {
    const float* l = f.luma.ptr<float>(y);
    const float* p = fg.ptr<float>(y);
    const float* a = alpha.ptr<float>(y);
    const float* s = f.shading.ptr<float>(y);
    const uchar* m = use_mask ? garment_mask.ptr<uchar>(y) : nullptr;
    uchar* g = f.garment.ptr<uchar>(y);
    for (int x = x0; x < x1; ++x) {
      if (!(l[x] > 0)) continue;
      int id = 0;
      if (use_mask) {
        if (m[x] > 0 && m[x] < kMaxGarments) id = m[x];
        if (!id) continue;
      }
      const cv::Vec3f lab = lab_of(p + 3 * x, a[x]);
      if (!use_mask) {
        const float v0 = wl * lab[0];
        float bd = dist3(v0, lab[1], lab[2], centres.data());
        for (int c = 1; c < k; ++c) {
          const float d = dist3(v0, lab[1], lab[2], centres.data() + 3 * c);
          if (d < bd) bd = d, id = c;
        }
        ++id;
      }
      g[x] = static_cast<uchar>(id);
      GarmentInfo& gi = f.garments[id];
      ++gi.pixels;
      sum_l[id] += lab[0], sum_a[id] += lab[1], sum_b[id] += lab[2];
      sum_r[id] += l[x] / s[x];
      ++hist[id][std::min(255, static_cast<int>(l[x]))];
    }
  }
  std::array<float, kMaxGarments> log_mean{};
  for (int id = 1; id < kMaxGarments; ++id) {
    GarmentInfo& gi = f.garments[id];
    if (!gi.pixels) continue;
    gi.lab_centre = cv::Vec3f(float(sum_l[id] / gi.pixels), float(sum_a[id] / gi.pixels),
                              float(sum_b[id] / gi.pixels));
    if (!use_mask) gi.skin = skin_prior(o, gi.lab_centre);
    gi.mean_reflectance_luma = float(sum_r[id] / gi.pixels);
    log_mean[id] = std::log(gi.mean_reflectance_luma);
    int acc = 0;
    const int target = static_cast<int>(std::ceil(0.98 * gi.pixels));
    for (int v = 0; v < 256; ++v)
      if ((acc += hist[id][v]) >= target) {
        gi.p98_luma = float(v + 1);
        break;
      }
  }
  // log(ℓ(R)/ℓ(m_g)) = log Y − G(log Y) − log ℓ(m_g)   (log S = G(log Y))
  f.log_rel.create(fg.size(), CV_32F);
  f.log_rel.setTo(0);
  for (int y = y0; y < y1; ++y) {
    const uchar* g = f.garment.ptr<uchar>(y);
    const float* lg = f.log_luma.ptr<float>(y);
    const float* gs = f.work.ptr<float>(y - y0) - x0;
    float* r = f.log_rel.ptr<float>(y);
    for (int x = x0; x < x1; ++x)
      if (g[x]) r[x] = lg[x] - gs[x] - log_mean[g[x]];
  }
}

bool recolour_targets(const IntrinsicFrame& f, const RecolourPlan& plan, RecolourTargets& t) {
  t = {};
  bool any = false;
  for (int id = 1; id < kMaxGarments; ++id) {
    const GarmentInfo& gi = f.garments[id];
    const GarmentRecolour& r = plan[id];
    if (!r.enabled || gi.skin || gi.pixels == 0) continue;
    const cv::Vec3f c = hsv_unit_bgr(r.hue_deg, r.saturation);
    const float lc = luma(c[0], c[1], c[2]);
    float chat[3] = {c[0] / lc, c[1] / lc, c[2] / lc};
    const float mx = std::max({chat[0], chat[1], chat[2]});
    const float peak = float(r.brightness) * gi.p98_luma;
    float w = 1.f;
    if (mx > 1.f && peak > 0.f) w = std::clamp((255.f / peak - 1.f) / (mx - 1.f), 0.f, 1.f);
    RecolourTarget& tg = t[id];
    tg.on = true;
    for (int k = 0; k < 3; ++k) tg.c[k] = w * chat[k] + (1.f - w);
    tg.scale = float(r.brightness) * gi.mean_reflectance_luma;
    tg.beta = float(r.texture_keep);
    any = true;
  }
  return any;
}

void recolour_foreground(const cv::Mat& fg, const cv::Mat& alpha, const IntrinsicFrame& f,
                         const RecolourPlan& plan, const RecolourOptions& o, cv::Mat& out) {
  CV_Assert(fg.type() == CV_32FC3 && f.garment.size() == fg.size());
  fg.copyTo(out);
  RecolourTargets t;
  if (!recolour_targets(f, plan, t)) return;
  const float amin = float(o.min_alpha);
  for (int y = 0; y < fg.rows; ++y) {
    const uchar* g = f.garment.ptr<uchar>(y);
    const float* a = alpha.ptr<float>(y);
    const float* s = f.shading.ptr<float>(y);
    const float* lr = f.log_rel.ptr<float>(y);
    float* q = out.ptr<float>(y);
    for (int x = 0; x < fg.cols; ++x) {
      const RecolourTarget& tg = t[g[x]];
      if (!tg.on || a[x] < amin) continue;
      const float v = a[x] * tg.scale * s[x] * std::exp(tg.beta * lr[x]);
      for (int k = 0; k < 3; ++k) q[3 * x + k] = std::min(255.f * a[x], v * tg.c[k]);
    }
  }
}

}  // namespace egocap::augment
