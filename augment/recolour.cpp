#include "augment/recolour.h"

#include <algorithm>
#include <cfloat>
#include <cmath>

#include <opencv2/core/hal/hal.hpp>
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
// function calls and AoS loops (~5× less time, measured against cv::kmeans on the
// same points). Writes K × 3 centres.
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
  // nearest centre, the first of the nearest: centre by centre over all
  // samples (the same comparisons in the same order per sample; vectorised)
  std::vector<float> nearest(N);
  auto assign = [&] {
    float* bd = nearest.data();
    int* lb = labels.data();
    for (int i = 0; i < N; ++i) bd[i] = dist3(x0[i], x1[i], x2[i], c), lb[i] = 0;
    for (int k = 1; k < K; ++k) {
      const float ck[3] = {c[3 * k], c[3 * k + 1], c[3 * k + 2]};
      for (int i = 0; i < N; ++i) {
        const float d = dist3(x0[i], x1[i], x2[i], ck);
        const bool closer = d < bd[i];
        bd[i] = closer ? d : bd[i];
        lb[i] = closer ? k : lb[i];
      }
    }
  };
  for (int a = 0; a < std::max(attempts, 1); ++a) {
    // k-means++ seeding
    {
      int seed[kMaxGarments];
      seed[0] = static_cast<int>(static_cast<unsigned>(rng) % static_cast<unsigned>(N));
      double sum0 = 0;
      const float p0[3] = {x0[seed[0]], x1[seed[0]], x2[seed[0]]};
      for (int i = 0; i < N; ++i) dist[i] = dist3(x0[i], x1[i], x2[i], p0);
      for (int i = 0; i < N; ++i) sum0 += dist[i];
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

namespace {

// CIE Lab tables (see decompose_foreground): the sRGB transfer per 8-bit
// value, the cube root on a 4096-segment grid (one spare entry).
struct LabTables {
  std::array<float, 256> linear;
  std::array<float, 4098> cbrt;  // f(t) at t = i / 4096
};
const LabTables& lab_tables() {
  static const LabTables t = [] {
    LabTables t{};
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
  return t;
}

// First x in [0, n) with a[x] >= t, n if none; 16 at a time (vectorised test).
int first_at_least(const float* a, int n, float t) {
  int x = 0;
  for (; x + 16 <= n; x += 16) {
    int any = 0;
    for (int j = 0; j < 16; ++j) any |= a[x + j] >= t;
    if (any) break;
  }
  while (x < n && !(a[x] >= t)) ++x;
  return x;
}
// One past the last x in [0, n) with a[x] >= t, 0 if none.
int end_at_least(const float* a, int n, float t) {
  int x = n;
  for (; x >= 16; x -= 16) {
    int any = 0;
    for (int j = 1; j <= 16; ++j) any |= a[x - j] >= t;
    if (any) break;
  }
  while (x > 0 && !(a[x - 1] >= t)) --x;
  return x;
}

// Lab of n foreground pixels (xs: their x in the row), appended to L, A, B.
// The same float operations as one pixel at a time (8-bit rounding of the
// unpremultiplied colour, the transfer table, the XYZ matrix, the cube root
// by linear interpolation), split into passes over the row so that the
// table-free ones vectorise.
void lab_row(const float* p, const float* a, const int* xs, int n, float* L, float* A, float* B, float* t0, float* t1,
             float* t2) {
  const LabTables& tb = lab_tables();
  for (int j = 0; j < n; ++j) {
    const int x = xs[j];
    const float inv = 1.f / a[x];
    t0[j] = tb.linear[cv::saturate_cast<uchar>(std::min(255.f, p[3 * x] * inv))];
    t1[j] = tb.linear[cv::saturate_cast<uchar>(std::min(255.f, p[3 * x + 1] * inv))];
    t2[j] = tb.linear[cv::saturate_cast<uchar>(std::min(255.f, p[3 * x + 2] * inv))];
  }
  // XYZ (normalised by the white point), then the cube-root grid position
  for (int j = 0; j < n; ++j) {
    const float Bc = t0[j], G = t1[j], R = t2[j];
    const float X = (0.412453f * R + 0.357580f * G + 0.180423f * Bc) * (1.f / 0.950456f);
    const float Y = 0.212671f * R + 0.715160f * G + 0.072169f * Bc;
    const float Z = (0.019334f * R + 0.119193f * G + 0.950227f * Bc) * (1.f / 1.088754f);
    t0[j] = std::clamp(X, 0.f, 1.f) * 4096.f;
    t1[j] = std::clamp(Y, 0.f, 1.f) * 4096.f;
    t2[j] = std::clamp(Z, 0.f, 1.f) * 4096.f;
  }
  auto lab_f = [&tb](float u) {
    const int i = static_cast<int>(u);
    return tb.cbrt[i] + (u - float(i)) * (tb.cbrt[i + 1] - tb.cbrt[i]);
  };
  for (int j = 0; j < n; ++j) t0[j] = lab_f(t0[j]), t1[j] = lab_f(t1[j]), t2[j] = lab_f(t2[j]);
  for (int j = 0; j < n; ++j) {
    const float fx = t0[j], fy = t1[j], fz = t2[j];
    L[j] = 116.f * fy - 16.f;
    A[j] = 500.f * (fx - fy);
    B[j] = 200.f * (fy - fz);
  }
}

}  // namespace

void decompose_foreground(const cv::Mat& fg, const cv::Mat& alpha, const RecolourOptions& o,
                          IntrinsicFrame& f, const cv::Mat& garment_mask, const std::vector<int>& skin_ids) {
  CV_Assert(fg.type() == CV_32FC3 && alpha.type() == CV_32F && fg.size() == alpha.size());
  if (!garment_mask.empty() && (garment_mask.type() != CV_8U || garment_mask.size() != fg.size()))
    throw_input_error("garment mask", "expected an 8-bit id image of {}x{}, got type {} {}x{}", fg.cols,
                      fg.rows, garment_mask.type(), garment_mask.cols, garment_mask.rows);
  const int W = fg.cols, H = fg.rows;
  const float amin = float(o.min_alpha);
  // The foreground (α ≥ min_alpha): per row its span, and its bounding box.
  f.span0.assign(H, 0);
  f.span1.assign(H, 0);
  int x_lo = W, x_hi = -1, y_lo = H, y_hi = -1;
  for (int y = 0; y < H; ++y) {
    const float* a = alpha.ptr<float>(y);
    const int x0 = first_at_least(a, W, amin);
    if (x0 == W) continue;
    const int x1 = x0 + end_at_least(a + x0, W - x0, amin);
    f.span0[y] = x0, f.span1[y] = x1;
    x_lo = std::min(x_lo, x0), x_hi = std::max(x_hi, x1 - 1), y_lo = std::min(y_lo, y), y_hi = y;
  }
  // Everything below works on the foreground's bounding box, padded by the
  // guided filter's reach (2r): outside it there is no foreground. Scratch
  // images (luma, log_luma) are valid on the box only; per-pixel work (Y, Lab,
  // log, exp) is done on the rows' foreground spans only.
  cv::Rect roi(0, 0, std::min(W, 1), std::min(H, 1));
  if (x_hi >= 0) {
    const int pad = 2 * o.shading_radius_px + 2;
    roi = cv::Rect(x_lo - pad, y_lo - pad, x_hi - x_lo + 1 + 2 * pad, y_hi - y_lo + 1 + 2 * pad) &
          cv::Rect(0, 0, W, H);
  }
  const int x0 = roi.x, x1 = roi.x + roi.width, y0 = roi.y, y1 = roi.y + roi.height;
  // The span log and exp run on: the foreground span, widened to ≥ 16 pixels
  // inside the box where it is shorter (cv::hal's vector path then takes every
  // element; its scalar tail gives the same floats anyway, checked
  // exhaustively on [1, 1024) for log and 1e-9 ≤ |x| < 16 for exp).
  f.ext0.assign(H, 0);
  f.ext1.assign(H, 0);
  for (int y = y0; y < y1; ++y) {
    int e0 = f.span0[y], e1 = f.span1[y];
    if (e0 >= e1) continue;
    if (e1 - e0 < 16) {
      e0 = std::max(x0, std::min(e0, e1 - 16));
      e1 = std::min(x1, e0 + 16);
    }
    f.ext0[y] = e0, f.ext1[y] = e1;
  }
  for (auto& t : f.tmp) t.resize(static_cast<size_t>(std::max(W, 1)));
  float* t0 = f.tmp[0].data();
  float* t1 = f.tmp[1].data();
  float* t2 = f.tmp[2].data();

  // Per row: Y of the unpremultiplied foreground (≥ 1) on its pixels, 0
  // elsewhere; log Y; the foreground pixels' x, Y and Lab (CIE Lab, D65, sRGB
  // primaries and transfer: cv::COLOR_BGR2Lab's definition, L in 0..100, a and
  // b unscaled, of the unpremultiplied foreground rounded to 8 bits; the
  // transfer through a 256-entry table, the cube root through a 4096-segment
  // linear table: error < 1e-3 in L, far below the cluster and skin-prior
  // scales; ~10× cheaper than cv::cvtColor's 8-bit Lab on the box).
  f.luma.create(fg.size(), CV_32F);
  f.log_luma.create(fg.size(), CV_32F);
  // (the per-pixel arrays only grow: sized to the spans' total, filled to cnt)
  size_t span_total = 0, cnt = 0;
  for (int y = y0; y < y1; ++y) span_total += static_cast<size_t>(f.span1[y] - f.span0[y]);
  for (auto* v : {&f.fg_y, &f.fg_l, &f.fg_a, &f.fg_b})
    if (v->size() < span_total) v->resize(span_total);
  if (f.fg_x.size() < span_total) f.fg_x.resize(span_total);
  f.row_begin.assign(static_cast<size_t>(roi.height) + 1, 0);
  double sum_log = 0;  // Σ log Y over the foreground in raster order
  for (int y = y0; y < y1; ++y) {
    const float* p = fg.ptr<float>(y);
    const float* a = alpha.ptr<float>(y);
    float* l = f.luma.ptr<float>(y);
    float* lg = f.log_luma.ptr<float>(y);
    const int s0 = f.span0[y], s1 = f.span1[y];
    const size_t start = cnt;
    f.row_begin[y - y0] = static_cast<int>(start);
    if (s0 >= s1) {
      std::fill(l + x0, l + x1, 0.f);
      continue;
    }
    std::fill(l + x0, l + s0, 0.f);
    std::fill(l + s1, l + x1, 0.f);
    for (int x = s0; x < s1; ++x) {
      const bool in = a[x] >= amin;
      const float v = std::max(1.f, luma(p[3 * x], p[3 * x + 1], p[3 * x + 2]) / (in ? a[x] : 1.f));
      l[x] = in ? v : 0.f;
    }
    int* xs = f.fg_x.data() + start;
    int n = 0;
    for (int x = s0; x < s1; ++x) {
      xs[n] = x;
      n += l[x] > 0.f;
    }
    // log max(Y, 1) on the widened span (the max only matters off the
    // foreground, where the value is replaced below)
    const int e0 = f.ext0[y], e1 = f.ext1[y];
    for (int x = e0; x < e1; ++x) t0[x - e0] = std::max(l[x], 1.f);
    cv::hal::log32f(t0, lg + e0, e1 - e0);
    for (int j = 0; j < n; ++j) sum_log += lg[xs[j]];
    cnt += static_cast<size_t>(n);
    for (int j = 0; j < n; ++j) f.fg_y[start + j] = l[xs[j]];
    lab_row(p, a, xs, n, f.fg_l.data() + start, f.fg_a.data() + start, f.fg_b.data() + start, t0, t1, t2);
  }
  f.row_begin[roi.height] = static_cast<int>(cnt);
  const int64_t n_fg = static_cast<int64_t>(cnt);
  // Off the foreground log Y is the mean log Y (a neutral value for the guided filter).
  const float mean_log = n_fg ? float(sum_log / double(n_fg)) : 0.f;
  for (int y = y0; y < y1; ++y) {
    const float* l = f.luma.ptr<float>(y);
    float* lg = f.log_luma.ptr<float>(y);
    const int e0 = f.ext0[y], e1 = f.ext1[y];
    std::fill(lg + x0, lg + std::max(x0, e0), mean_log);
    for (int x = e0; x < e1; ++x) lg[x] = l[x] > 0 ? lg[x] : mean_log;
    std::fill(lg + std::max(x0, e1), lg + x1, mean_log);
  }
  // Shading S = exp(G(log Y)) on the foreground, 0 elsewhere; f.work holds
  // G(log Y) on the box.
  guided_filter_gray(f.log_luma(roi), f.log_luma(roi), o.shading_radius_px, o.shading_eps, f.work, f.scratch);
  f.shading.create(fg.size(), CV_32F);
  for (int y = 0; y < H; ++y) {
    float* s = f.shading.ptr<float>(y);
    const int e0 = f.ext0[y], e1 = f.ext1[y];
    if (e0 >= e1) {
      std::fill(s, s + W, 0.f);
      continue;
    }
    const float* l = f.luma.ptr<float>(y);
    std::fill(s, s + e0, 0.f);
    std::fill(s + e1, s + W, 0.f);
    cv::hal::exp32f(f.work.ptr<float>(y - y0) + (e0 - x0), s + e0, e1 - e0);
    for (int x = e0; x < e1; ++x) s[x] = l[x] > 0 ? s[x] : 0.f;
  }

  // Garment map.
  f.garment.create(fg.size(), CV_8U);
  f.garment.setTo(0);
  f.garments = {};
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
    for (int64_t i = 0; i < n_fg; i += stride) samples.emplace_back(wl * f.fg_l[i], f.fg_a[i], f.fg_b[i]);
    k = std::min<int>(o.clusters, static_cast<int>(samples.size()));
    cv::RNG rng(0x9e3779b97f4a7c15ull);
    kmeans3(samples, k, 30, 0.05, 2, rng, centres.data());
  }

  // Garment slot per foreground pixel: the mask id (0: none) or the nearest
  // centre (the first of the nearest), + 1.
  f.fg_id.resize(static_cast<size_t>(n_fg));
  f.fg_d.resize(static_cast<size_t>(n_fg));
  uint8_t* ids = f.fg_id.data();
  if (use_mask) {
    for (int y = y0; y < y1; ++y) {
      const uchar* m = garment_mask.ptr<uchar>(y);
      for (int j = f.row_begin[y - y0]; j < f.row_begin[y - y0 + 1]; ++j) {
        const uchar v = m[f.fg_x[j]];
        ids[j] = v < kMaxGarments ? v : 0;
      }
    }
  } else {
    const float *L = f.fg_l.data(), *A = f.fg_a.data(), *B = f.fg_b.data();
    float* bd = f.fg_d.data();
    for (int64_t j = 0; j < n_fg; ++j) bd[j] = dist3(wl * L[j], A[j], B[j], centres.data()), ids[j] = 1;
    for (int c = 1; c < k; ++c) {
      const float* ce = centres.data() + 3 * c;
      const uint8_t id = static_cast<uint8_t>(c + 1);
      for (int64_t j = 0; j < n_fg; ++j) {
        const float d = dist3(wl * L[j], A[j], B[j], ce);
        const bool closer = d < bd[j];
        bd[j] = closer ? d : bd[j];
        ids[j] = closer ? id : ids[j];
      }
    }
  }
  // Per-garment statistics in raster order (Lab centre, mean reflectance
  // luminance Y/S, histogram of Y for the p98).
  std::array<double, kMaxGarments> sum_l{}, sum_a{}, sum_b{}, sum_r{};
  std::vector<std::array<int, 256>> hist(kMaxGarments);
  for (auto& h : hist) h.fill(0);
  for (int y = y0; y < y1 && x_hi >= 0; ++y) {
    const float* s = f.shading.ptr<float>(y);
    uchar* g = f.garment.ptr<uchar>(y);
    const int j0 = f.row_begin[y - y0], j1 = f.row_begin[y - y0 + 1];
    float* r = f.fg_d.data();  // Y / S (the distances are no longer needed)
    for (int j = j0; j < j1; ++j) r[j] = f.fg_y[j] / s[f.fg_x[j]];
    for (int j = j0; j < j1; ++j) {
      const int id = ids[j];
      if (!id) continue;
      const float l = f.fg_y[j];
      g[f.fg_x[j]] = static_cast<uchar>(id);
      GarmentInfo& gi = f.garments[id];
      ++gi.pixels;
      sum_l[id] += f.fg_l[j], sum_a[id] += f.fg_a[j], sum_b[id] += f.fg_b[j];
      sum_r[id] += r[j];
      ++hist[id][std::min(255, static_cast<int>(l))];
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
  for (int y = y0; y < y1 && x_hi >= 0; ++y) {
    const float* lg = f.log_luma.ptr<float>(y);
    const float* gs = f.work.ptr<float>(y - y0) - x0;
    float* r = f.log_rel.ptr<float>(y);
    for (int j = f.row_begin[y - y0]; j < f.row_begin[y - y0 + 1]; ++j) {
      const int id = ids[j], x = f.fg_x[j];
      r[x] = id ? lg[x] - gs[x] - log_mean[id] : 0.f;
    }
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
