#include "augment/matte.h"

#include "augment/filters.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <opencv2/core/hal/intrin.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace egocap::augment {

int key_channel(const cv::Vec3b& key_bgr) {
  int k = 0;
  for (int c = 1; c < 3; ++c)
    if (key_bgr[c] > key_bgr[k]) k = c;
  return k;
}

KeyOptions silhouette_key_options(cv::Size image) {
  KeyOptions o;
  o.edge_band_px = std::clamp(static_cast<int>(std::lround(0.02 * image.height)), 1, 20);
  return o;
}

void KeyOptions::validate(const std::string& where) const {
  const int k = key_channel(key_bgr);
  const int other = std::max(key_bgr[(k + 1) % 3], key_bgr[(k + 2) % 3]);
  if (key_bgr[k] - other < 20)
    throw_input_error(where, "key colour ({}, {}, {}) BGR has no dominant channel (needs a lead of >= 20)",
                      key_bgr[0], key_bgr[1], key_bgr[2]);
  if (!(t_foreground >= 0 && t_foreground < t_background && t_background <= 1.5))
    throw_input_error(where, "thresholds must satisfy 0 <= t_foreground < t_background <= 1.5, got {} and {}",
                      t_foreground, t_background);
  if (!(plate_ratio_fraction > 0 && plate_ratio_fraction < 1))
    throw_input_error(where, "plate_ratio_fraction must be in (0, 1), got {}", plate_ratio_fraction);
  if (plate_downscale < 1 || plate_downscale > 64)
    throw_input_error(where, "plate_downscale must be in [1, 64], got {}", plate_downscale);
  if (!(min_plate_difference > 0))
    throw_input_error(where, "min_plate_difference must be > 0, got {}", min_plate_difference);
  if (morph_radius_px < 0 || morph_radius_px > 20 || edge_band_px < 1 || edge_band_px > 20 ||
      guided_radius_px < 0 || guided_radius_px > 20)
    throw_input_error(where, "morph_radius_px, guided_radius_px must be in [0, 20], edge_band_px in [1, 20]");
  if (!(guided_eps > 0)) throw_input_error(where, "guided_eps must be > 0, got {}", guided_eps);
  if (!(unmix_snap >= 0 && unmix_snap < 0.5))
    throw_input_error(where, "unmix_snap must be in [0, 0.5), got {}", unmix_snap);
  if (!(unmix_min_sin2 >= 0 && unmix_min_sin2 <= 1))
    throw_input_error(where, "unmix_min_sin2 must be in [0, 1], got {}", unmix_min_sin2);
  if (!(min_component_area_px >= 0))
    throw_input_error(where, "min_component_area_px must be >= 0, got {}", min_component_area_px);
  if (circle && !(circle->radius_px > 0))
    throw_input_error(where, "image circle radius must be > 0, got {}", circle->radius_px);
}

ImageCircle detect_image_circle(const cv::Mat& bgr, int black_level, double margin_px) {
  CV_Assert(bgr.type() == CV_8UC3);
  cv::Mat lit(bgr.size(), CV_8U);
  for (int y = 0; y < bgr.rows; ++y) {
    const uchar* p = bgr.ptr<uchar>(y);
    uchar* q = lit.ptr<uchar>(y);
    int x = 0;
#if CV_SIMD128
    // 16 pixels at a time (OpenCV's universal intrinsics), same bytes
    if (black_level >= 0 && black_level < 255) {
      const cv::v_uint8x16 level = cv::v_setall_u8(static_cast<uchar>(black_level));
      for (; x + 16 <= bgr.cols; x += 16, p += 48) {
        cv::v_uint8x16 b, g, r;
        cv::v_load_deinterleave(p, b, g, r);
        cv::v_store(q + x, cv::v_max(cv::v_max(b, g), r) > level);
      }
    }
#endif
    for (; x < bgr.cols; ++x, p += 3)
      q[x] = std::max({p[0], p[1], p[2]}) > black_level ? 255 : 0;
  }
  std::vector<std::vector<cv::Point>> contours;
  cv::findContours(lit, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
  ImageCircle circle{(bgr.cols - 1) * 0.5, (bgr.rows - 1) * 0.5,
                     0.5 * std::hypot(bgr.cols, bgr.rows)};
  double best = 0;
  const std::vector<cv::Point>* largest = nullptr;
  for (const auto& c : contours) {
    const double a = cv::contourArea(c);
    if (a > best) best = a, largest = &c;
  }
  if (largest && best > 0.05 * bgr.total()) {
    cv::Point2f centre;
    float radius = 0;
    cv::minEnclosingCircle(*largest, centre, radius);
    circle = {centre.x, centre.y, std::max(1.0, radius - margin_px)};
  }
  return circle;
}

namespace {

// Normalised convolution of the confident pixels at low resolution:
// plate = blur(I·M) / blur(M), at two widths, blended by the support of the
// narrow one; where even the wide one has no support, the mean colour of the
// confident pixels (or `fallback` when there are none). The low-resolution
// I·M and M are the means over f×f blocks (what cv::INTER_AREA gives for an
// integer factor; a partial block at the right/bottom edge is the mean of its
// pixels), summed in one pass over `box` (outside it M = 0) straight from the
// 8-bit image. Writes `plate_low` (CV_32FC3, ceil(W/f) × ceil(H/f)).
void estimate_plate_low(const cv::Mat& bgr, const cv::Mat& confident, cv::Rect box, const KeyOptions& o, Matte& m,
                        cv::Mat& plate_low, cv::Vec3f fallback) {
  const int f = o.plate_downscale;
  const int W = bgr.cols, H = bgr.rows;
  const cv::Size low((W + f - 1) / f, (H + f - 1) / f);
  m.low1.create(low, CV_32FC4);
  m.low1.setTo(0);
  box &= cv::Rect(0, 0, W, H);
  for (int y = box.y; y < box.y + box.height; ++y) {
    const uchar* p = bgr.ptr<uchar>(y);
    const uchar* c = confident.ptr<uchar>(y);
    float* q = m.low1.ptr<float>(y / f);
    for (int x = box.x; x < box.x + box.width; ++x) {
      if (!c[x]) continue;
      float* b = q + 4 * (x / f);
      b[0] += p[3 * x], b[1] += p[3 * x + 1], b[2] += p[3 * x + 2], b[3] += 1.f;
    }
  }
  double sum[4] = {0, 0, 0, 0};
  for (int by = 0; by < low.height; ++by) {
    float* q = m.low1.ptr<float>(by);
    const int rows = std::min(f, H - by * f);
    for (int bx = 0; bx < low.width; ++bx, q += 4) {
      for (int c = 0; c < 4; ++c) sum[c] += q[c];
      const float inv = 1.f / float(rows * std::min(f, W - bx * f));
      for (int c = 0; c < 4; ++c) q[c] *= inv;
    }
  }
  cv::GaussianBlur(m.low1, m.low2, cv::Size(), 24.0 / f);   // wide: ~24 px sigma
  cv::GaussianBlur(m.low1, m.low1, cv::Size(), 10.0 / f);  // narrow: ~10 px sigma
  cv::Vec3f mean_screen = fallback;
  if (sum[3] > 0) mean_screen = cv::Vec3f(float(sum[0] / sum[3]), float(sum[1] / sum[3]), float(sum[2] / sum[3]));
  plate_low.create(low, CV_32FC3);
  for (int y = 0; y < low.height; ++y) {
    const cv::Vec4f* n = m.low1.ptr<cv::Vec4f>(y);
    const cv::Vec4f* w = m.low2.ptr<cv::Vec4f>(y);
    cv::Vec3f* q = plate_low.ptr<cv::Vec3f>(y);
    for (int x = 0; x < low.width; ++x) {
      cv::Vec3f wide = mean_screen;
      if (w[x][3] > 1e-3f) wide = cv::Vec3f(w[x][0], w[x][1], w[x][2]) / w[x][3];
      cv::Vec3f narrow = wide;
      if (n[x][3] > 1e-4f) narrow = cv::Vec3f(n[x][0], n[x][1], n[x][2]) / n[x][3];
      const float s = std::clamp(n[x][3] / 0.2f, 0.f, 1.f);
      q[x] = s * narrow + (1 - s) * wide;
    }
  }
}

// Bilinear taps of cv::resize(INTER_LINEAR) from `src_n` samples to `dst_n`,
// for destination indices [d0, d1): tap i reads src[idx[i]] and src[idx[i] + 1]
// (the latter with weight w[i]; clamped at the borders).
void linear_taps(int src_n, int dst_n, int d0, int d1, std::vector<int>& idx, std::vector<float>& w) {
  idx.resize(std::max(0, d1 - d0));
  w.resize(idx.size());
  const double inv = double(src_n) / dst_n;
  for (int d = d0; d < d1; ++d) {
    const double fx = (d + 0.5) * inv - 0.5;
    int sx = static_cast<int>(std::floor(fx));
    float t = float(fx - sx);
    if (sx < 0) sx = 0, t = 0;
    if (sx >= src_n - 1) sx = src_n - 1, t = 0;
    idx[d - d0] = sx;
    w[d - d0] = t;
  }
}

// Padded bounding box of the non-zero pixels of an 8-bit mask (empty when none).
cv::Rect padded_box(const cv::Mat& mask, int pad) {
  const cv::Rect b = cv::boundingRect(mask);
  if (b.area() == 0) return {};
  return cv::Rect(b.x - pad, b.y - pad, b.width + 2 * pad, b.height + 2 * pad) & cv::Rect(0, 0, mask.cols, mask.rows);
}

// Runs `body(std::integral_constant<int, K>{})` for the key's dominant
// channel K = k: the pixel loops are instantiated per key channel (constant
// offsets: the compiler vectorises the interleaved BGR reads).
template <class Body>
void with_key_channel(int k, Body&& body) {
  if (k == 0) body(std::integral_constant<int, 0>{});
  else if (k == 1) body(std::integral_constant<int, 1>{});
  else body(std::integral_constant<int, 2>{});
}

// The lens' image circle (given or detected) as a mask, and its run of
// columns on each row: the sensor is black outside it, where D = 0 would read
// as foreground, so every later step keeps α = 0 there.
void image_circle_mask(const cv::Mat& bgr, const KeyOptions& o, Matte& m) {
  const int W = bgr.cols, H = bgr.rows;
  m.circle = o.circle ? *o.circle : detect_image_circle(bgr, 12, o.circle_margin_px);
  m.circle_mask.create(bgr.size(), CV_8U);
  m.circle_mask.setTo(0);
  cv::circle(m.circle_mask, cv::Point2d(m.circle.cx_px, m.circle.cy_px) * 16.0,
             static_cast<int>(std::lround(m.circle.radius_px * 16.0)), cv::Scalar(255), cv::FILLED,
             cv::LINE_8, 4);
  m.circle_rows.resize(static_cast<size_t>(H));
  for (int y = 0; y < H; ++y) {
    const uchar* c = m.circle_mask.ptr<uchar>(y);
    int x0 = 0, x1 = W;
    while (x0 < W && !c[x0]) ++x0;
    while (x1 > x0 && !c[x1 - 1]) --x1;
    m.circle_rows[static_cast<size_t>(y)] = cv::Vec2i(x0, x1);
  }
}

// The colour difference D of every pixel (m.diff) and the confidently-screen
// mask the plate is estimated from (m.hard, used as "confident" until
// soft_alpha overwrites it): inside the circle, I_k >= 16 and a chroma ratio
// D/I_k of at least plate_ratio_fraction of the key's.
void colour_difference_and_confident_screen(const cv::Mat& bgr, const KeyOptions& o, int k, Matte& m) {
  const int W = bgr.cols, H = bgr.rows;
  const int ka = (k + 1) % 3, kb = (k + 2) % 3;
  const float key_d = float(o.key_bgr[k]) - std::max(o.key_bgr[ka], o.key_bgr[kb]);
  const float ratio_min = float(o.plate_ratio_fraction) * key_d / float(o.key_bgr[k]);
  m.diff.create(bgr.size(), CV_32F);
  m.hard.create(bgr.size(), CV_8U);
  with_key_channel(k, [&](auto kc) {
    constexpr int K = decltype(kc)::value, A = (K + 1) % 3, B = (K + 2) % 3;
    for (int y = 0; y < H; ++y) {
      const uchar* p = bgr.ptr<uchar>(y);
      const uchar* c = m.circle_mask.ptr<uchar>(y);
      float* d = m.diff.ptr<float>(y);
      uchar* conf = m.hard.ptr<uchar>(y);
      int x = 0;
#if CV_SIMD128
      // 16 pixels at a time: the same integer-valued floats and the same
      // float product and comparison as the scalar loop below
      const cv::v_float32x4 vratio = cv::v_setall_f32(ratio_min);
      const cv::v_uint8x16 v16 = cv::v_setall_u8(16), z8 = cv::v_setzero_u8();
      for (; x + 16 <= W; x += 16) {
        cv::v_uint8x16 ch[3];
        cv::v_load_deinterleave(p + 3 * x, ch[0], ch[1], ch[2]);
        const cv::v_uint8x16 pk = ch[K], other = cv::v_max(ch[A], ch[B]);
        const cv::v_uint8x16 m8 = (cv::v_load(c + x) != z8) & (pk >= v16);
        cv::v_uint16x8 k16[2], o16[2];
        cv::v_expand(pk, k16[0], k16[1]);
        cv::v_expand(other, o16[0], o16[1]);
        cv::v_int32x4 mk[4];
        for (int h = 0; h < 2; ++h) {
          cv::v_uint32x4 k32[2], o32[2];
          cv::v_expand(k16[h], k32[0], k32[1]);
          cv::v_expand(o16[h], o32[0], o32[1]);
          for (int q = 0; q < 2; ++q) {
            const cv::v_float32x4 kf = cv::v_cvt_f32(cv::v_reinterpret_as_s32(k32[q]));
            const cv::v_float32x4 v = kf - cv::v_cvt_f32(cv::v_reinterpret_as_s32(o32[q]));
            cv::v_store(d + x + 8 * h + 4 * q, v);
            mk[2 * h + q] = cv::v_reinterpret_as_s32(v >= vratio * kf);
          }
        }
        const cv::v_uint8x16 mv =
            cv::v_reinterpret_as_u8(cv::v_pack(cv::v_pack(mk[0], mk[1]), cv::v_pack(mk[2], mk[3])));
        cv::v_store(conf + x, mv & m8);
      }
#endif
      for (; x < W; ++x) {
        const int pk = p[3 * x + K], other = std::max(p[3 * x + A], p[3 * x + B]);
        const float v = float(pk) - float(other);
        d[x] = v;
        // branch-free (vectorised): bitwise & of the three tests
        conf[x] = static_cast<uchar>(255 * ((c[x] != 0) & (pk >= 16) & (v >= ratio_min * float(pk))));
      }
    }
  });
}

// The key plate P: the clean screen behind every pixel, from the confident
// screen pixels at low resolution (estimate_plate_low; the key colour where
// there are none), bilinearly up to full size.
void estimate_plate(const cv::Mat& bgr, const KeyOptions& o, Matte& m) {
  estimate_plate_low(bgr, m.hard, cv::Rect(0, 0, bgr.cols, bgr.rows), o, m, m.plate_low,
                     cv::Vec3f(o.key_bgr[0], o.key_bgr[1], o.key_bgr[2]));
  cv::resize(m.plate_low, m.plate, bgr.size(), 0, 0, cv::INTER_LINEAR);
}

// Soft α from the normalised difference d = D(I)/D(P) (the header's formula)
// and the hard mask α >= 0.5, only on the image circle's run of each row:
// α = 0 outside it.
void soft_alpha(const KeyOptions& o, int k, Matte& m) {
  const int W = m.diff.cols, H = m.diff.rows;
  m.alpha.create(m.diff.size(), CV_32F);
  const float tb = float(o.t_background), span = float(o.t_background - o.t_foreground);
  const float dmin = float(o.min_plate_difference);
  with_key_channel(k, [&](auto kc) {
    constexpr int K = decltype(kc)::value, A = (K + 1) % 3, B = (K + 2) % 3;
    for (int y = 0; y < H; ++y) {
      const float* d = m.diff.ptr<float>(y);
      const float* pl = m.plate.ptr<float>(y);
      const uchar* c = m.circle_mask.ptr<uchar>(y);
      float* a = m.alpha.ptr<float>(y);
      uchar* h = m.hard.ptr<uchar>(y);
      const int x0 = m.circle_rows[static_cast<size_t>(y)][0], x1 = m.circle_rows[static_cast<size_t>(y)][1];
      std::fill(a, a + x0, 0.f), std::fill(a + x1, a + W, 0.f);
      std::fill(h, h + x0, uchar(0)), std::fill(h + x1, h + W, uchar(0));
      int x = x0;
#if CV_SIMD128
      // 4 pixels at a time, the same IEEE operations in the same order as
      // below (v_max/v_min differ from std::max/min only for NaN and the sign
      // of zero, neither of which occurs: dp >= dmin > 0, tb - d/dp is never -0)
      const cv::v_float32x4 vdmin = cv::v_setall_f32(dmin), vtb = cv::v_setall_f32(tb),
                            vspan = cv::v_setall_f32(span), zero = cv::v_setzero_f32(),
                            one = cv::v_setall_f32(1.f);
      const cv::v_uint32x4 z32 = cv::v_setzero_u32();
      for (; x + 4 <= x1; x += 4) {
        cv::v_float32x4 q[3];
        cv::v_load_deinterleave(pl + 3 * x, q[0], q[1], q[2]);
        const cv::v_float32x4 dp = cv::v_max(vdmin, q[K] - cv::v_max(q[A], q[B]));
        const cv::v_float32x4 t = cv::v_min(cv::v_max((vtb - cv::v_load(d + x) / dp) / vspan, zero), one);
        // (not v_load_expand_q: OpenCV's SSE version reads the 4 bytes as a misaligned int)
        const unsigned ci[4] = {c[x], c[x + 1], c[x + 2], c[x + 3]};
        const cv::v_float32x4 inside = cv::v_reinterpret_as_f32(cv::v_load(ci) != z32);
        const cv::v_float32x4 v = cv::v_select(inside, t, zero);
        cv::v_store(a + x, v);
      }
      for (int i = x0; i < x; ++i) h[i] = static_cast<uchar>(255 * (a[i] >= 0.5f));
#endif
      for (; x < x1; ++x) {
        const float dp = std::max(dmin, pl[3 * x + K] - std::max(pl[3 * x + A], pl[3 * x + B]));
        // min(max(·, 0), 1) is std::clamp's value (NaN and −0 included), without its branches
        const float t = std::min(std::max((tb - d[x] / dp) / span, 0.f), 1.f);
        const float v = c[x] ? t : 0.f;
        a[x] = v;
        h[x] = static_cast<uchar>(255 * (v >= 0.5f));
      }
    }
  });
}

// Opens the hard mask (morph_radius_px): specks of screen noise that read as
// foreground, and thin spurs, go.
void open_hard_mask(const KeyOptions& o, Matte& m) {
  const int r = o.morph_radius_px;
  const cv::Mat se = cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * r + 1, 2 * r + 1));
  // on the mask's bounding box padded by 2r + 1: the opening is 0 outside the
  // mask, and inside the box it is the full-frame one (OpenCV's filters read
  // a view's parent beyond the view)
  const cv::Rect box = padded_box(m.hard, 2 * r + 1);
  if (box.area() > 0) {
    cv::Mat h = m.hard(box);
    cv::morphologyEx(h, m.work2, cv::MORPH_OPEN, se);
    m.work2.copyTo(h);
  }
}

// Drops foreground islands and fills background holes smaller than
// min_component_area_px: a subject is one large region, the screen another.
void remove_small_components(const KeyOptions& o, Matte& m) {
  const int W = m.hard.cols, H = m.hard.rows;
  cv::Mat& labels = m.cc_labels;
  cv::Mat& stats = m.cc_stats;
  cv::Mat& centroids = m.cc_centroids;
  // Both passes on the hard mask's bounding box padded by 1 px: islands lie
  // inside it (exact); a background region is a hole when it lies inside it
  // too — regions reaching the box's border connect to the rest of the
  // screen (a tiny pocket between the subject and the circle's rim that
  // crosses the box is kept as background).
  const cv::Rect box = cv::boundingRect(m.hard);
  const cv::Rect roi = box.area() > 0 ? cv::Rect(box.x - 1, box.y - 1, box.width + 2, box.height + 2) &
                                            cv::Rect(0, 0, W, H)
                                      : cv::Rect();
  for (int pass = 0; pass < 2 && roi.area() > 0; ++pass) {
    // pass 0: foreground islands; pass 1: holes (background inside the circle)
    const cv::Mat hard = m.hard(roi);
    if (pass == 0) {
      hard.copyTo(m.work2);
    } else {
      cv::bitwise_not(hard, m.work2);
      cv::bitwise_and(m.work2, m.circle_mask(roi), m.work2);
    }
    const int n = cv::connectedComponentsWithStats(m.work2, labels, stats, centroids, 8, CV_32S);
    std::vector<uchar> drop(n, 0);
    bool any = false;
    for (int i = 1; i < n; ++i) {
      const int* st = stats.ptr<int>(i);
      const bool touches_border = st[cv::CC_STAT_LEFT] == 0 || st[cv::CC_STAT_TOP] == 0 ||
                                  st[cv::CC_STAT_LEFT] + st[cv::CC_STAT_WIDTH] == roi.width ||
                                  st[cv::CC_STAT_TOP] + st[cv::CC_STAT_HEIGHT] == roi.height;
      if (st[cv::CC_STAT_AREA] < o.min_component_area_px && !(pass == 1 && touches_border)) drop[i] = 1, any = true;
    }
    if (!any) continue;
    for (int y = 0; y < roi.height; ++y) {
      const int* l = labels.ptr<int>(y);
      uchar* h = m.hard.ptr<uchar>(y + roi.y) + roi.x;
      for (int x = 0; x < roi.width; ++x)
        if (drop[l[x]]) h[x] = pass == 0 ? 0 : 255;
    }
  }
}

// The edge band's erosion radius for the local foreground colour F: the hard
// mask eroded past the band, so F comes from opaque pixels only.
int foreground_erosion_px(const KeyOptions& o) { return o.edge_band_px + 2; }

// The edge band, where α stays soft: dilate − erode of the hard mask by
// edge_band_px, on the mask's bounding box padded past the reach of both the
// band and foreground_erosion_px (outside it the band is 0; OpenCV's filters
// read a view's parent beyond the view, so inside the box the result is the
// full-frame one). Returns that box (empty without a hard mask): neither the
// mask nor the band reaches beyond it.
cv::Rect edge_band(const KeyOptions& o, Matte& m) {
  const int r_band = o.edge_band_px, r_inner = foreground_erosion_px(o);
  m.band.create(m.hard.size(), CV_8U);
  m.band.setTo(0);
  const cv::Rect hard_box = padded_box(m.hard, std::max(r_band, r_inner) + 1);
  if (hard_box.area() > 0) {
    const cv::Mat hard = m.hard(hard_box);
    const cv::Mat se = cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * r_band + 1, 2 * r_band + 1));
    cv::Mat band = m.band(hard_box);
    cv::dilate(hard, band, se);
    cv::erode(hard, m.work2, se);
    cv::subtract(band, m.work2, band);
  }
  return hard_box;
}

// Foreground unmixing in the band: with the local foreground colour F (a
// plate of the confident foreground, the hard mask eroded past the band),
// I = αF + (1 − α)P. The plane fit I = u·F + v·P gives α = 1 − v (matte.h);
// where F ∥ P it is ill-posed and D(I) = α·D(F) + (1 − α)·D(P) gives
//     d' = (D(I) − D(F)) / (D(P) − D(F))  estimates 1 − α
// instead (exact only while the max channel of D does not switch between
// F and P). F is only needed in the band: it is interpolated there from
// the low-resolution plate (the taps of cv::resize INTER_LINEAR), never at
// full size. `hard_box` is edge_band()'s box, `band_box` the band's own
// bounding box.
void unmix_band(const cv::Mat& bgr, const KeyOptions& o, int k, const cv::Rect& hard_box, const cv::Rect& band_box,
                Matte& m) {
  const int W = bgr.cols, H = bgr.rows;
  const int r_inner = foreground_erosion_px(o);
  const float tb = float(o.t_background), span = float(o.t_background - o.t_foreground);
  const float dmin = float(o.min_plate_difference);
  const cv::Mat se = cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * r_inner + 1, 2 * r_inner + 1));
  m.work2.create(bgr.size(), CV_8U);
  m.work2.setTo(0);
  cv::Mat inner = m.work2(hard_box);
  cv::erode(m.hard(hard_box), inner, se);
  estimate_plate_low(bgr, m.work2, hard_box, o, m, m.fg_plate, cv::Vec3f(128, 128, 128));
  const cv::Mat& fl = m.fg_plate;
  std::vector<int> xi, yi;
  std::vector<float> xw, yw;
  linear_taps(fl.cols, W, band_box.x, band_box.x + band_box.width, xi, xw);
  linear_taps(fl.rows, H, band_box.y, band_box.y + band_box.height, yi, yw);
  const int last_x = fl.cols - 1, last_y = fl.rows - 1;
  const double snap = o.unmix_snap, plane_min_sin2 = o.unmix_min_sin2;
  for (int y = band_box.y; y < band_box.y + band_box.height; ++y) {
    const uchar* p = bgr.ptr<uchar>(y);
    const uchar* b = m.band.ptr<uchar>(y);
    const float* d = m.diff.ptr<float>(y);
    const float* pl = m.plate.ptr<float>(y);
    const uchar* c = m.circle_mask.ptr<uchar>(y);
    float* a = m.alpha.ptr<float>(y);
    const int j = y - band_box.y;
    const float* r0 = fl.ptr<float>(yi[j]);
    const float* r1 = fl.ptr<float>(std::min(yi[j] + 1, last_y));
    const float ty = yw[j];
    for (int x = band_box.x; x < band_box.x + band_box.width; ++x) {
      if (!b[x] || !c[x]) continue;
      const int i = x - band_box.x;
      const int x0 = 3 * xi[i], x1 = 3 * std::min(xi[i] + 1, last_x);
      const float tx = xw[i];
      float fp[3];
      for (int ch = 0; ch < 3; ++ch) {
        const float top = r0[x0 + ch] + tx * (r0[x1 + ch] - r0[x0 + ch]);
        const float bot = r1[x0 + ch] + tx * (r1[x1 + ch] - r1[x0 + ch]);
        fp[ch] = top + ty * (bot - top);
      }
      // I = u·F + v·P in least squares (the plane of F and P through black:
      // the foreground's brightness u/α is free, so shading does not read as
      // coverage); α = 1 − v, snapped near 0 and 1 against noise
      const uchar* px = p + 3 * x;
      double ff = 0, pp = 0, fpd = 0, fi = 0, pi = 0;
      for (int ch = 0; ch < 3; ++ch) {
        const double fc = fp[ch], pc = pl[3 * x + ch], ic = px[ch];
        ff += fc * fc, pp += pc * pc, fpd += fc * pc, fi += fc * ic, pi += pc * ic;
      }
      const double det = ff * pp - fpd * fpd;
      if (det > plane_min_sin2 * ff * pp && det > 0) {
        const double v = (ff * pi - fpd * fi) / det;
        a[x] = static_cast<float>(std::clamp((1.0 - snap - v) / (1.0 - 2.0 * snap), 0.0, 1.0));
        continue;
      }
      // F and P nearly parallel (a screen-coloured foreground): the colour
      // difference's unmixing
      const float dp = std::max(dmin, colour_difference(pl + 3 * x, k));
      const float df = std::min(colour_difference(fp, k), dp - dmin);
      a[x] = std::clamp((tb - (d[x] - df) / (dp - df)) / span, 0.f, 1.f);
    }
  }
}

// Smooths the band's soft α with a guided filter (He et al.; guided_radius_px,
// guided_eps), only on the band's bounding box padded by the filter's reach
// (two box filters of radius r): the band's values are the same as a
// full-frame filter's, at a fraction of the cost. Returns that ROI, nothing
// when the filter does not run (guided_radius_px 0, or no band); the filtered
// α is in m.work1 there.
std::optional<cv::Rect> guided_filter_band(const KeyOptions& o, int k, const cv::Rect& band_box, Matte& m) {
  const int W = m.diff.cols, H = m.diff.rows;
  const int ka = (k + 1) % 3, kb = (k + 2) % 3;
  const float dmin = float(o.min_plate_difference);
  if (!(o.guided_radius_px > 0 && band_box.area() > 0)) return std::nullopt;
  const int pad = 2 * o.guided_radius_px + 2;
  const cv::Rect roi =
      cv::Rect(band_box.x - pad, band_box.y - pad, band_box.width + 2 * pad, band_box.height + 2 * pad) &
      cv::Rect(0, 0, W, H);
  // guide: the normalised colour difference d (where the screen/subject edge shows best)
  m.guide.create(roi.size(), CV_32F);
  for (int y = 0; y < roi.height; ++y) {
    const float* d = m.diff.ptr<float>(y + roi.y) + roi.x;
    const float* pl = m.plate.ptr<float>(y + roi.y) + 3 * roi.x;
    float* g = m.guide.ptr<float>(y);
    int x = 0;
#if CV_SIMD128
    // 4 at a time: v_max(a, b) is colour_difference's a > b ? a : b
    const cv::v_float32x4 vdmin = cv::v_setall_f32(dmin);
    for (; x + 4 <= roi.width; x += 4, pl += 12) {
      cv::v_float32x4 q[3];
      cv::v_load_deinterleave(pl, q[0], q[1], q[2]);
      cv::v_store(g + x, cv::v_load(d + x) / cv::v_max(vdmin, q[k] - cv::v_max(q[ka], q[kb])));
    }
#endif
    for (; x < roi.width; ++x, pl += 3)
      g[x] = d[x] / std::max(dmin, colour_difference(pl, k));
  }
  guided_filter_gray(m.guide, m.alpha(roi), o.guided_radius_px, o.guided_eps, m.work1, m.scratch);
  return roi;
}

// Final α: soft in the band (the guided filter's where it ran), the hard mask
// elsewhere, 0 outside the circle. Neither the mask nor the band reaches
// beyond hard_box: α = 0 there.
void final_alpha(const cv::Rect& hard_box, const std::optional<cv::Rect>& filtered_roi, Matte& m) {
  const int W = m.alpha.cols, H = m.alpha.rows;
  const bool filtered = filtered_roi.has_value();
  const cv::Rect roi = filtered_roi.value_or(cv::Rect());
  m.fg_box = hard_box;
  const cv::Rect hb = hard_box;
  for (int y = 0; y < H; ++y) {
    float* a = m.alpha.ptr<float>(y);
    if (y < hb.y || y >= hb.y + hb.height) {
      std::fill(a, a + W, 0.f);
      continue;
    }
    std::fill(a, a + hb.x, 0.f), std::fill(a + hb.x + hb.width, a + W, 0.f);
    const uchar* h = m.hard.ptr<uchar>(y);
    const uchar* b = m.band.ptr<uchar>(y);
    const uchar* c = m.circle_mask.ptr<uchar>(y);
    // columns [s0, s1) read the filtered α (inside the filter's ROI); the band
    // lies inside it, so elsewhere α is the hard mask's
    int s0 = hb.x, s1 = hb.x;
    if (!filtered) {
      s0 = hb.x, s1 = hb.x + hb.width;
    } else if (y >= roi.y && y < roi.y + roi.height) {
      s0 = std::max(hb.x, roi.x), s1 = std::max(s0, std::min(hb.x + hb.width, roi.x + roi.width));
    }
    for (int x = hb.x; x < s0; ++x) a[x] = float((c[x] != 0) & (h[x] != 0));
    for (int x = s1; x < hb.x + hb.width; ++x) a[x] = float((c[x] != 0) & (h[x] != 0));
    if (!filtered) {
      for (int x = s0; x < s1; ++x) {  // in place: the band keeps its unfiltered soft α
        const float v = b[x] ? std::clamp(a[x], 0.f, 1.f) : (h[x] ? 1.f : 0.f);
        a[x] = c[x] ? v : 0.f;
      }
    } else if (s1 > s0) {
      const float* f = m.work1.ptr<float>(y - roi.y) - roi.x;
      for (int x = s0; x < s1; ++x) {
        const float soft = std::min(std::max(f[x], 0.f), 1.f), hard = float(h[x] != 0);
        const float v = b[x] ? soft : hard;
        a[x] = c[x] ? v : 0.f;
      }
    }
  }
}

}  // namespace

void compute_matte(const cv::Mat& bgr, const KeyOptions& o, Matte& m, const std::string& where) {
  if (bgr.empty() || bgr.type() != CV_8UC3)
    throw_input_error(where, "expected a non-empty 8-bit BGR image for chroma keying, got type {} ({}x{})",
                      bgr.type(), bgr.cols, bgr.rows);
  const int k = key_channel(o.key_bgr);
  image_circle_mask(bgr, o, m);
  colour_difference_and_confident_screen(bgr, o, k, m);
  estimate_plate(bgr, o, m);
  soft_alpha(o, k, m);
  if (o.morph_radius_px > 0) open_hard_mask(o, m);
  if (o.min_component_area_px > 0) remove_small_components(o, m);
  const cv::Rect hard_box = edge_band(o, m);
  const cv::Rect band_box = hard_box.area() > 0 ? padded_box(m.band, 0) : cv::Rect();
  if (o.unmix_foreground && band_box.area() > 0) unmix_band(bgr, o, k, hard_box, band_box, m);
  const std::optional<cv::Rect> filtered_roi = guided_filter_band(o, k, band_box, m);
  final_alpha(hard_box, filtered_roi, m);
}

void extract_foreground(const cv::Mat& bgr, const Matte& m, const KeyOptions& o, cv::Mat& fg) {
  CV_Assert(bgr.type() == CV_8UC3 && m.alpha.size() == bgr.size());
  const int k = key_channel(o.key_bgr);
  const int ka = (k + 1) % 3, kb = (k + 2) % 3;
  fg.create(bgr.size(), CV_32FC3);
  // α = 0 outside fg_box (compute_matte): zeros there
  const cv::Rect box = m.fg_box & cv::Rect(0, 0, bgr.cols, bgr.rows);
  for (int y = 0; y < bgr.rows; ++y) {
    float* q = fg.ptr<float>(y);
    if (y < box.y || y >= box.y + box.height) {
      std::fill(q, q + 3 * bgr.cols, 0.f);
      continue;
    }
    std::fill(q, q + 3 * box.x, 0.f), std::fill(q + 3 * (box.x + box.width), q + 3 * bgr.cols, 0.f);
    const uchar* p = bgr.ptr<uchar>(y) + 3 * box.x;
    const float* a = m.alpha.ptr<float>(y) + box.x;
    const float* pl = m.plate.ptr<float>(y) + 3 * box.x;
    q += 3 * box.x;
    int x = 0;
#if CV_SIMD128
    // 16 pixels at a time, the same IEEE operations as below; the clamp as
    // min(max(v, 0), 255α) and the despill as v_min/v_max give the same
    // floats (v is never −0 or NaN: I − (1 − α)P with I ≥ +0, (1 − α)P ≥ +0)
    const cv::v_float32x4 zero = cv::v_setzero_f32(), one = cv::v_setall_f32(1.f), v255 = cv::v_setall_f32(255.f);
    for (; x + 16 <= box.width; x += 16, p += 48, pl += 48, q += 48) {
      cv::v_uint8x16 c8[3];
      cv::v_load_deinterleave(p, c8[0], c8[1], c8[2]);
      cv::v_float32x4 cf[3][4];
      for (int c = 0; c < 3; ++c) {
        cv::v_uint16x8 h16[2];
        cv::v_expand(c8[c], h16[0], h16[1]);
        for (int h = 0; h < 2; ++h) {
          cv::v_uint32x4 w32[2];
          cv::v_expand(h16[h], w32[0], w32[1]);
          cf[c][2 * h] = cv::v_cvt_f32(cv::v_reinterpret_as_s32(w32[0]));
          cf[c][2 * h + 1] = cv::v_cvt_f32(cv::v_reinterpret_as_s32(w32[1]));
        }
      }
      for (int g = 0; g < 4; ++g) {
        const cv::v_float32x4 al = cv::v_load(a + x + 4 * g);
        const cv::v_float32x4 positive = al > zero, hi = v255 * al, bgw = one - al;
        cv::v_float32x4 pc[3], r[3];
        cv::v_load_deinterleave(pl + 12 * g, pc[0], pc[1], pc[2]);
        for (int c = 0; c < 3; ++c) r[c] = cv::v_min(cv::v_max(cf[c][g] - bgw * pc[c], zero), hi);
        if (o.suppress_spill) r[k] = cv::v_min(r[k], cv::v_max(r[ka], r[kb]));
        for (int c = 0; c < 3; ++c) r[c] = cv::v_select(positive, r[c], zero);
        cv::v_store_interleave(q + 12 * g, r[0], r[1], r[2]);
      }
    }
#endif
    for (; x < box.width; ++x, p += 3, pl += 3, q += 3) {
      const float al = a[x];
      if (al <= 0.f) {
        q[0] = q[1] = q[2] = 0.f;
        continue;
      }
      const float hi = 255.f * al, bgw = 1.f - al;
      for (int c = 0; c < 3; ++c) q[c] = std::clamp(float(p[c]) - bgw * pl[c], 0.f, hi);
      if (o.suppress_spill) q[k] = std::min(q[k], std::max(q[ka], q[kb]));
    }
  }
}

}  // namespace egocap::augment
