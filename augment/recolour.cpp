#include "augment/recolour.h"

#include <algorithm>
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

}  // namespace

void decompose_foreground(const cv::Mat& fg, const cv::Mat& alpha, const RecolourOptions& o,
                          IntrinsicFrame& f, const cv::Mat& garment_mask, const std::vector<int>& skin_ids) {
  CV_Assert(fg.type() == CV_32FC3 && alpha.type() == CV_32F && fg.size() == alpha.size());
  if (!garment_mask.empty() && (garment_mask.type() != CV_8U || garment_mask.size() != fg.size()))
    throw_input_error("garment mask", "expected an 8-bit id image of {}x{}, got type {} {}x{}", fg.cols,
                      fg.rows, garment_mask.type(), garment_mask.cols, garment_mask.rows);
  const int W = fg.cols, H = fg.rows;
  const float amin = float(o.min_alpha);
  f.luma.create(fg.size(), CV_32F);
  int x_lo = W, x_hi = -1, y_lo = H, y_hi = -1;
  for (int y = 0; y < H; ++y) {
    const float* p = fg.ptr<float>(y);
    const float* a = alpha.ptr<float>(y);
    float* l = f.luma.ptr<float>(y);
    for (int x = 0; x < W; ++x, p += 3) {
      if (a[x] >= amin) {
        l[x] = std::max(1.f, luma(p[0], p[1], p[2]) / a[x]);
        x_lo = std::min(x_lo, x), x_hi = std::max(x_hi, x), y_lo = std::min(y_lo, y), y_hi = y;
      } else {
        l[x] = 0;
      }
    }
  }
  // Everything below works on the foreground's bounding box, padded by the
  // guided filter's reach (2r): outside it there is no foreground.
  cv::Rect roi(0, 0, std::min(W, 1), std::min(H, 1));
  if (x_hi >= 0) {
    const int pad = 2 * o.shading_radius_px + 2;
    roi = cv::Rect(x_lo - pad, y_lo - pad, x_hi - x_lo + 1 + 2 * pad, y_hi - y_lo + 1 + 2 * pad) &
          cv::Rect(0, 0, W, H);
  }
  // log Y (vectorised cv::log) on the box; outside the foreground the mean log Y
  // (a neutral value for the guided filter).
  f.log_luma.create(fg.size(), CV_32F);
  {
    cv::Mat lum = f.luma(roi), lg = f.log_luma(roi);
    cv::max(lum, 1.f, lg);  // ≥ 1 so that the log is finite; off-foreground values are replaced just below
    cv::log(lg, lg);
    double sum_log = 0;
    int64_t n_fg = 0;
    for (int y = 0; y < roi.height; ++y) {
      const float* l = lum.ptr<float>(y);
      const float* g = lg.ptr<float>(y);
      for (int x = 0; x < roi.width; ++x)
        if (l[x] > 0) sum_log += g[x], ++n_fg;
    }
    const float mean_log = n_fg ? float(sum_log / n_fg) : 0.f;
    for (int y = 0; y < roi.height; ++y) {
      const float* l = lum.ptr<float>(y);
      float* g = lg.ptr<float>(y);
      for (int x = 0; x < roi.width; ++x)
        if (!(l[x] > 0)) g[x] = mean_log;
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
      for (int x = 0; x < roi.width; ++x)
        if (!(l[x] > 0)) s[x] = 0.f;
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
  f.lab.create(fg.size(), CV_32FC3);  // valid where the foreground is
  {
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
    for (int y = roi.y; y < roi.y + roi.height; ++y) {
      const float* p = fg.ptr<float>(y);
      const float* a = alpha.ptr<float>(y);
      const float* l = f.luma.ptr<float>(y);
      float* q = f.lab.ptr<float>(y);
      for (int x = roi.x; x < roi.x + roi.width; ++x) {
        if (!(l[x] > 0)) continue;
        const float inv = 1.f / a[x];
        float c[3];
        for (int ch = 0; ch < 3; ++ch)
          c[ch] = tables.linear[cv::saturate_cast<uchar>(std::min(255.f, p[3 * x + ch] * inv))];
        const float B = c[0], G = c[1], R = c[2];
        const float X = (0.412453f * R + 0.357580f * G + 0.180423f * B) * (1.f / 0.950456f);
        const float Y = 0.212671f * R + 0.715160f * G + 0.072169f * B;
        const float Z = (0.019334f * R + 0.119193f * G + 0.950227f * B) * (1.f / 1.088754f);
        const float fx = lab_f(X), fy = lab_f(Y), fz = lab_f(Z);
        q[3 * x] = 116.f * fy - 16.f;
        q[3 * x + 1] = 500.f * (fx - fy);
        q[3 * x + 2] = 200.f * (fy - fz);
      }
    }
  }
  const float wl = float(o.lightness_weight);
  const int x0 = roi.x, x1 = roi.x + roi.width, y0 = roi.y, y1 = roi.y + roi.height;

  if (!garment_mask.empty()) {
    for (int y = y0; y < y1; ++y) {
      const uchar* m = garment_mask.ptr<uchar>(y);
      const float* l = f.luma.ptr<float>(y);
      uchar* g = f.garment.ptr<uchar>(y);
      for (int x = x0; x < x1; ++x)
        if (l[x] > 0 && m[x] > 0 && m[x] < kMaxGarments) g[x] = m[x];
    }
    for (int id : skin_ids)
      if (id > 0 && id < kMaxGarments) f.garments[id].skin = true;
  } else if (x_hi >= 0) {
    int64_t n_fg = 0;
    for (int y = y0; y < y1; ++y) {
      const float* l = f.luma.ptr<float>(y);
      for (int x = x0; x < x1; ++x) n_fg += l[x] > 0;
    }
    const int64_t stride = std::max<int64_t>(1, n_fg / o.max_cluster_samples);
    std::vector<cv::Vec3f>& samples = f.samples;
    samples.clear();
    samples.reserve(n_fg / stride + 1);
    int64_t i = 0;
    for (int y = y0; y < y1; ++y) {
      const float* l = f.luma.ptr<float>(y);
      const cv::Vec3f* lab = f.lab.ptr<cv::Vec3f>(y);
      for (int x = x0; x < x1; ++x)
        if (l[x] > 0 && (i++ % stride) == 0) samples.emplace_back(wl * lab[x][0], lab[x][1], lab[x][2]);
    }
    const int k = std::min<int>(o.clusters, static_cast<int>(samples.size()));
    cv::Mat data(static_cast<int>(samples.size()), 3, CV_32F, samples.data());
    cv::Mat labels, centres;
    // k-means++ draws from OpenCV's thread-local RNG: seed it so that the
    // clusters depend on the image only (reproducible re-rendering).
    cv::RNG saved = cv::theRNG();
    cv::theRNG() = cv::RNG(0x9e3779b97f4a7c15ull);
    cv::kmeans(data, k, labels, cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.05),
               2, cv::KMEANS_PP_CENTERS, centres);
    cv::theRNG() = saved;
    for (int y = y0; y < y1; ++y) {
      const float* l = f.luma.ptr<float>(y);
      const cv::Vec3f* lab = f.lab.ptr<cv::Vec3f>(y);
      uchar* g = f.garment.ptr<uchar>(y);
      for (int x = x0; x < x1; ++x) {
        if (l[x] <= 0) continue;
        const cv::Vec3f v(wl * lab[x][0], lab[x][1], lab[x][2]);
        int best = 0;
        float bd = 1e30f;
        for (int c = 0; c < k; ++c) {
          const float* ce = centres.ptr<float>(c);
          const float d = (v[0] - ce[0]) * (v[0] - ce[0]) + (v[1] - ce[1]) * (v[1] - ce[1]) +
                          (v[2] - ce[2]) * (v[2] - ce[2]);
          if (d < bd) bd = d, best = c;
        }
        g[x] = static_cast<uchar>(best + 1);
      }
    }
  }

  // Per-garment statistics: Lab centre, mean reflectance luminance, p98 of Y.
  std::array<double, kMaxGarments> sum_l{}, sum_a{}, sum_b{}, sum_r{};
  std::vector<std::array<int, 256>> hist(kMaxGarments);
  for (auto& h : hist) h.fill(0);
  for (int y = y0; y < y1; ++y) {
    const uchar* g = f.garment.ptr<uchar>(y);
    const float* l = f.luma.ptr<float>(y);
    const float* s = f.shading.ptr<float>(y);
    const cv::Vec3f* lab = f.lab.ptr<cv::Vec3f>(y);
    for (int x = x0; x < x1; ++x) {
      const int id = g[x];
      if (!id) continue;
      GarmentInfo& gi = f.garments[id];
      ++gi.pixels;
      sum_l[id] += lab[x][0], sum_a[id] += lab[x][1], sum_b[id] += lab[x][2];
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
    if (garment_mask.empty()) gi.skin = skin_prior(o, gi.lab_centre);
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
