#include "augment/filters.h"

#include <algorithm>

#include <opencv2/core.hpp>

namespace egocap::augment {

namespace {

// Source index of each position in [-r, n + r) under cv::BORDER_REFLECT
// (fedcba|abcdefgh|hgfedcb), repeated for windows wider than the image.
void reflect_table(int n, int r, std::vector<int>& t) {
  t.resize(static_cast<size_t>(n + 2 * r));
  for (int i = -r; i < n + r; ++i) t[static_cast<size_t>(i + r)] = cv::borderInterpolate(i, n, cv::BORDER_REFLECT);
}

constexpr int kRows = 4;  // output rows whose horizontal running sums run interleaved

// Horizontal window sums of R rows × NQ quantities: for each (row, quantity)
// the running sum along x, h(0) = Σ_{k=0}^{2r} c[ci[k]] left to right, then
// h(x) = (h(x−1) + c[ci[x+2r]]) − c[ci[x−1]] — one dependent chain per row and
// quantity, so R·NQ independent chains run side by side instead of NQ.
// col(q, j): the vertical sums of quantity q for row j of the block; out(q, j):
// where the W sums go.
template <int R, int NQ>
void horizontal_sums(int W, int r, const int* ci, double* const* col, double* const* out) {
  double h[R * NQ];
  for (int j = 0; j < R * NQ; ++j) {
    const double* c = col[j];
    double v = 0;
    for (int k = 0; k <= 2 * r; ++k) v += c[ci[k]];
    h[j] = v;
    out[j][0] = v;
  }
  for (int x = 1; x < W; ++x) {
    const int add = ci[x + 2 * r], sub = ci[x - 1];
    for (int j = 0; j < R * NQ; ++j) {
      h[j] = (h[j] + col[j][add]) - col[j][sub];
      out[j][x] = h[j];
    }
  }
}

// One box pass over a W×H image for NQ quantities. `load(y, q, v)` fills v[x]
// (x in [0, W)) with quantity q of source row y as float; the vertical window
// sums are running sums in double (one array per row of a block of kRows
// output rows), the horizontal ones too (horizontal_sums), and `sink(y, s)`
// receives, for output row y, the NQ rows of W window sums (double, not
// normalised): s[q][x].
template <int NQ, class Load, class Sink>
void box_pass(int W, int H, int r, GuidedScratch& s, Load load, Sink sink) {
  reflect_table(H, r, s.row_idx);
  reflect_table(W, r, s.col_idx);
  const int* ri = s.row_idx.data() + r;  // ri[y] for y in [-r, H + r)
  const int* ci = s.col_idx.data();      // ci[x + r]
  const size_t w = static_cast<size_t>(W);
  s.col.assign(static_cast<size_t>(NQ * kRows) * w, 0.0);
  s.sums.resize(static_cast<size_t>(NQ * kRows) * w);
  s.in.resize(w);
  s.out.resize(w);
  // col + (j * NQ + q) * w: vertical sums of quantity q for row j of the block
  auto col = [&](int j, int q) { return s.col.data() + static_cast<size_t>(j * NQ + q) * w; };
  auto sum = [&](int j, int q) { return s.sums.data() + static_cast<size_t>(j * NQ + q) * w; };
  float* in = s.in.data();
  float* out = s.out.data();
  for (int q = 0; q < NQ; ++q) {
    double* c = col(0, q);
    for (int k = -r; k <= r; ++k) {
      load(ri[k], q, in);
      for (int x = 0; x < W; ++x) c[x] += double(in[x]);
    }
  }
  for (int y0 = 0; y0 < H; y0 += kRows) {
    const int n = std::min(kRows, H - y0);
    // vertical sums of rows y0 .. y0 + n - 1, each from the one before (row
    // y0's from the previous block's last, which is full: only the last block
    // can be short)
    for (int j = 0; j < n; ++j) {
      const int y = y0 + j;
      if (y == 0) continue;
      for (int q = 0; q < NQ; ++q) {
        const double* prev = j ? col(j - 1, q) : col(kRows - 1, q);
        double* c = col(j, q);
        load(ri[y + r], q, in);
        load(ri[y - r - 1], q, out);
        for (int x = 0; x < W; ++x) c[x] = (prev[x] + double(in[x])) - double(out[x]);
      }
    }
    double* cp[kRows * NQ];
    double* sp[kRows * NQ];
    for (int j = 0; j < n; ++j)
      for (int q = 0; q < NQ; ++q) cp[j * NQ + q] = col(j, q), sp[j * NQ + q] = sum(j, q);
    if (n == kRows)
      horizontal_sums<kRows, NQ>(W, r, ci, cp, sp);
    else
      for (int j = 0; j < n; ++j) horizontal_sums<1, NQ>(W, r, ci, cp + j * NQ, sp + j * NQ);
    for (int j = 0; j < n; ++j) {
      const double* rows[NQ];
      for (int q = 0; q < NQ; ++q) rows[q] = sum(j, q);
      sink(y0 + j, rows);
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
  const bool self = I.data == p.data && I.step == p.step;
  if (self) {
    // quantities: I, I² (f(p) = f(I), f(I·p) = f(I²))
    box_pass<2>(
        W, H, r, s,
        [&](int y, int k, float* v) {
          const float* g = I.ptr<float>(y);
          if (k == 0)
            for (int x = 0; x < W; ++x) v[x] = g[x];
          else
            for (int x = 0; x < W; ++x) v[x] = g[x] * g[x];
        },
        [&](int y, const double* const* h) {
          float* ra = s.a.ptr<float>(y);
          float* rb = s.b.ptr<float>(y);
          const double *h0 = h[0], *h1 = h[1];
          for (int x = 0; x < W; ++x) {
            const float mi = float(h0[x] * scale), cii = float(h1[x] * scale);
            const float var = cii - mi * mi;
            const float a = (cii - mi * mi) / (var + e);
            ra[x] = a;
            rb[x] = mi - a * mi;
          }
        });
  } else {
    // quantities: I, p, I·p, I²
    box_pass<4>(
        W, H, r, s,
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
        [&](int y, const double* const* h) {
          float* ra = s.a.ptr<float>(y);
          float* rb = s.b.ptr<float>(y);
          const double *h0 = h[0], *h1 = h[1], *h2 = h[2], *h3 = h[3];
          for (int x = 0; x < W; ++x) {
            const float mi = float(h0[x] * scale), mp = float(h1[x] * scale);
            const float cip = float(h2[x] * scale), cii = float(h3[x] * scale);
            const float var = cii - mi * mi;
            const float a = (cip - mi * mp) / (var + e);
            ra[x] = a;
            rb[x] = mp - a * mi;
          }
        });
  }
  box_pass<2>(
      W, H, r, s,
      [&](int y, int k, float* v) {
        const float* src = (k == 0 ? s.a : s.b).ptr<float>(y);
        std::copy(src, src + W, v);
      },
      [&](int y, const double* const* h) {
        const float* g = I.ptr<float>(y);
        float* d = q.ptr<float>(y);
        const double *h0 = h[0], *h1 = h[1];
        for (int x = 0; x < W; ++x) {
          const float ma = float(h0[x] * scale), mb = float(h1[x] * scale);
          d[x] = ma * g[x] + mb;
        }
      });
}

}  // namespace egocap::augment
