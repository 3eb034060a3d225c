#include "augment/jitter.h"

#include <algorithm>
#include <cstring>
#include <utility>
#include <vector>

#include <cmath>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#include <opencv2/imgproc.hpp>

namespace egocap::augment {

cv::Matx23d resize_transform(cv::Size from, cv::Size to) {
  const double sx = double(to.width) / from.width, sy = double(to.height) / from.height;
  return cv::Matx23d(sx, 0, 0.5 * sx - 0.5, 0, sy, 0.5 * sy - 0.5);
}

cv::Matx23d jitter_transform(cv::Size size, const GeometricJitter& j) {
  const double cx = (size.width - 1) * 0.5, cy = (size.height - 1) * 0.5;
  const double m = j.mirror ? -1.0 : 1.0;
  // x' = cx + m·s·(x − cx)   (mirror: (W−1) − [cx + s(x − cx)] = cx − s(x − cx))
  return cv::Matx23d(m * j.scale, 0, cx - m * j.scale * cx, 0, j.scale, cy - j.scale * cy);
}

cv::Matx23d compose(const cv::Matx23d& b, const cv::Matx23d& a) {
  const cv::Matx33d A(a(0, 0), a(0, 1), a(0, 2), a(1, 0), a(1, 1), a(1, 2), 0, 0, 1);
  const cv::Matx33d B(b(0, 0), b(0, 1), b(0, 2), b(1, 0), b(1, 1), b(1, 2), 0, 0, 1);
  const cv::Matx33d C = B * A;
  return cv::Matx23d(C(0, 0), C(0, 1), C(0, 2), C(1, 0), C(1, 1), C(1, 2));
}

Keypoints transform_keypoints(const Keypoints& in, const cv::Matx23d& t, bool mirrored, cv::Size size) {
  Keypoints out{};
  for (int i = 0; i < kNumLabels; ++i) {
    const Keypoint& k = in[i];
    Keypoint& o = out[mirrored ? kLabelFlip[i] : i];
    if (k.visibility == Visibility::kNotLabelled || !std::isfinite(k.x_px) || !std::isfinite(k.y_px)) {
      o = Keypoint{};
      continue;
    }
    const double x = t(0, 0) * k.x_px + t(0, 1) * k.y_px + t(0, 2);
    const double y = t(1, 0) * k.x_px + t(1, 1) * k.y_px + t(1, 2);
    if (x >= -0.5 && x < size.width - 0.5 && y >= -0.5 && y < size.height - 0.5)
      o = Keypoint{x, y, k.visibility};
    else
      o = Keypoint{};
  }
  return out;
}

namespace {

// Taps of a 1-D bilinear resampling x_src = c + (x_dst − c)·inv (the inverse of
// a scale about c), for every destination index: sources i0, i1 = i0 + 1 with
// weights w0 + w1 = 256 (8-bit fixed point); a tap outside [0, n) gets weight
// 0 (the black border of cv::BORDER_CONSTANT) and a valid index.
struct Taps {
  std::vector<int> i0, i1;
  std::vector<int> first;  ///< floor of the source position (before the outside taps become index 0): monotone
  std::vector<int> w0, w1;
};
void taps_1d(int n, double c, double inv, bool mirror, Taps& t) {
  t.i0.resize(n), t.i1.resize(n), t.w0.resize(n), t.w1.resize(n), t.first.resize(n);
  for (int d = 0; d < n; ++d) {
    const double xd = mirror ? (n - 1) - d : d;  // the mirror maps d to the unmirrored position
    const double x = c + (xd - c) * inv;
    const double fl = std::floor(x);
    const int i = static_cast<int>(fl);
    const int w = static_cast<int>(std::lround((x - fl) * 256.0));
    int w0 = 256 - w, w1 = w;
    int i0 = i, i1 = i + 1;
    if (i0 < 0 || i0 >= n) w0 = 0, i0 = 0;
    if (i1 < 0 || i1 >= n) w1 = 0, i1 = 0;
    t.i0[d] = i0, t.i1[d] = i1, t.w0[d] = w0, t.w1[d] = w1, t.first[d] = i;
  }
}

}  // namespace

void apply_jitter(const cv::Mat& src, const GeometricJitter& j, cv::Mat& dst, const std::vector<RowSpan>& nonzero_rows) {
  CV_Assert(src.data != dst.data || src.empty());
  if (j.scale == 1.0) {
    if (j.mirror)
      cv::flip(src, dst, 1);
    else
      src.copyTo(dst);
    return;
  }
  CV_Assert(src.type() == CV_8UC3);
  // Scale about the centre and mirror are separable: per output row a blend of
  // two source rows (16-bit), then per output pixel a blend of two of its
  // columns. Bilinear like cv::warpAffine(INTER_LINEAR, BORDER_CONSTANT 0),
  // with 1/256 instead of 1/32 px weights.
  const int W = src.cols, H = src.rows;
  dst.create(src.size(), CV_8UC3);
  thread_local Taps tx, ty;
  thread_local std::vector<uint16_t> row;
  taps_1d(W, (W - 1) * 0.5, 1.0 / j.scale, j.mirror, tx);
  taps_1d(H, (H - 1) * 0.5, 1.0 / j.scale, false, ty);
  row.resize(3 * static_cast<size_t>(W) + 1);  // + 1: the 4-lane loads of the last pixel
  // locals: the uchar stores below may alias anything, so the tables are read
  // through plain pointers held in registers
  const int* const xi0 = tx.i0.data();
  const int* const xi1 = tx.i1.data();
  const int* const xw0 = tx.w0.data();
  const int* const xw1 = tx.w1.data();
  uint16_t* const r = row.data();
  const bool spans = static_cast<int>(nonzero_rows.size()) == H;
  for (int y = 0; y < H; ++y) {
    uchar* q = dst.ptr<uchar>(y);
    const int wa = ty.w0[y], wb = ty.w1[y];
    if (wa == 0 && wb == 0) {
      std::memset(q, 0, 3 * static_cast<size_t>(W));
      continue;
    }
    const uchar* a = src.ptr<uchar>(ty.i0[y]);
    const uchar* b = src.ptr<uchar>(ty.i1[y]);
    int d0 = 0, d1 = W;  // output columns to compute; outside, every tap with weight > 0 reads a 0
    if (spans) {
      RowSpan s{W, 0};
      for (const auto& [row, w] : {std::pair{ty.i0[y], wa}, std::pair{ty.i1[y], wb}})
        if (w > 0 && nonzero_rows[row].x0 < nonzero_rows[row].x1)
          s.x0 = std::min(s.x0, nonzero_rows[row].x0), s.x1 = std::max(s.x1, nonzero_rows[row].x1);
      auto touches = [&](int d) {
        return (xw0[d] > 0 && xi0[d] >= s.x0 && xi0[d] < s.x1) || (xw1[d] > 0 && xi1[d] >= s.x0 && xi1[d] < s.x1);
      };
      // floor(source x) is monotone in x (decreasing when mirrored): the
      // columns whose taps both lie left of s.x0 or right of s.x1 − 1 form
      // the two ends, found by bisection; the scans then start from there
      const int* const fb = tx.first.data();
      auto point = [&](auto pred) { return static_cast<int>(std::partition_point(fb, fb + W, pred) - fb); };
      const int lo_end = j.mirror ? point([&](int v) { return v >= s.x1; }) : point([&](int v) { return v < s.x0 - 1; });
      const int hi_end = j.mirror ? point([&](int v) { return v >= s.x0 - 1; }) : point([&](int v) { return v < s.x1; });
      d1 = hi_end, d0 = std::min(lo_end, d1);
      while (d0 < d1 && !touches(d0)) ++d0;
      while (d1 > d0 && !touches(d1 - 1)) --d1;
      std::memset(q, 0, 3 * static_cast<size_t>(d0));
      std::memset(q + 3 * d1, 0, 3 * static_cast<size_t>(W - d1));
      if (d0 >= d1) continue;
    }
    // the row blend only on the source columns that taps of [d0, d1) read:
    // floor(source x) is monotone in x, so its values at both ends bound them
    // (a tap outside the image has index 0 and weight 0: r[0..2] is read, and
    // only ever multiplied by 0)
    const int f0 = std::min(tx.first[d0], tx.first[d1 - 1]), f1 = std::max(tx.first[d0], tx.first[d1 - 1]);
    const int lo = std::clamp(f0, 0, W - 1), hi = std::clamp(f1 + 2, lo, W);
    for (int i = 3 * lo; i < 3 * hi; ++i) r[i] = static_cast<uint16_t>(a[i] * wa + b[i] * wb);
    int x = d0;
#if defined(__SSE2__)
    // two output pixels per step, 16-bit lanes (B, G, R, next B) per tap,
    // 32-bit products from the low and high halves of the 16×16 multiply: the
    // same integers as the scalar loop below. Each pixel is stored as 4 bytes,
    // the 4th overwritten by the next pixel: pairs stop 2 pixels before d1.
    const __m128i round = _mm_set1_epi32(32768);
    auto load4 = [](const uint16_t* v) { return _mm_loadl_epi64(reinterpret_cast<const __m128i*>(v)); };
    for (; x + 2 < d1; x += 2) {
      const __m128i A = _mm_unpacklo_epi64(load4(r + 3 * xi0[x]), load4(r + 3 * xi0[x + 1]));
      const __m128i B = _mm_unpacklo_epi64(load4(r + 3 * xi1[x]), load4(r + 3 * xi1[x + 1]));
      const __m128i WA = _mm_unpacklo_epi64(_mm_set1_epi16(static_cast<short>(xw0[x])),
                                            _mm_set1_epi16(static_cast<short>(xw0[x + 1])));
      const __m128i WB = _mm_unpacklo_epi64(_mm_set1_epi16(static_cast<short>(xw1[x])),
                                            _mm_set1_epi16(static_cast<short>(xw1[x + 1])));
      const __m128i alo = _mm_mullo_epi16(A, WA), ahi = _mm_mulhi_epu16(A, WA);
      const __m128i blo = _mm_mullo_epi16(B, WB), bhi = _mm_mulhi_epu16(B, WB);
      __m128i s0 = _mm_add_epi32(_mm_unpacklo_epi16(alo, ahi), _mm_unpacklo_epi16(blo, bhi));
      __m128i s1 = _mm_add_epi32(_mm_unpackhi_epi16(alo, ahi), _mm_unpackhi_epi16(blo, bhi));
      s0 = _mm_srli_epi32(_mm_add_epi32(s0, round), 16);
      s1 = _mm_srli_epi32(_mm_add_epi32(s1, round), 16);
      const __m128i v = _mm_packus_epi16(_mm_packs_epi32(s0, s1), _mm_setzero_si128());  // each <= 255
      const uint64_t px = static_cast<uint64_t>(_mm_cvtsi128_si64(v));
      const uint32_t first = static_cast<uint32_t>(px), second = static_cast<uint32_t>(px >> 32);
      std::memcpy(q + 3 * x, &first, 4);
      std::memcpy(q + 3 * x + 3, &second, 4);
    }
#endif
    for (; x < d1; ++x) {
      const uint16_t* p0 = r + 3 * xi0[x];
      const uint16_t* p1 = r + 3 * xi1[x];
      const uint32_t w0 = static_cast<uint32_t>(xw0[x]), w1 = static_cast<uint32_t>(xw1[x]);
      const uint32_t v0 = (p0[0] * w0 + p1[0] * w1 + 32768u) >> 16;
      const uint32_t v1 = (p0[1] * w0 + p1[1] * w1 + 32768u) >> 16;
      const uint32_t v2 = (p0[2] * w0 + p1[2] * w1 + 32768u) >> 16;
      q[3 * x] = static_cast<uchar>(v0), q[3 * x + 1] = static_cast<uchar>(v1), q[3 * x + 2] = static_cast<uchar>(v2);
    }
  }
}

std::array<uchar, 256> gamma_table(double gamma) {
  std::array<uchar, 256> t{};
  for (int v = 0; v < 256; ++v) t[v] = cv::saturate_cast<uchar>(255.0 * std::pow(v / 255.0, gamma));
  return t;
}

}  // namespace egocap::augment
