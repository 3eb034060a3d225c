// Prediction-guided corners (capture/detect.h refine_predicted_corners): a
// predicted saddle corner refined from its prediction and kept when the image
// around it looks like that corner of the board.

#include <algorithm>
#include <cmath>
#include <optional>

#include <opencv2/imgproc.hpp>

#include "capture/board_type.h"
#include "capture/detect.h"
#include "capture/image_sampling.h"
#include "core/error.h"

namespace egocap::capture {
namespace {

/// The local affine frame of a predicted corner: pixel offset d ↔ board
/// offset (a, b) in squares, d = a·step_x + b·step_y.
struct LocalGrid {
  Vec2 sx, sy;
  Eigen::Matrix2d to_squares;  // inverse of [sx sy]
  bool ok = false;
  LocalGrid(const Vec2& step_x, const Vec2& step_y) : sx(step_x), sy(step_y) {
    Eigen::Matrix2d A;
    A.col(0) = sx, A.col(1) = sy;
    const double det = A.determinant();
    ok = std::isfinite(det) && std::abs(det) > 1e-9;
    if (ok) to_squares = A.inverse();
  }
  /// Pixel bounding box (inclusive) of the parallelogram |a|, |b| <= r around c.
  void box(const Vec2& c, double r, int& x0, int& y0, int& x1, int& y1) const {
    const Vec2 e = r * (sx.cwiseAbs() + sy.cwiseAbs());
    x0 = static_cast<int>(std::floor(c.x() - e.x())), x1 = static_cast<int>(std::ceil(c.x() + e.x()));
    y0 = static_cast<int>(std::floor(c.y() - e.y())), y1 = static_cast<int>(std::ceil(c.y() + e.y()));
  }
};

/// Saddle point of a checkerboard corner (Förstner's gradient-orthogonality
/// estimate, the one cv::cornerSubPix solves): the point q minimising
/// Σ w·(g·(x − q))² over pixels x of a window, g the image gradient there —
/// every pixel on an edge through q has g ⟂ (x − q). The window is the
/// parallelogram |a|, |b| <= r (squares of the local grid, tapered weights)
/// instead of cornerSubPix's axis-aligned square: on a foreshortened,
/// sheared board the square window reaches the neighbouring parallel edges
/// (they are only the parallelogram's height away) and drags the corner
/// (measured: 0.5-0.9 px on synth's 40-60 degree views). Iterates from `q`;
/// false when the window leaves the image or the system is singular.
bool refine_saddle(const cv::Mat& grey, const LocalGrid& g, double r, Vec2& q, int max_iterations = 20) {
  for (int it = 0; it < max_iterations; ++it) {
    int x0, y0, x1, y1;
    g.box(q, r, x0, y0, x1, y1);
    if (x0 < 1 || y0 < 1 || x1 > grey.cols - 2 || y1 > grey.rows - 2) return false;
    Eigen::Matrix2d M = Eigen::Matrix2d::Zero();
    Vec2 rhs = Vec2::Zero();
    for (int y = y0; y <= y1; ++y) {
      const uint8_t* row = grey.ptr<uint8_t>(y);
      const uint8_t* up = grey.ptr<uint8_t>(y - 1);
      const uint8_t* down = grey.ptr<uint8_t>(y + 1);
      for (int x = x0; x <= x1; ++x) {
        const Vec2 ab = g.to_squares * (Vec2(x, y) - q);
        const double ua = std::abs(ab.x()) / r, ub = std::abs(ab.y()) / r;
        if (ua >= 1 || ub >= 1) continue;
        const double w = (1 - ua * ua) * (1 - ub * ub);
        const Vec2 grad(0.5 * (row[x + 1] - row[x - 1]), 0.5 * (down[x] - up[x]));
        const Eigen::Matrix2d G = w * grad * grad.transpose();
        M += G;
        rhs += G * Vec2(x, y);
      }
    }
    const double det = M.determinant();
    if (!(det > 1e-9 * M.trace() * M.trace()) || !(M.trace() > 0)) return false;
    const Vec2 next = M.inverse() * rhs;
    if (!next.allFinite()) return false;
    const double step = (next - q).norm();
    q = next;
    if (step < 1e-3) return true;
  }
  return true;
}

}  // namespace

std::vector<CornerObservation> refine_predicted_corners(const cv::Mat& grey, const Board& board,
                                                        const std::vector<PredictedCorner>& predicted,
                                                        const GuidedCornerOptions& o, GuidedCornerStats* stats) {
  if (!board_type_info(board.type()).saddle_corners)
    throw InputError("refine_predicted_corners: checkerboard boards only (AprilGrid corners are not saddle points)");
  o.validate();
  if (grey.empty() || grey.type() != CV_8UC1)
    throw InputError("refine_predicted_corners: expected a non-empty 8-bit single-channel image");
  GuidedCornerStats st;
  std::vector<CornerObservation> out;
  const double s = board.spec().square_size_m;
  // Quadrant samples, in squares from the corner along each axis: around the
  // middle of each adjacent square, clear of its edges (blur).
  constexpr double kQuad[3] = {0.35, 0.5, 0.65};
  for (const PredictedCorner& pc : predicted) {
    ++st.predicted;
    const auto P = board.corner_point(pc.corner_id);
    if (!P || !pc.uv_px.allFinite() || !pc.step_x_px.allFinite() || !pc.step_y_px.allFinite()) {
      ++st.outside;
      continue;
    }
    // The grid's line spacing: the parallelogram's smaller height (a sheared
    // square brings the next parallel edge closer than its side's length).
    const double det = std::abs(pc.step_x_px.x() * pc.step_y_px.y() - pc.step_x_px.y() * pc.step_y_px.x());
    const double spacing = det / std::max({pc.step_x_px.norm(), pc.step_y_px.norm(), 1e-9});
    if (!(spacing >= o.min_spacing_px)) {
      ++st.too_small;
      continue;
    }
    const LocalGrid grid(pc.step_x_px, pc.step_y_px);
    const double max_shift = std::min(o.max_shift_px, o.max_shift_frac * spacing);
    // Everything sampled stays inside the image (the window's box and the
    // quadrant samples around a corner shifted by up to max_shift).
    const Vec2 diag = pc.step_x_px.cwiseAbs() + pc.step_y_px.cwiseAbs();
    const double reach = std::max(o.window_squares, kQuad[2]) * diag.maxCoeff() + max_shift + 3.0;
    const Vec2& uv = pc.uv_px;
    if (!grid.ok || !(uv.x() - reach >= 0 && uv.y() - reach >= 0 && uv.x() + reach <= grey.cols - 1.0 &&
                      uv.y() + reach <= grey.rows - 1.0)) {
      ++st.outside;
      continue;
    }
    Vec2 p = uv;
    if (!refine_saddle(grey, grid, o.window_squares, p) || (p - uv).norm() > max_shift) {
      ++st.shifted;
      continue;
    }
    // Quadrant means, sorted into the squares the board prints white and black.
    double white[2] = {0, 0}, black[2] = {0, 0};
    int n_white = 0, n_black = 0;
    bool inside = true;
    for (int qx = -1; qx <= 1 && inside; qx += 2)
      for (int qy = -1; qy <= 1 && inside; qy += 2) {
        double sum = 0;
        for (double a : kQuad)
          for (double b : kQuad) {
            const Vec2 q = p + qx * a * pc.step_x_px + qy * b * pc.step_y_px;
            const auto v = bilinear(grey, q.x(), q.y());
            if (!v) {
              inside = false;
              break;
            }
            sum += *v;
          }
        if (!inside) break;
        const double albedo = board.albedo(Vec2(P->x() + 0.5 * qx * s, P->y() + 0.5 * qy * s));
        if (albedo > 0.5 && n_white < 2) white[n_white++] = sum / 9.0;
        else if (albedo >= 0 && albedo <= 0.5 && n_black < 2) black[n_black++] = sum / 9.0;
      }
    if (!inside || n_white != 2 || n_black != 2) {
      ++st.outside;
      continue;
    }
    const double contrast = 0.5 * (white[0] + white[1] - black[0] - black[1]);
    const double separation = std::min(white[0], white[1]) - std::max(black[0], black[1]);
    if (!(contrast >= o.min_contrast) || !(separation >= o.min_quadrant_separation * contrast)) {
      ++st.low_contrast;
      continue;
    }
    // The neighbourhood must look like this corner of this board: normalised
    // correlation with the ideal saddle (sign(a)·sign(b), the printed
    // polarity) over |a|, |b| <= 0.6 squares, pixels within 1.5 px of the two
    // edges left out (blur). An occluder over the corner (even one symmetric
    // about it, which the tests below cannot see) leaves a flat patch there.
    {
      const double pol = board.albedo(Vec2(P->x() + 0.5 * s, P->y() + 0.5 * s)) > 0.5 ? 1.0 : -1.0;
      const double h_a = det / std::max(pc.step_y_px.norm(), 1e-9);  // px per square across the line a = 0
      const double h_b = det / std::max(pc.step_x_px.norm(), 1e-9);
      int x0, y0, x1, y1;
      grid.box(p, 0.6, x0, y0, x1, y1);
      double si = 0, sii = 0, sim = 0, sm = 0;
      int n = 0;
      if (x0 >= 0 && y0 >= 0 && x1 < grey.cols && y1 < grey.rows) {
        for (int y = y0; y <= y1; ++y) {
          const uint8_t* row = grey.ptr<uint8_t>(y);
          for (int x = x0; x <= x1; ++x) {
            const Vec2 ab = grid.to_squares * (Vec2(x, y) - p);
            if (std::abs(ab.x()) > 0.6 || std::abs(ab.y()) > 0.6) continue;
            if (std::abs(ab.x()) * h_a < 1.5 || std::abs(ab.y()) * h_b < 1.5) continue;
            const double m = (ab.x() > 0) == (ab.y() > 0) ? pol : -pol;
            const double v = row[x];
            si += v, sii += v * v, sim += v * m, sm += m;
            ++n;
          }
        }
      }
      // corr = cov(I, m) / (sd(I) sd(m)); m is ±1.
      const double mean_i = n ? si / n : 0, mean_m = n ? sm / n : 0;
      const double cov = n ? sim / n - mean_i * mean_m : 0;
      const double var_i = n ? sii / n - mean_i * mean_i : 0, var_m = 1 - mean_m * mean_m;
      const double corr = var_i > 0 && var_m > 0 ? cov / std::sqrt(var_i * var_m) : 0;
      if (n < 8 || !(corr >= o.min_correlation)) {
        ++st.low_contrast;
        continue;
      }
    }
    // Point symmetry over the refinement's window: pairs p ± d.
    double asym = 0;
    int n = 0;
    int x0, y0, x1, y1;
    grid.box(Vec2::Zero(), o.window_squares, x0, y0, x1, y1);
    for (int dy = 0; dy <= y1; ++dy)
      for (int dx = x0; dx <= x1; ++dx) {
        if (dy == 0 && dx <= 0) continue;  // each pair (d, -d) once
        const Vec2 ab = grid.to_squares * Vec2(dx, dy);
        if (std::abs(ab.x()) >= o.window_squares || std::abs(ab.y()) >= o.window_squares) continue;
        const auto a = bilinear(grey, p.x() + dx, p.y() + dy);
        const auto b = bilinear(grey, p.x() - dx, p.y() - dy);
        if (!a || !b) continue;
        asym += std::abs(*a - *b);
        ++n;
      }
    if (n == 0 || !(asym / (n * contrast) <= o.max_asymmetry)) {
      ++st.asymmetric;
      continue;
    }
    out.push_back({pc.corner_id, p});
    ++st.accepted;
  }
  std::sort(out.begin(), out.end(),
            [](const CornerObservation& a, const CornerObservation& b) { return a.corner_id < b.corner_id; });
  if (stats) *stats = st;
  return out;
}

}  // namespace egocap::capture
