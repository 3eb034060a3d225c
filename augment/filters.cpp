#include "augment/filters.h"

#include <opencv2/core.hpp>

namespace egocap::augment {

namespace {

// Source index of each position in [-r, n + r) under cv::BORDER_REFLECT
// (fedcba|abcdefgh|hgfedcb), repeated for windows wider than the image.
void reflect_table(int n, int r, std::vector<int>& t) {
  t.resize(static_cast<size_t>(n + 2 * r));
  for (int i = -r; i < n + r; ++i) t[static_cast<size_t>(i + r)] = cv::borderInterpolate(i, n, cv::BORDER_REFLECT);
}

// One box pass over a W×H image for NQ quantities. `load(y, q, v)` fills v[x]
// (x in [0, W)) with quantity q of source row y as float; the vertical window
// sums are running sums in double (col), the horizontal ones too, and
// `sink(y, x, s)` receives the NQ window sums (double, not normalised) of
// output pixel (x, y).
template <int NQ, class Load, class Sink>
void box_pass(int W, int H, int r, GuidedScratch& s, std::vector<float>& in, std::vector<float>& out, Load load,
              Sink sink) {
  reflect_table(H, r, s.row_idx);
  reflect_table(W, r, s.col_idx);
  const int* ri = s.row_idx.data() + r;  // ri[y] for y in [-r, H + r)
  const int* ci = s.col_idx.data();      // ci[x + r]
  s.col.assign(static_cast<size_t>(NQ) * W, 0.0);
  in.resize(static_cast<size_t>(W));
  out.resize(static_cast<size_t>(W));
  for (int q = 0; q < NQ; ++q) {
    double* c = s.col.data() + static_cast<size_t>(q) * W;
    for (int k = -r; k <= r; ++k) {
      load(ri[k], q, in.data());
      for (int x = 0; x < W; ++x) c[x] += double(in[x]);
    }
  }
  for (int y = 0; y < H; ++y) {
    if (y > 0) {
      for (int q = 0; q < NQ; ++q) {
        double* c = s.col.data() + static_cast<size_t>(q) * W;
        load(ri[y + r], q, in.data());
        load(ri[y - r - 1], q, out.data());
        for (int x = 0; x < W; ++x) c[x] = (c[x] + double(in[x])) - double(out[x]);
      }
    }
    double h[NQ];
    for (int q = 0; q < NQ; ++q) {
      const double* c = s.col.data() + static_cast<size_t>(q) * W;
      double v = 0;
      for (int k = 0; k <= 2 * r; ++k) v += c[ci[k]];
      h[q] = v;
    }
    for (int x = 0;;) {
      sink(y, x, h);
      if (++x == W) break;
      const int add = ci[x + 2 * r], sub = ci[x - 1];
      for (int q = 0; q < NQ; ++q) {
        const double* c = s.col.data() + static_cast<size_t>(q) * W;
        h[q] = (h[q] + c[add]) - c[sub];
      }
    }
  }
}

}  // namespace

void guided_filter_gray(const cv::Mat& I, const cv::Mat& p, int r, double eps, cv::Mat& q, GuidedScratch& s) {
  CV_Assert(I.type() == CV_32F && p.type() == CV_32F && I.size() == p.size() && r >= 0);
  const int W = I.cols, H = I.rows;
  const double scale = 1.0 / double((2 * r + 1) * (2 * r + 1));
  const float e = static_cast<float>(eps);
  s.a.create(I.size(), CV_32F);
  s.b.create(I.size(), CV_32F);
  q.create(I.size(), CV_32F);
  static thread_local std::vector<float> in, out;
  // a, b on the spot from the four means (float, in the header's order)
  auto ab = [&](int y, int x, const double* h, int ip, int ii) {
    const float mi = float(h[0] * scale), mp = float(h[1] * scale);
    const float cip = float(h[ip] * scale), cii = float(h[ii] * scale);
    const float var = cii - mi * mi;
    const float a = (cip - mi * mp) / (var + e);
    s.a.ptr<float>(y)[x] = a;
    s.b.ptr<float>(y)[x] = mp - a * mi;
  };
  const bool self = I.data == p.data && I.step == p.step;
  if (self) {
    // quantities: I, I (as p), I²
    box_pass<2>(
        W, H, r, s, in, out,
        [&](int y, int k, float* v) {
          const float* g = I.ptr<float>(y);
          if (k == 0)
            for (int x = 0; x < W; ++x) v[x] = g[x];
          else
            for (int x = 0; x < W; ++x) v[x] = g[x] * g[x];
        },
        [&](int y, int x, const double* h) {
          const float mi = float(h[0] * scale), cii = float(h[1] * scale);
          const float var = cii - mi * mi;
          const float a = (cii - mi * mi) / (var + e);
          s.a.ptr<float>(y)[x] = a;
          s.b.ptr<float>(y)[x] = mi - a * mi;
        });
  } else {
    // quantities: I, p, I·p, I²
    box_pass<4>(
        W, H, r, s, in, out,
        [&](int y, int k, float* v) {
          const float* g = I.ptr<float>(y);
          const float* pp = p.ptr<float>(y);
          switch (k) {
            case 0:
              for (int x = 0; x < W; ++x) v[x] = g[x];
              break;
            case 1:
              for (int x = 0; x < W; ++x) v[x] = pp[x];
              break;
            case 2:
              for (int x = 0; x < W; ++x) v[x] = g[x] * pp[x];
              break;
            default:
              for (int x = 0; x < W; ++x) v[x] = g[x] * g[x];
          }
        },
        [&](int y, int x, const double* h) { ab(y, x, h, 2, 3); });
  }
  box_pass<2>(
      W, H, r, s, in, out,
      [&](int y, int k, float* v) {
        const float* src = (k == 0 ? s.a : s.b).ptr<float>(y);
        for (int x = 0; x < W; ++x) v[x] = src[x];
      },
      [&](int y, int x, const double* h) {
        const float ma = float(h[0] * scale), mb = float(h[1] * scale);
        q.ptr<float>(y)[x] = ma * I.ptr<float>(y)[x] + mb;
      });
}

}  // namespace egocap::augment
