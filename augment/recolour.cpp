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
  f.log_luma.create(fg.size(), CV_32F);
  double sum_log = 0;
  int64_t n_fg = 0;
  for (int y = 0; y < H; ++y) {
    const float* p = fg.ptr<float>(y);
    const float* a = alpha.ptr<float>(y);
    float* l = f.luma.ptr<float>(y);
    for (int x = 0; x < W; ++x, p += 3) {
      if (a[x] >= amin) {
        l[x] = std::max(1.f, luma(p[0], p[1], p[2]) / a[x]);
        sum_log += std::log(l[x]);
        ++n_fg;
      } else {
        l[x] = 0;
      }
    }
  }
  const float mean_log = n_fg ? float(sum_log / n_fg) : 0.f;
  // Everything below works on the foreground's bounding box, padded by the
  // guided filter's reach (2r): outside it there is no foreground.
  cv::Rect roi;
  {
    cv::compare(f.luma, 0, f.mask, cv::CMP_GT);
    const cv::Rect box = cv::boundingRect(f.mask);
    const int pad = 2 * o.shading_radius_px + 2;
    roi = box.area() > 0 ? cv::Rect(box.x - pad, box.y - pad, box.width + 2 * pad, box.height + 2 * pad) &
                               cv::Rect(0, 0, W, H)
                         : cv::Rect(0, 0, std::min(W, 1), std::min(H, 1));
  }
  for (int y = roi.y; y < roi.y + roi.height; ++y) {
    const float* l = f.luma.ptr<float>(y);
    float* g = f.log_luma.ptr<float>(y);
    for (int x = roi.x; x < roi.x + roi.width; ++x) g[x] = l[x] > 0 ? std::log(l[x]) : mean_log;
  }
  guided_filter_gray(f.log_luma(roi), f.log_luma(roi), o.shading_radius_px, o.shading_eps, f.work, f.scratch);
  f.shading.create(fg.size(), CV_32F);
  f.shading.setTo(0);
  for (int y = roi.y; y < roi.y + roi.height; ++y) {
    const float* g = f.work.ptr<float>(y - roi.y) - roi.x;
    const float* l = f.luma.ptr<float>(y);
    float* s = f.shading.ptr<float>(y);
    for (int x = roi.x; x < roi.x + roi.width; ++x) s[x] = l[x] > 0 ? std::exp(g[x]) : 0.f;
  }

  // Garment map.
  f.garment.create(fg.size(), CV_8U);
  f.garment.setTo(0);
  f.garments = {};
  // Lab of the unpremultiplied foreground (BGR in [0, 1]).
  f.lab.create(fg.size(), CV_32FC3);  // valid inside roi only (where the foreground is)
  for (int y = roi.y; y < roi.y + roi.height; ++y) {
    const float* p = fg.ptr<float>(y) + 3 * roi.x;
    const float* a = alpha.ptr<float>(y);
    float* q = f.lab.ptr<float>(y) + 3 * roi.x;
    for (int x = roi.x; x < roi.x + roi.width; ++x, p += 3, q += 3) {
      const float inv = a[x] > 0 ? 1.f / (255.f * a[x]) : 0.f;
      for (int c = 0; c < 3; ++c) q[c] = std::min(1.f, p[c] * inv);
    }
  }
  {
    cv::Mat lab_roi = f.lab(roi);
    cv::cvtColor(lab_roi, lab_roi, cv::COLOR_BGR2Lab);
  }
  const float wl = float(o.lightness_weight);

  if (!garment_mask.empty()) {
    for (int y = 0; y < H; ++y) {
      const uchar* m = garment_mask.ptr<uchar>(y);
      const float* l = f.luma.ptr<float>(y);
      uchar* g = f.garment.ptr<uchar>(y);
      for (int x = 0; x < W; ++x)
        if (l[x] > 0 && m[x] > 0 && m[x] < kMaxGarments) g[x] = m[x];
    }
    for (int id : skin_ids)
      if (id > 0 && id < kMaxGarments) f.garments[id].skin = true;
  } else if (n_fg > 0) {
    const int64_t stride = std::max<int64_t>(1, n_fg / o.max_cluster_samples);
    std::vector<cv::Vec3f> samples;
    samples.reserve(n_fg / stride + 1);
    int64_t i = 0;
    for (int y = 0; y < H; ++y) {
      const float* l = f.luma.ptr<float>(y);
      const cv::Vec3f* lab = f.lab.ptr<cv::Vec3f>(y);
      for (int x = 0; x < W; ++x)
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
    for (int y = 0; y < H; ++y) {
      const float* l = f.luma.ptr<float>(y);
      const cv::Vec3f* lab = f.lab.ptr<cv::Vec3f>(y);
      uchar* g = f.garment.ptr<uchar>(y);
      for (int x = 0; x < W; ++x) {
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
  for (int y = 0; y < H; ++y) {
    const uchar* g = f.garment.ptr<uchar>(y);
    const float* l = f.luma.ptr<float>(y);
    const float* s = f.shading.ptr<float>(y);
    const cv::Vec3f* lab = f.lab.ptr<cv::Vec3f>(y);
    for (int x = 0; x < W; ++x) {
      const int id = g[x];
      if (!id) continue;
      GarmentInfo& gi = f.garments[id];
      ++gi.pixels;
      sum_l[id] += lab[x][0], sum_a[id] += lab[x][1], sum_b[id] += lab[x][2];
      sum_r[id] += l[x] / s[x];
      ++hist[id][std::min(255, static_cast<int>(l[x]))];
    }
  }
  for (int id = 1; id < kMaxGarments; ++id) {
    GarmentInfo& gi = f.garments[id];
    if (!gi.pixels) continue;
    gi.lab_centre = cv::Vec3f(float(sum_l[id] / gi.pixels), float(sum_a[id] / gi.pixels),
                              float(sum_b[id] / gi.pixels));
    if (garment_mask.empty()) gi.skin = skin_prior(o, gi.lab_centre);
    gi.mean_reflectance_luma = float(sum_r[id] / gi.pixels);
    int acc = 0;
    const int target = static_cast<int>(std::ceil(0.98 * gi.pixels));
    for (int v = 0; v < 256; ++v)
      if ((acc += hist[id][v]) >= target) {
        gi.p98_luma = float(v + 1);
        break;
      }
  }
  f.log_rel.create(fg.size(), CV_32F);
  for (int y = 0; y < H; ++y) {
    const uchar* g = f.garment.ptr<uchar>(y);
    const float* l = f.luma.ptr<float>(y);
    const float* s = f.shading.ptr<float>(y);
    float* r = f.log_rel.ptr<float>(y);
    for (int x = 0; x < W; ++x)
      r[x] = g[x] ? std::log(l[x] / s[x] / f.garments[g[x]].mean_reflectance_luma) : 0.f;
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
