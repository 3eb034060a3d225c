// AprilTag grids (BoardType::aprilgrid): their detector (tag candidates from
// AprilTag 3 or aruco, tags recovered from the layout, the sub-pixel corner
// refinements; capture/detect.h says what each does), fisheye calibration's
// detection, the printed wireframe, and their BoardTypeInfo
// (capture/board_type.h).

#include "capture/board_type.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>

#include <opencv2/aruco.hpp>
#include <opencv2/calib3d.hpp>
#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "capture/apriltag_family.h"
#include "capture/image_sampling.h"
#include "core/error.h"

namespace egocap::capture {
namespace {
// Named so that a unity build (EGOCAP_UNITY) can hold every board type in one file.
namespace aprilgrid_detector {

/// The image of board-plane point (x, y) under a 3×3 homography (CV_64F, as
/// cv::findHomography returns it).
Vec2 apply_homography(const cv::Mat& H, double x, double y) {
  const double w = H.at<double>(2, 0) * x + H.at<double>(2, 1) * y + H.at<double>(2, 2);
  return Vec2((H.at<double>(0, 0) * x + H.at<double>(0, 1) * y + H.at<double>(0, 2)) / w,
              (H.at<double>(1, 0) * x + H.at<double>(1, 1) * y + H.at<double>(1, 2)) / w);
}

/// One outer edge of a tag, from corner `origin` (u = 0) to the next corner
/// (u = 1): points origin + u·length·t + y(u)·n, y(u) = a + b·u + c·u²
/// (pixels along the outward normal n). The quadratic term follows the edge's
/// curvature under lens distortion.
struct EdgeCurve {
  Vec2 origin = Vec2::Zero(), t = Vec2::Zero(), n = Vec2::Zero();
  double length = 0;
  double a = 0, b = 0, c = 0;
  Vec2 at(double u) const { return origin + u * length * t + (a + u * (b + u * c)) * n; }
  Vec2 tangent(double u) const { return length * t + (b + 2 * c * u) * n; }
};

/// Fits one outer edge of a tag at full resolution. The black border (one bit
/// wide) lies inside, white outside: along the outward normal the grey value
/// rises. At samples u in [0.12, 0.88] (away from the corners, where the
/// neighbouring edge blurs in) the edge's position is the centroid of the
/// positive part of the intensity derivative along the normal, searched
/// from `r_in` px inside to `r_out` px outside of the predicted curve
/// (`sagitta_prev`·(u² − u): the previous pass's curvature). Falling
/// derivatives (the data bits inside, a neighbour tag outside) are ignored.
/// A quadratic (a line when the edge is short) is fitted by iteratively
/// reweighted least squares (Huber, 0.25 px). nullopt when too few samples
/// find an edge.
std::optional<EdgeCurve> fit_edge(const cv::Mat& grey, const Vec2& p0, const Vec2& p1, const Vec2& tag_centre,
                                  double sagitta_prev, double r_in, double r_out) {
  EdgeCurve e;
  e.origin = p0;
  e.length = (p1 - p0).norm();
  if (e.length < 6) return std::nullopt;
  e.t = (p1 - p0) / e.length;
  e.n = Vec2(e.t.y(), -e.t.x());
  if (e.n.dot(0.5 * (p0 + p1) - tag_centre) < 0) e.n = -e.n;  // outward
  const int num = std::max(5, static_cast<int>(std::lround(0.76 * e.length)));
  constexpr double h = 0.25;  // profile step, px
  const int steps_in = static_cast<int>(std::ceil(r_in / h)), steps_out = static_cast<int>(std::ceil(r_out / h));
  std::vector<double> us, ys, prof(static_cast<size_t>(steps_in + steps_out + 1)), grad(prof.size());
  for (int i = 0; i < num; ++i) {
    const double u = 0.12 + 0.76 * i / (num - 1);
    const double y0 = sagitta_prev * (u * u - u);
    const Vec2 q = p0 + u * e.length * e.t + y0 * e.n;
    bool inside = true;
    for (int k = -steps_in; k <= steps_out && inside; ++k) {
      const Vec2 x = q + (k * h) * e.n;
      const auto v = bilinear(grey, x.x(), x.y());
      if (!v) inside = false;
      else prof[static_cast<size_t>(k + steps_in)] = *v;
    }
    if (!inside) continue;
    // Central differences, positive part only; the centroid around the peak.
    size_t peak = 0;
    double gmax = 0;
    for (size_t k = 1; k + 1 < prof.size(); ++k) {
      grad[k] = std::max(0.0, (prof[k + 1] - prof[k - 1]) / (2 * h));
      if (grad[k] > gmax) gmax = grad[k], peak = k;
    }
    if (gmax < 4.0) continue;  // < 4 grey levels per px: no edge here
    size_t lo = peak, hi = peak;
    while (lo > 1 && grad[lo - 1] > 0.1 * gmax) --lo;
    while (hi + 2 < prof.size() && grad[hi + 1] > 0.1 * gmax) ++hi;
    if (lo == 1 || hi + 2 == prof.size()) continue;  // the edge runs out of the window
    double sw = 0, swr = 0;
    for (size_t k = lo; k <= hi; ++k) sw += grad[k], swr += grad[k] * ((static_cast<double>(k) - steps_in) * h);
    us.push_back(u);
    ys.push_back(y0 + swr / sw);
  }
  const int m = static_cast<int>(us.size());
  if (m < 4) return std::nullopt;
  const bool quadratic = m >= 8 && e.length >= 16;
  std::vector<double> w(static_cast<size_t>(m), 1.0);
  Eigen::Vector3d coef = Eigen::Vector3d::Zero();
  for (int it = 0; it < 4; ++it) {
    Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
    Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
    for (int i = 0; i < m; ++i) {
      const Eigen::Vector3d phi(1.0, us[i], quadratic ? us[i] * us[i] : 0.0);
      A += w[i] * phi * phi.transpose();
      rhs += w[i] * ys[i] * phi;
    }
    if (!quadratic) A(2, 2) = 1.0;
    coef = A.ldlt().solve(rhs);
    if (!coef.allFinite()) return std::nullopt;
    for (int i = 0; i < m; ++i) {
      const double r = std::abs(ys[i] - (coef(0) + us[i] * (coef(1) + us[i] * coef(2))));
      w[i] = r <= 0.25 ? 1.0 : 0.25 / r;
    }
  }
  e.a = coef(0), e.b = coef(1), e.c = coef(2);
  return e;
}

/// Refines a tag's four outer corners (OpenCV pixels, in the detector's
/// order around the quad; `black_bits` across its black square) from its edges: each corner is the intersection
/// of the two edge curves that meet there (Newton from the curves' ends).
/// Two passes: the second samples along the first pass's curves with a
/// tighter window. A corner is kept as it was when an edge cannot be fitted
/// or the intersection moves it by more than `max_shift_px`.
void refine_tag_corners(const cv::Mat& grey, std::array<Vec2, 4>& p, double max_shift_px, int black_bits) {
  const std::array<Vec2, 4> original = p;
  std::array<double, 4> sag{0, 0, 0, 0};
  for (int pass = 0; pass < 2; ++pass) {
    const Vec2 centre = 0.25 * (p[0] + p[1] + p[2] + p[3]);
    std::array<std::optional<EdgeCurve>, 4> edges;
    for (int j = 0; j < 4; ++j) {
      const Vec2 &a = p[static_cast<size_t>(j)], &b = p[static_cast<size_t>((j + 1) % 4)];
      const double bit_px = (b - a).norm() / black_bits;  // bits across the black square
      const double scale = pass == 0 ? 1.0 : 0.75;
      const double r_in = std::clamp(scale * 1.2 * bit_px, 1.25, 5.0);
      const double r_out = std::clamp(scale * 1.5 * bit_px, 1.25, 6.0);
      edges[static_cast<size_t>(j)] = fit_edge(grey, a, b, centre, sag[static_cast<size_t>(j)], r_in, r_out);
    }
    std::array<Vec2, 4> q = p;
    for (int k = 0; k < 4; ++k) {
      const auto& e_in = edges[static_cast<size_t>((k + 3) % 4)];  // ends at corner k (u = 1)
      const auto& e_out = edges[static_cast<size_t>(k)];           // starts at corner k (u = 0)
      if (!e_in || !e_out) continue;
      double u1 = 1.0, u2 = 0.0;
      bool ok = true;
      for (int it = 0; it < 8; ++it) {
        const Vec2 f = e_in->at(u1) - e_out->at(u2);
        Eigen::Matrix2d J;
        J.col(0) = e_in->tangent(u1);
        J.col(1) = -e_out->tangent(u2);
        const double det = J.determinant();
        if (std::abs(det) < 1e-6 * e_in->length * e_out->length) { ok = false; break; }  // parallel edges
        const Eigen::Vector2d d = J.inverse() * f;
        u1 -= d(0), u2 -= d(1);
        if (std::abs(u1 - 1.0) > 0.5 || std::abs(u2) > 0.5) { ok = false; break; }
        if (d.norm() < 1e-9) break;
      }
      if (!ok) continue;
      const Vec2 c = 0.5 * (e_in->at(u1) + e_out->at(u2));
      if ((c - original[static_cast<size_t>(k)]).norm() <= max_shift_px) q[static_cast<size_t>(k)] = c;
    }
    // Each edge's curvature relative to its new chord, for the next pass.
    for (int j = 0; j < 4; ++j)
      if (edges[static_cast<size_t>(j)]) sag[static_cast<size_t>(j)] = edges[static_cast<size_t>(j)]->c;
    p = q;
  }
}

/// A tag's printed pattern: cell (i, j) of the family's total_width² image
/// (column i ↔ +x, row j ↔ +y, as apriltag_to_image draws it) is black when
/// black[j·width + i]. Cell i spans bit coordinates [i - border_start,
/// i - border_start + 1]; the black square is [0, width_at_border]².
struct TagPattern {
  int width = 0, border_start = 0, width_at_border = 0;
  std::vector<uint8_t> black;
};

/// Edges per axis a tag pattern may have (cells + 1): tag36h11 with a 2-bit border has 13.
constexpr int kMaxPatternEdges = 24;

/// Standard normal CDF Φ and density φ on |t| < 6, by cubic Hermite
/// interpolation of a table with a step of 1/64 (Φ' = φ, φ' = −tφ): within
/// 2e-10 of erfc and exp, whose calls were 60 % of the model fit's time (it
/// evaluates both at every pixel's near cell edges, every iteration).
class NormalTable {
 public:
  static constexpr double kRange = 6, kPerUnit = 64, kStep = 1 / kPerUnit;
  static constexpr int kNodes = static_cast<int>(2 * kRange * kPerUnit) + 1;

  NormalTable() {
    for (int i = 0; i < kNodes; ++i) {
      const double t = -kRange + i * kStep;
      cdf_[static_cast<size_t>(i)] = 0.5 * std::erfc(-t * M_SQRT1_2);
      pdf_[static_cast<size_t>(i)] = 0.3989422804014327 * std::exp(-0.5 * t * t);
    }
  }
  /// Φ(t) and φ(t) for |t| < kRange.
  void eval(double t, double& cdf, double& pdf) const {
    const double x = (t + kRange) * kPerUnit;
    const int i = std::min(static_cast<int>(x), kNodes - 2);
    const double s = x - i, r = 1 - s;
    const double h00 = (1 + 2 * s) * r * r, h10 = kStep * s * r * r, h01 = s * s * (3 - 2 * s), h11 = -kStep * s * s * r;
    const size_t a = static_cast<size_t>(i), b = a + 1;
    const double t0 = -kRange + i * kStep, t1 = t0 + kStep;
    cdf = h00 * cdf_[a] + h10 * pdf_[a] + h01 * cdf_[b] + h11 * pdf_[b];
    pdf = h00 * pdf_[a] - h10 * t0 * pdf_[a] + h01 * pdf_[b] - h11 * t1 * pdf_[b];
  }

 private:
  std::array<double, kNodes> cdf_{}, pdf_{};
};
const NormalTable& normal_table() {
  static const NormalTable table;
  return table;
}

/// Model-based sub-pixel refinement of one tag (the way high-precision
/// fiducial pipelines locate small tags): the image patch around the tag is
/// fitted with its known printed pattern seen through a homography, blurred by
/// an isotropic Gaussian (σ in bit units: locally affine, the tags are small)
/// with a gain and an offset:
///   I(x) ≈ offset + gain · A_σ(G(x)),  A_σ = 1 − Σ_black cells (Φ-box in u) · (Φ-box in v),
/// G = image → bit coordinates (8 parameters), by Levenberg–Marquardt with
/// analytic derivatives and Huber weights, over the pixels whose bit
/// coordinates lie in the black square plus `quiet_bits` of its white quiet
/// zone. Every pixel of every bit edge votes, so the estimate is unbiased where
/// edge detectors are not (few pixels per bit, blur wider than a bit's
/// interior). The corners are G⁻¹ of the black square's corners. Returns false
/// (p unchanged) when the patch leaves the image, the fit does not converge,
/// the residual is large (occlusion: an arm over the tag) or a corner moves by
/// more than max_shift_px.
bool fit_tag_model(const cv::Mat& grey, const TagPattern& pat, std::array<Vec2, 4>& p, double quiet_bits,
                   double max_shift_px) {
  const double wb = pat.width_at_border;
  // Initial homography bit coordinates → image from the four corners
  // (board.h order: k = 0 (0, wb), 1 (wb, wb), 2 (wb, 0), 3 (0, 0)).
  const Vec2 centre = 0.25 * (p[0] + p[1] + p[2] + p[3]);
  double perim = 0;
  for (int k = 0; k < 4; ++k) perim += (p[static_cast<size_t>((k + 1) % 4)] - p[static_cast<size_t>(k)]).norm();
  const double sc = perim / (4 * wb);  // px per bit
  if (!(sc > 1.0)) return false;
  const std::array<Vec2, 4> bits = {Vec2(0, wb), Vec2(wb, wb), Vec2(wb, 0), Vec2(0, 0)};
  std::vector<cv::Point2f> src, dst;
  for (int k = 0; k < 4; ++k) {
    src.emplace_back(static_cast<float>(bits[static_cast<size_t>(k)].x()), static_cast<float>(bits[static_cast<size_t>(k)].y()));
    const Vec2 q = (p[static_cast<size_t>(k)] - centre) / sc;  // normalised image coordinates
    dst.emplace_back(static_cast<float>(q.x()), static_cast<float>(q.y()));
  }
  const cv::Mat h_cv = cv::getPerspectiveTransform(dst, src);  // normalised image → bits
  Eigen::Matrix3d G;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) G(r, c) = h_cv.at<double>(r, c);
  if (!G.allFinite() || std::abs(G(2, 2)) < 1e-12) return false;
  G /= G(2, 2);
  // Pixels of the patch (fixed set, from the initial homography).
  const Eigen::Matrix3d Ginv0 = G.inverse();
  double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
  for (const Vec2& b : {Vec2(-quiet_bits, -quiet_bits), Vec2(wb + quiet_bits, -quiet_bits),
                        Vec2(wb + quiet_bits, wb + quiet_bits), Vec2(-quiet_bits, wb + quiet_bits)}) {
    const Eigen::Vector3d q = Ginv0 * Eigen::Vector3d(b.x(), b.y(), 1.0);
    if (!(q.z() > 0)) return false;
    const Vec2 x = centre + sc * Vec2(q.x() / q.z(), q.y() / q.z());
    x0 = std::min(x0, x.x()), y0 = std::min(y0, x.y()), x1 = std::max(x1, x.x()), y1 = std::max(y1, x.y());
  }
  if (!(x0 >= 0 && y0 >= 0 && x1 <= grey.cols - 1 && y1 <= grey.rows - 1)) return false;  // NaN-safe
  if ((x1 - x0) * (y1 - y0) > 250000) return false;  // implausibly large
  struct Px {
    double qx, qy, value;
  };
  std::vector<Px> px;
  double lo_v = 255, hi_v = 0;
  for (int y = static_cast<int>(std::ceil(y0)); y <= static_cast<int>(y1); ++y)
    for (int x = static_cast<int>(std::ceil(x0)); x <= static_cast<int>(x1); ++x) {
      const double qx = (x - centre.x()) / sc, qy = (y - centre.y()) / sc;
      const double w = G(2, 0) * qx + G(2, 1) * qy + 1.0;
      const double u = (G(0, 0) * qx + G(0, 1) * qy + G(0, 2)) / w, v = (G(1, 0) * qx + G(1, 1) * qy + G(1, 2)) / w;
      if (u < -quiet_bits || v < -quiet_bits || u > wb + quiet_bits || v > wb + quiet_bits) continue;
      const double val = grey.ptr<uint8_t>(y)[x];
      px.push_back({qx, qy, val});
      lo_v = std::min(lo_v, val), hi_v = std::max(hi_v, val);
    }
  if (px.size() < 100 || hi_v - lo_v < 20) return false;
  // Parameters: g (8: G row-major without G22), gain, offset, sigma (bits).
  using Vec11 = Eigen::Matrix<double, 11, 1>;
  using Mat11 = Eigen::Matrix<double, 11, 11>;
  Vec11 th;
  th << G(0, 0), G(0, 1), G(0, 2), G(1, 0), G(1, 1), G(1, 2), G(2, 0), G(2, 1), hi_v - lo_v, lo_v, 0.6 / sc;
  const int W = pat.width;
  const double bs = pat.border_start;
  if (W + 1 > kMaxPatternEdges) return false;
  // One axis of the blurred pattern at bit coordinate x (σ = s bits): the
  // cells a whose box Φ((x − e_a)/σ) − Φ((x − e_{a+1})/σ) or one of its two
  // derivatives is not exactly 0 (edges e_k = k − border_start), with those
  // three values. Edges more than 6σ away give Φ = 0 or 1 and φ = 0 (below):
  // only the edges within 6σ plus a margin of two are evaluated, and the cells
  // with both edges on one side are left out (their terms are exact zeros).
  // A pixel lies near one or two edges per axis, so the pattern sum runs over
  // ~2×2 cells instead of W².
  struct AxisCells {
    int n = 0;
    std::array<int, kMaxPatternEdges> cell;
    std::array<double, kMaxPatternEdges> box, d_x, d_s;
  };
  const NormalTable& normal = normal_table();
  const auto axis_cells = [W, bs, &normal](double x, double s, AxisCells& c) {
    int k0 = 0, k1 = W;
    if (std::isfinite(x)) {
      const double reach = NormalTable::kRange * s;
      k0 = static_cast<int>(std::clamp(std::floor(x + bs - reach) - 2, 0.0, static_cast<double>(W)));
      k1 = static_cast<int>(std::clamp(std::ceil(x + bs + reach) + 2, 0.0, static_cast<double>(W)));
    }
    // the edges the cells [k0 − 1, k1] use; outside [k0, k1] an edge is ≥ 6σ + 2
    // bits away: below it (k < k0) Φ = 1, above it 0
    const int e0 = std::max(0, k0 - 1), e1 = std::min(W, k1 + 1);
    const double inv_s = 1 / s;
    std::array<double, kMaxPatternEdges + 1> f, p, t;
    for (int k = e0; k <= e1; ++k) {
      const size_t kk = static_cast<size_t>(k);
      t[kk] = (x - (k - bs)) * inv_s;
      // Beyond 6 sigma Φ is 0 or 1 to 1e-9: no Φ or φ for the far cell edges.
      if (k >= k0 && k <= k1 && std::abs(t[kk]) < NormalTable::kRange)
        normal.eval(t[kk], f[kk], p[kk]);
      else
        f[kk] = k < k0 || (k <= k1 && t[kk] > 0) ? 1.0 : 0.0, p[kk] = 0.0;
    }
    c.n = 0;
    for (int i = e0; i < e1; ++i) {
      const size_t a = static_cast<size_t>(i), b = a + 1;
      const double box = f[a] - f[b], d_x = (p[a] - p[b]) * inv_s, d_s = (-p[a] * t[a] + p[b] * t[b]) * inv_s;
      if (box == 0 && d_x == 0 && d_s == 0) continue;
      const size_t m = static_cast<size_t>(c.n++);
      c.cell[m] = i, c.box[m] = box, c.d_x[m] = d_x, c.d_s[m] = d_s;
    }
  };
  AxisCells cu, cv;
  constexpr int kBlockRows = 64;
  Eigen::Matrix<double, kBlockRows, 11> rows;
  const auto evaluate = [&](const Vec11& t, double huber, Mat11* JtJ, Vec11* Jtr, double* rms) {
    double cost = 0, sum_r2 = 0;
    if (JtJ) JtJ->setZero(), Jtr->setZero();
    int n_rows = 0;
    const double s = t(10);
    for (const Px& q : px) {
      const double w = t(6) * q.qx + t(7) * q.qy + 1.0;
      const double u = (t(0) * q.qx + t(1) * q.qy + t(2)) / w, v = (t(3) * q.qx + t(4) * q.qy + t(5)) / w;
      axis_cells(u, s, cu);
      axis_cells(v, s, cv);
      double A = 1, Au = 0, Av = 0, As = 0;
      for (int ci = 0; ci < cu.n; ++ci) {
        const size_t a = static_cast<size_t>(ci);
        const int i = cu.cell[a];
        double by = 0, byd = 0, bys = 0;
        for (int cj = 0; cj < cv.n; ++cj) {
          const size_t b = static_cast<size_t>(cj);
          if (pat.black[static_cast<size_t>(cv.cell[b] * W + i)]) by += cv.box[b], byd += cv.d_x[b], bys += cv.d_s[b];
        }
        A -= cu.box[a] * by, Au -= cu.d_x[a] * by, Av -= cu.box[a] * byd, As -= cu.d_s[a] * by + cu.box[a] * bys;
      }
      const double r = q.value - (t(9) + t(8) * A);
      sum_r2 += r * r;
      const double ar = std::abs(r);
      const double wt = ar <= huber ? 1.0 : huber / ar;
      cost += ar <= huber ? 0.5 * r * r : huber * (ar - 0.5 * huber);
      if (!JtJ) continue;
      // d(model)/dθ (the residual's derivative is its negative).
      Vec11 J;
      const double gu = t(8) * Au / w, gv = t(8) * Av / w;
      J << gu * q.qx, gu * q.qy, gu, gv * q.qx, gv * q.qy, gv, -(gu * u + gv * v) * q.qx, -(gu * u + gv * v) * q.qy, A,
          1.0, t(8) * As;
      // JᵀWJ in blocks of rows (one symmetric rank-k update per block: ~3×
      // faster than a rank-1 update per pixel)
      rows.row(n_rows++) = std::sqrt(wt) * J.transpose();
      if (n_rows == kBlockRows) JtJ->selfadjointView<Eigen::Lower>().rankUpdate(rows.transpose()), n_rows = 0;
      *Jtr += wt * r * J;
    }
    if (JtJ) {
      if (n_rows > 0) JtJ->selfadjointView<Eigen::Lower>().rankUpdate(rows.topRows(n_rows).transpose());
      *JtJ = JtJ->selfadjointView<Eigen::Lower>();
    }
    if (rms) *rms = std::sqrt(sum_r2 / static_cast<double>(px.size()));
    return cost;
  };
  double huber = 0.08 * (hi_v - lo_v);
  Mat11 JtJ;
  Vec11 Jtr;
  double rms = 0;  // of the accepted parameters
  double cost = evaluate(th, huber, &JtJ, &Jtr, &rms);
  double lambda = 1e-3;
  bool converged = false;
  for (int it = 0; it < 15; ++it) {
    Mat11 M = JtJ;
    for (int k = 0; k < 11; ++k) M(k, k) += lambda * std::max(JtJ(k, k), 1e-12);
    const Vec11 step = M.ldlt().solve(Jtr);
    if (!step.allFinite()) return false;
    Vec11 cand = th + step;
    cand(10) = std::clamp(cand(10), 0.02, 2.0);
    Mat11 JtJ2;
    Vec11 Jtr2;
    double rms2 = 0;
    const double c2 = evaluate(cand, huber, &JtJ2, &Jtr2, &rms2);
    if (c2 < cost) {
      const double rel = (cost - c2) / std::max(cost, 1e-12);
      th = cand, cost = c2, JtJ = JtJ2, Jtr = Jtr2, rms = rms2;
      lambda = std::max(lambda * 0.3, 1e-7);
      // The step moves the patch (normalised coordinates within ~±6 bits) by
      // at most ~6·|Δg| bits: stop below 0.002 px.
      const double shift_px = sc * 6.0 * step.head<8>().cwiseAbs().maxCoeff();
      if (rel < 1e-7 || shift_px < 2e-3) { converged = true; break; }
    } else {
      lambda *= 10;
      if (lambda > 1e6) { converged = true; break; }  // no further decrease: at the minimum
    }
  }
  if (!converged) return false;
  // A tag partly hidden or a wrong model leaves a large residual; the
  // renderer's 2-level noise + model error on a clean tag is ~3-5 % of the contrast.
  if (!(th(8) > 10) || rms > 0.12 * th(8)) return false;
  Eigen::Matrix3d Gf;
  Gf << th(0), th(1), th(2), th(3), th(4), th(5), th(6), th(7), 1.0;
  const Eigen::Matrix3d Gi = Gf.inverse();
  std::array<Vec2, 4> out;
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector3d q = Gi * Eigen::Vector3d(bits[static_cast<size_t>(k)].x(), bits[static_cast<size_t>(k)].y(), 1.0);
    if (!(q.z() > 0)) return false;
    out[static_cast<size_t>(k)] = centre + sc * Vec2(q.x() / q.z(), q.y() / q.z());
    if (!out[static_cast<size_t>(k)].allFinite() || (out[static_cast<size_t>(k)] - p[static_cast<size_t>(k)]).norm() > max_shift_px)
      return false;
  }
  p = out;
  return true;
}

struct AprilGridDetector final : BoardTypeDetector {
  Board board;
  DetectorOptions options;
  AprilTagFamily family;                    // outlives the detector (declared first)
  apriltag_detector_t* detector = nullptr;  // owned

  AprilGridDetector(Board b, DetectorOptions o)
      : board(std::move(b)), options(o), family(board.spec().family, "board") {
    const std::string& f = board.spec().family;
    if (board.spec().border_bits == 2) {
      // OpenCV's aruco decodes the AprilTag families with a 2-bit border (Kalibr's AprilGrid).
      const int dict = f == "tag36h11" ? cv::aruco::DICT_APRILTAG_36h11
                       : f == "tag25h9" ? cv::aruco::DICT_APRILTAG_25h9
                                        : cv::aruco::DICT_APRILTAG_16h5;
      aruco_dict = cv::aruco::getPredefinedDictionary(dict);
    }
    detector = apriltag_detector_create();
    apriltag_detector_add_family_bits(detector, family.get(), std::min(2, std::max(0, options.max_hamming)));
    detector->quad_decimate = options.quad_decimate;
    detector->nthreads = std::max(1, options.nthreads);
    detector->refine_edges = options.refine_edges;
    // The model fit's patch: the tag's black square plus the white around it
    // up to half the gap to the next tag or the board's edge (at most the
    // family's one-bit quiet zone).
    const double bit_m = board.spec().tag_size_m / board.tag_black_bits();
    const double margin_m = board.spec().margin_m < 0 ? board.spec().tag_size_m : board.spec().margin_m;
    quiet_bits = std::clamp(std::min(0.5 * board.spec().tag_spacing_m, margin_m) / bit_m, 0.3, 1.0);
  }
  ~AprilGridDetector() override {
    if (detector) apriltag_detector_destroy(detector);  // does not free the family
  }
  AprilGridDetector(const AprilGridDetector&) = delete;
  AprilGridDetector& operator=(const AprilGridDetector&) = delete;

  BoardDetection detect(const cv::Mat& grey, bool search_region) override {
    detector->quad_decimate = search_region ? options.roi_quad_decimate : options.quad_decimate;
    return detect_tags(grey);
  }

  cv::Ptr<cv::aruco::Dictionary> aruco_dict;  // set for border_bits 2
  std::map<int, TagPattern> patterns;  // per tag id, made on first use
  double quiet_bits = 1.0;             // white around each tag's black square the model fit may use, bits

  const TagPattern& pattern(int id) {
    auto it = patterns.find(id);
    if (it != patterns.end()) return it->second;
    // As apriltag_to_image draws it (not reversed-border families): white
    // outside the black square, the data bits set in the code white inside it.
    // A border_bits 2 tag adds one black ring inside the white one.
    const int extra = board.spec().border_bits - 1;
    TagPattern t;
    t.width = family->total_width + 2 * extra;
    t.width_at_border = family->width_at_border + 2 * extra;
    t.border_start = (family->total_width - family->width_at_border) / 2;
    t.black.assign(static_cast<size_t>(t.width * t.width), 0);
    for (int j = t.border_start; j < t.border_start + t.width_at_border; ++j)
      for (int i = t.border_start; i < t.border_start + t.width_at_border; ++i) t.black[static_cast<size_t>(j * t.width + i)] = 1;
    const uint64_t code = family->codes[id];
    for (uint32_t b = 0; b < family->nbits; ++b)
      if (code & (uint64_t{1} << (family->nbits - b - 1)))
        t.black[static_cast<size_t>((static_cast<int>(family->bit_y[b]) + t.border_start + extra) * t.width +
                                    static_cast<int>(family->bit_x[b]) + t.border_start + extra)] = 0;
    return patterns.emplace(id, std::move(t)).first->second;
  }

  /// Raw tag candidates (id, corners in board.h order, OpenCV pixels) from AprilTag 3.
  void apriltag_candidates(const cv::Mat& grey, std::vector<std::pair<int, std::array<Vec2, 4>>>& raw) {
    image_u8_t im{grey.cols, grey.rows, static_cast<int32_t>(grey.step[0]), const_cast<uint8_t*>(grey.ptr<uint8_t>())};
    zarray_t* dets = apriltag_detector_detect(detector, &im);  // we own dets and its detections
    for (int i = 0; i < zarray_size(dets); ++i) {
      apriltag_detection_t* d = nullptr;
      zarray_get(dets, i, &d);
      if (d->hamming > options.max_hamming || d->decision_margin < options.min_decision_margin) continue;
      std::array<Vec2, 4> p;
      for (int k = 0; k < 4; ++k) p[k] = Vec2(d->p[k][0] - 0.5, d->p[k][1] - 0.5);  // AprilTag's +0.5 convention
      raw.emplace_back(d->id, p);
    }
    apriltag_detections_destroy(dets);
  }

  /// Raw tag candidates from OpenCV's aruco (2-bit borders), several passes
  /// merged by id (the first pass that decodes a tag gives its corners):
  /// adaptive-threshold constants 7 and 12 on the image and on a 2×2 grey
  /// dilation of it (white grows by half a pixel, which cuts the diagonal
  /// contacts between the tags and Kalibr's corner squares that merge their
  /// contours; aruco's own corner refinement stays off). Measured on the 14 photos of tests/capture/data/aprilgrid:
  /// 502 tags against 456 for one default pass (tests/capture/aprilgrid_photos_test.cpp).
  /// aruco's corners run clockwise (on screen) from its first corner, and its
  /// AprilTag dictionaries put that first corner at the top-right of the tag
  /// as apriltag_to_image draws it (measured: tests/capture/kalibr_board_test.cpp,
  /// rendered grids against their true corners). board.h's order is
  /// bottom-left, bottom-right, top-right, top-left: p[k] = aruco[(5 − k) mod 4].
  void aruco_candidates(const cv::Mat& grey, std::vector<std::pair<int, std::array<Vec2, 4>>>& raw) {
    cv::Mat dilated;
    cv::dilate(grey, dilated, cv::Mat::ones(2, 2, CV_8U));
    std::map<int, size_t> first;
    for (int pass = 0; pass < 4; ++pass) {
      const cv::Ptr<cv::aruco::DetectorParameters> prm = cv::aruco::DetectorParameters::create();
      prm->markerBorderBits = 2;
      prm->perspectiveRemovePixelPerCell = 8;  // 4 (default) misses small tags of the photos
      prm->adaptiveThreshConstant = pass < 2 ? 7 : 12;
      prm->maxErroneousBitsInBorderRate = 0.35;
      prm->errorCorrectionRate = options.max_hamming <= 0 ? 0.0 : 0.6;
      std::vector<std::vector<cv::Point2f>> corners;
      std::vector<int> ids;
      cv::aruco::detectMarkers(pass % 2 == 0 ? grey : dilated, aruco_dict, corners, ids, prm);
      for (size_t i = 0; i < ids.size(); ++i) {
        if (first.count(ids[i])) continue;
        std::array<Vec2, 4> p;
        for (int k = 0; k < 4; ++k) p[k] = Vec2(corners[i][(5 - k) % 4].x, corners[i][(5 - k) % 4].y);
        // A dilated pass's corners are up to 1 px inside the black square: the
        // refinement below starts from them and re-measures each corner.
        first[ids[i]] = raw.size();
        raw.emplace_back(ids[i], p);
      }
    }
  }

  /// The board's region, upsampled 2x, searched again by aruco_candidates:
  /// at a fisheye rim the tags are small and squeezed (bits of 2-3 px) and
  /// the adaptive threshold merges them with the corner squares; at twice the
  /// resolution their quads separate (measured on tests/capture/data/aprilgrid's
  /// TUM VI frames: 2-6 more tags). The region is the bounding box of the
  /// corners found so far, grown by one tag pitch (the largest tag's diagonal)
  /// on each side. Candidates in full-image pixels (OpenCV convention: x =
  /// (x_2x + 0.5) / 2 − 0.5 + x0). Only ids not in `seen` are returned.
  void upsampled_candidates(const cv::Mat& grey, const std::vector<std::pair<int, std::array<Vec2, 4>>>& tags,
                            const std::map<int, int>& seen, std::vector<std::pair<int, std::array<Vec2, 4>>>& raw) {
    if (tags.empty()) return;
    Vec2 lo(1e18, 1e18), hi(-1e18, -1e18);
    double grow = 0;
    for (const auto& [id, p] : tags) {
      for (const Vec2& q : p) lo = lo.cwiseMin(q), hi = hi.cwiseMax(q);
      grow = std::max({grow, (p[0] - p[2]).norm(), (p[1] - p[3]).norm()});
    }
    const int x0 = std::max(0, static_cast<int>(std::floor(lo.x() - grow)));
    const int y0 = std::max(0, static_cast<int>(std::floor(lo.y() - grow)));
    const int x1 = std::min(grey.cols, static_cast<int>(std::ceil(hi.x() + grow)) + 1);
    const int y1 = std::min(grey.rows, static_cast<int>(std::ceil(hi.y() + grow)) + 1);
    if (x1 - x0 < 16 || y1 - y0 < 16) return;
    cv::Mat up;
    cv::resize(grey(cv::Rect(x0, y0, x1 - x0, y1 - y0)), up, cv::Size(), 2.0, 2.0, cv::INTER_LINEAR);
    std::vector<std::pair<int, std::array<Vec2, 4>>> found;
    aruco_candidates(up, found);
    for (auto& [id, p] : found) {
      if (seen.count(id)) continue;
      for (Vec2& q : p) q = Vec2((q.x() + 0.5) / 2.0 - 0.5 + x0, (q.y() + 0.5) / 2.0 - 0.5 + y0);
      raw.emplace_back(id, p);
    }
  }

  /// Saddle refinement of the corners of a tag on a corner-squares board:
  /// each corner is where the tag's black border meets a corner square
  /// diagonally. cv::cornerSubPix with a square window of half-size
  /// 1.2 × the tag's smallest bit height (the parallelogram a bit makes
  /// between the two edges at a corner, its smaller height), 2..10 px: inside
  /// the 2-bit border and the 3-bit square and clear of the data bits however
  /// slanted the tag is (a window sized from the mean bit, as first written,
  /// reached the data bits of synth's slanted studio views: 0.9-2.5 px RMS).
  /// A corner passes when it moved at most min(max_edge_refine_shift_px, w)
  /// and its window is point-symmetric (saddle_symmetric).
  /// When that fails (the start is more than the small window can pull in:
  /// aruco's corners and the layout's predictions at a fisheye rim, measured
  /// 2-4 px off on tests/capture/data/aprilgrid's TUM VI frames, where the
  /// window is 2 px), saddles are searched (saddle_candidates) within
  /// `search_bits` bit heights of the start (at most 6 px; 1.5 for aruco's
  /// tags, 2 for the layout's predictions, whose bits are read afterwards) —
  /// the nearest other saddles are the neighbouring tag's corner across the
  /// corner square (3 bits) and data-bit corners (2 bits along both edges) —
  /// refined from there with the same window, and kept when they stay within
  /// the search radius (+1 px), show this tag's polarity (corner_polarity)
  /// and are point-symmetric to kMaxSearchedSaddleAsymmetry. Corners that
  /// pass the first attempt are not touched by the search. Returns which
  /// corners were refined and passed; the others are not reported (a tag
  /// keeps the corners that pass).
  std::array<bool, 4> refine_saddle_corners(const cv::Mat& grey, std::array<Vec2, 4>& p, double search_bits = 1.5) const {
    const double B = board.tag_black_bits();
    double h_min = 1e9;
    for (size_t k = 0; k < 4; ++k) {
      const Vec2 e1 = (p[(k + 1) % 4] - p[k]) / B, e2 = (p[(k + 3) % 4] - p[k]) / B;  // px per bit
      const double det = std::abs(e1.x() * e2.y() - e1.y() * e2.x());
      h_min = std::min(h_min, det / std::max({e1.norm(), e2.norm(), 1e-9}));
    }
    const int w = std::clamp(static_cast<int>(std::floor(1.2 * h_min)), 2, 10);
    const double search_px = std::min(search_bits * h_min, 6.0);
    std::array<bool, 4> ok{false, false, false, false};
    for (size_t k = 0; k < 4; ++k) {
      const Vec2& q0 = p[k];
      if (!(q0.x() >= 2 * w + 2 && q0.y() >= 2 * w + 2 && q0.x() <= grey.cols - 2 * w - 3 &&
            q0.y() <= grey.rows - 2 * w - 3))
        continue;  // window (and the symmetry check's) off the image
      std::optional<Vec2> q = subpix_saddle(grey, q0, w, std::min<double>(options.max_edge_refine_shift_px, w));
      if (!q) {
        // This tag's bit vectors at corner k: along its two edges from the corner.
        const Vec2 e1 = (p[(k + 1) % 4] - p[k]) / B, e2 = (p[(k + 3) % 4] - p[k]) / B;
        for (const Vec2& start : saddle_candidates(grey, q0, search_px, h_min)) {
          q = subpix_saddle(grey, start, w, w, kMaxSearchedSaddleAsymmetry);
          if (q && (*q - q0).norm() <= search_px + 1.0 && corner_polarity(grey, *q, e1, e2)) break;
          q.reset();
        }
      }
      if (!q) continue;
      p[k] = *q;
      ok[k] = true;
    }
    return ok;
  }

  /// cv::cornerSubPix from `start` (window half-size w); the result when it
  /// moved at most `max_shift_px` and is point-symmetric, nullopt otherwise.
  static std::optional<Vec2> subpix_saddle(const cv::Mat& grey, const Vec2& start, int w, double max_shift_px,
                                           double max_asymmetry = kMaxSaddleAsymmetry) {
    std::vector<cv::Point2f> pt{cv::Point2f(static_cast<float>(start.x()), static_cast<float>(start.y()))};
    cv::cornerSubPix(grey, pt, cv::Size(w, w), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 40, 0.001));
    const Vec2 q(pt[0].x, pt[0].y);
    if (!((q - start).norm() <= max_shift_px) || !saddle_symmetric(grey, q, w, max_asymmetry)) return std::nullopt;
    return q;
  }

  /// A saddle looks the same after a half turn about it: mean |I(q+d) − I(q−d)|
  /// over the (2w+1)² window, against the window's spread, at most
  /// kMaxSaddleAsymmetry (and a spread above 5 grey levels). A corner that
  /// slid to another feature or sits on a smeared one fails (measured on
  /// synth's studio views: the corners 1-3 px off).
  static bool saddle_symmetric(const cv::Mat& grey, const Vec2& q, int w, double max_asymmetry) {
    double asym = 0, sum = 0, sum2 = 0;
    int n = 0;
    for (int dy = -w; dy <= w; ++dy)
      for (int dx = -w; dx <= w; ++dx) {
        const auto a = bilinear(grey, q.x() + dx, q.y() + dy), b = bilinear(grey, q.x() - dx, q.y() - dy);
        if (!a || !b) continue;
        asym += std::abs(*a - *b), sum += *a, sum2 += *a * *a, ++n;
      }
    if (n < 9) return false;
    const double sd = std::sqrt(std::max(0.0, sum2 / n - (sum / n) * (sum / n)));
    return sd > 5.0 && asym / n <= max_asymmetry * sd;
  }

  /// Saddle-like pixels within `radius_px` of `centre`, the most saddle-like
  /// first (at most 3): local minima (inside the disc) of the Hessian determinant Ixx·Iyy − Ixy²
  /// of the image smoothed by a Gaussian of σ = 0.35 bit heights (≥ 0.7 px),
  /// where it is negative — at an X-junction the cross derivative dominates;
  /// along an edge the determinant is near 0. Empty when the patch leaves the image.
  static std::vector<Vec2> saddle_candidates(const cv::Mat& grey, const Vec2& centre, double radius_px, double bit_px) {
    const double sigma = std::max(0.7, 0.35 * bit_px);
    const int half = static_cast<int>(std::ceil(radius_px + 3 * sigma)) + 2;
    const int cx = static_cast<int>(std::lround(centre.x())), cy = static_cast<int>(std::lround(centre.y()));
    const cv::Rect roi(cx - half, cy - half, 2 * half + 1, 2 * half + 1);
    if ((roi & cv::Rect(0, 0, grey.cols, grey.rows)) != roi) return {};
    cv::Mat f, ixx, iyy, ixy;
    grey(roi).convertTo(f, CV_32F);
    cv::GaussianBlur(f, f, cv::Size(0, 0), sigma);
    cv::Sobel(f, ixx, CV_32F, 2, 0, 3);
    cv::Sobel(f, iyy, CV_32F, 0, 2, 3);
    cv::Sobel(f, ixy, CV_32F, 1, 1, 3);
    const cv::Mat det = ixx.mul(iyy) - ixy.mul(ixy);
    std::vector<std::pair<float, Vec2>> minima;
    for (int y = 1; y + 1 < roi.height; ++y)
      for (int x = 1; x + 1 < roi.width; ++x) {
        const float v = det.at<float>(y, x);
        if (!(v < 0) || (Vec2(roi.x + x, roi.y + y) - centre).norm() > radius_px) continue;
        bool minimum = true;  // among the neighbours inside the disc (its rim's lowest pixel counts)
        for (int dy = -1; dy <= 1 && minimum; ++dy)
          for (int dx = -1; dx <= 1; ++dx)
            if ((dx || dy) && det.at<float>(y + dy, x + dx) < v &&
                (Vec2(roi.x + x + dx, roi.y + y + dy) - centre).norm() <= radius_px) {
              minimum = false;
              break;
            }
        if (minimum) minima.emplace_back(v, Vec2(roi.x + x, roi.y + y));
      }
    std::sort(minima.begin(), minima.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    std::vector<Vec2> out;
    for (size_t i = 0; i < minima.size() && i < 3; ++i) out.push_back(minima[i].second);
    return out;
  }

  /// Whether the saddle at q is this tag's corner and not the neighbouring
  /// one across the corner square (3 bits away, where the X is mirrored):
  /// 0.8 bit from q along the diagonal into the tag (e1 + e2: the two edge
  /// directions, px per bit) and out of it (the corner square) are dark, the
  /// other diagonal's two points (the white gaps beside the square) bright,
  /// each dark one darker than each bright one and the mean difference at
  /// least 20 grey levels.
  static bool corner_polarity(const cv::Mat& grey, const Vec2& q, const Vec2& e1, const Vec2& e2) {
    const Vec2 in = 0.8 * (e1 + e2), side = 0.8 * (e1 - e2);
    const auto d1 = bilinear(grey, (q + in).x(), (q + in).y()), d2 = bilinear(grey, (q - in).x(), (q - in).y());
    const auto w1 = bilinear(grey, (q + side).x(), (q + side).y()), w2 = bilinear(grey, (q - side).x(), (q - side).y());
    if (!d1 || !d2 || !w1 || !w2) return false;
    return std::max(*d1, *d2) < std::min(*w1, *w2) && 0.5 * (*w1 + *w2 - *d1 - *d2) >= 20.0;
  }

  /// Point-symmetry bound of refine_saddle_corners (mean |I(q+d) − I(q−d)| / the window's standard deviation).
  static constexpr double kMaxSaddleAsymmetry = 0.35;
  /// The same bound for a saddle found by the search, which has passed
  /// corner_polarity too (and, on a recovered tag, the tag's bit check): at
  /// a fisheye rim the 5 × 5 window of a squeezed, blurred corner is less
  /// symmetric (measured 0.4-0.6 on the TUM VI frames' rim corners; with 0.6
  /// their 6-frame OCam fit leaves every corner within 1.2 px, 0.15 px RMS:
  /// tests/capture/aprilgrid_photos_test.cpp).
  static constexpr double kMaxSearchedSaddleAsymmetry = 0.6;

  /// A board corner's image position predicted from the measured corners
  /// nearest to it on the board (the 8 nearest, all within 1.5 tag pitches):
  /// a homography fitted to them and evaluated at `xy_m`. Around a missing
  /// tag those are its neighbours' corners across the corner squares, 0.3 of
  /// a tag away, so lens distortion bends the prediction far less than a
  /// homography over the neighbouring tags extrapolated by a whole cell
  /// (measured on the TUM VI rim tags: 2-3 px off, more than the saddle
  /// window can pull in). nullopt when fewer than 6 are that near.
  std::optional<Vec2> predict_corner(const std::vector<std::pair<Vec2, Vec2>>& known, const Vec2& xy_m) const {
    const double pitch = board.spec().tag_size_m + board.spec().tag_spacing_m;
    std::vector<std::pair<double, size_t>> near;
    for (size_t i = 0; i < known.size(); ++i) {
      const double d = (known[i].first - xy_m).norm();
      if (d <= 1.5 * pitch) near.emplace_back(d, i);
    }
    if (near.size() < 6) return std::nullopt;
    std::sort(near.begin(), near.end());
    if (near.size() > 8) near.resize(8);
    std::vector<cv::Point2f> src, dst;
    for (const auto& [d, i] : near) {
      src.emplace_back(static_cast<float>(known[i].first.x()), static_cast<float>(known[i].first.y()));
      dst.emplace_back(static_cast<float>(known[i].second.x()), static_cast<float>(known[i].second.y()));
    }
    const cv::Mat H = cv::findHomography(src, dst, 0);
    if (H.empty()) return std::nullopt;
    const Vec2 q = apply_homography(H, xy_m.x(), xy_m.y());
    if (!q.allFinite()) return std::nullopt;
    return q;
  }

  /// Tags aruco missed on a 2-bit grid, recovered from the layout: for each
  /// board tag not found, a homography from the board frame to the image is
  /// fitted to the corners of the found tags nearest to it in the grid (up to
  /// 6 within 2.5 cells, or one neighbour within 1.5 cells; a local fit
  /// follows lens distortion), its corners and
  /// its corners are refined like the others' (saddles), and it is kept when at
  /// least kMinRecoveredCorners of them refine and the image at its 10 × 10 bit
  /// centres reads its own printed pattern (border and code: at most
  /// kMaxBitErrors of the 100 cells read the other colour, tag36h11 codes
  /// differ in >= 11 bits, a misplaced prediction in dozens) with enough
  /// contrast. A cell within a quarter of the contrast of the threshold is
  /// unclear, neither right nor wrong (a 1.2-1.5 px bit blurred into its
  /// neighbours at a fisheye's rim), and at most kMaxUnclearBits may be. A corner
  /// that did not refine (at the image's edge, where the saddle window leaves
  /// the image) stays at its prediction for reading the bits and is not
  /// reported: `valid` marks it false. Rounds repeat while they add a tag
  /// (recovered tags predict their neighbours: on a fisheye rim the found
  /// tags can be 3 cells from the missing ones). Measured:
  /// tests/capture/aprilgrid_photos_test.cpp.
  void recover_missing_tags(const cv::Mat& grey, std::vector<std::pair<int, std::array<Vec2, 4>>>& tags,
                            std::map<int, std::array<bool, 4>>& valid) {
    constexpr int kMaxBitErrors = 4;
    // Two measured corners (an edge or a diagonal of the tag) and its bits read
    // as printed: tumvi_top's top row, whose upper corners lie within a saddle
    // window of the image's edge, is found only so (tests/capture/aprilgrid_photos_test.cpp).
    constexpr int kMinRecoveredCorners = 2;
    // tumvi_top's top row: up to 19 unclear cells (tags 30-33); a quarter of the tag.
    constexpr int kMaxUnclearBits = 25;
    const BoardSpec& sp = board.spec();
    const int B = board.tag_black_bits();
    const auto cell_of = [&](int id) {
      const int t = id - sp.first_id;
      const int r = sp.first_tag == FirstTag::top_left ? t / sp.cols : sp.rows - 1 - t / sp.cols;
      return std::pair<int, int>(r, t % sp.cols);
    };
    for (int round = 0; round < board.num_tags(); ++round) {  // each round but the last adds a tag
      std::map<int, std::array<Vec2, 4>> found;
      for (const auto& [id, p] : tags) found[id] = p;
      if (found.empty()) return;
      // Every corner measured so far (board plane -> image), for the per-corner predictions.
      std::vector<std::pair<Vec2, Vec2>> known;
      const auto add_known = [&](int id, const std::array<Vec2, 4>& p, const std::array<bool, 4>& ok) {
        const auto ids = *board.tag_corner_ids(id);
        for (size_t k = 0; k < 4; ++k)
          if (ok[k]) known.emplace_back(board.corner_point(ids[k])->head<2>(), p[k]);
      };
      for (const auto& [id, p] : found) {
        const auto it = valid.find(id);
        add_known(id, p, it != valid.end() ? it->second : std::array<bool, 4>{true, true, true, true});
      }
      bool added = false;
      for (int t = 0; t < board.num_tags(); ++t) {
        const int id = sp.first_id + t;
        if (found.count(id)) continue;
        const auto [r, c] = cell_of(id);
        std::vector<std::pair<double, int>> near;
        for (const auto& [fid, fp] : found) {
          const auto [fr, fc] = cell_of(fid);
          const double dist = std::hypot(fr - r, fc - c);
          if (dist <= 2.5) near.emplace_back(dist, fid);
        }
        std::sort(near.begin(), near.end());
        // One found tag predicts its direct and diagonal neighbours (its own homography, extrapolated one cell).
        if (near.empty() || (near.size() == 1 && near[0].first > 1.5)) continue;
        if (near.size() > 6) near.resize(6);
        std::vector<cv::Point2f> src, dst;
        for (const auto& [dist, fid] : near) {
          const auto ids = *board.tag_corner_ids(fid);
          for (int k = 0; k < 4; ++k) {
            const Vec3 P = *board.corner_point(ids[static_cast<size_t>(k)]);
            src.emplace_back(static_cast<float>(P.x()), static_cast<float>(P.y()));
            dst.emplace_back(static_cast<float>(found[fid][static_cast<size_t>(k)].x()),
                             static_cast<float>(found[fid][static_cast<size_t>(k)].y()));
          }
        }
        cv::Mat H = cv::findHomography(src, dst, 0);
        if (H.empty()) continue;
        const auto map = [&](double x, double y) { return apply_homography(H, x, y); };
        const auto ids = *board.tag_corner_ids(id);
        std::array<Vec2, 4> p, p_local;
        bool ok = true, any_local = false;
        for (int k = 0; k < 4; ++k) {
          const Vec3 P = *board.corner_point(ids[static_cast<size_t>(k)]);
          p[static_cast<size_t>(k)] = map(P.x(), P.y());
          const std::optional<Vec2> local = sp.corner_squares ? predict_corner(known, P.head<2>()) : std::nullopt;
          any_local = any_local || local.has_value();
          p_local[static_cast<size_t>(k)] = local ? *local : p[static_cast<size_t>(k)];
          ok = ok && p[static_cast<size_t>(k)].allFinite() && p_local[static_cast<size_t>(k)].allFinite();
        }
        if (!ok) continue;
        // Refine the predicted corners, then read the bits through the tag's own
        // homography (its refined corners; an unrefined one at the tag-wide
        // prediction, moved as the refined ones moved from theirs): the layout's
        // prediction alone can be a pixel off where the lens bends the grid,
        // more than a bit allows.
        // Saddles: from the per-corner predictions and from the tag's, per
        // corner the one that refines (the per-corner one first: nearer where
        // the tag's neighbours surround it; the tag's where they lie on one
        // side, which extrapolates a few corners badly); both refining to
        // different points (> 1 px apart) is no corner.
        std::array<bool, 4> good{true, true, true, true};
        if (sp.corner_squares) {
          const std::array<Vec2, 4> p_tag = p;
          good = refine_saddle_corners(grey, p, 2.0);
          if (any_local) {
            const std::array<bool, 4> good_local = refine_saddle_corners(grey, p_local, 2.0);
            for (size_t k = 0; k < 4; ++k) {
              if (good_local[k] && good[k] && (p_local[k] - p[k]).norm() > 1.0) good[k] = false;
              else if (good_local[k]) p[k] = p_local[k], good[k] = true;
            }
          }
          // An unrefined corner: the tag-wide prediction, moved as the refined corners moved from theirs.
          Vec2 shift = Vec2::Zero();
          int n_good = 0;
          for (size_t k = 0; k < 4; ++k)
            if (good[k]) shift += p[k] - p_tag[k], ++n_good;
          if (n_good > 0) shift /= n_good;
          for (size_t k = 0; k < 4; ++k)
            if (!good[k]) p[k] = p_tag[k] + shift;
        } else if (options.refine_tag_edges) {
          refine_tag_corners(grey, p, options.max_edge_refine_shift_px, B);
        }
        if (std::count(good.begin(), good.end(), true) < kMinRecoveredCorners) continue;
        {
          std::vector<cv::Point2f> s4, d4;
          for (int k = 0; k < 4; ++k) {
            const Vec3 P = *board.corner_point(ids[static_cast<size_t>(k)]);
            s4.emplace_back(static_cast<float>(P.x()), static_cast<float>(P.y()));
            d4.emplace_back(static_cast<float>(p[static_cast<size_t>(k)].x()), static_cast<float>(p[static_cast<size_t>(k)].y()));
          }
          const cv::Mat H4 = cv::getPerspectiveTransform(s4, d4);
          if (H4.empty()) continue;
          H4.copyTo(H);
        }
        // Read the bit cells at their centres; compare with the printed pattern.
        const Vec3 tl = *board.corner_point(ids[3]);  // (x_min, y_min)
        const double bit = sp.tag_size_m / B;
        std::vector<double> v(static_cast<size_t>(B * B));
        std::vector<int> expect(v.size());
        double sb = 0, sw = 0;
        int nb = 0, nw = 0;
        for (int j = 0; j < B && ok; ++j)
          for (int i = 0; i < B; ++i) {
            const double x = tl.x() + (i + 0.5) * bit, y = tl.y() + (j + 0.5) * bit;
            const Vec2 q = map(x, y);
            const auto g = bilinear(grey, q.x(), q.y());
            if (!g) { ok = false; break; }
            const size_t n = static_cast<size_t>(j * B + i);
            v[n] = *g;
            expect[n] = board.albedo(Vec2(x, y)) > 0.5 ? 1 : 0;
            if (expect[n]) sw += *g, ++nw;
            else sb += *g, ++nb;
          }
        if (!ok || nb == 0 || nw == 0) continue;
        const double black = sb / nb, white = sw / nw;
        if (!(white - black >= 20.0)) continue;
        const double thr = 0.5 * (black + white);
        int errors = 0, unclear = 0;
        const double margin = 0.25 * (white - black);
        for (size_t n = 0; n < v.size(); ++n) {
          if (std::abs(v[n] - thr) < margin) ++unclear;
          else errors += (v[n] > thr ? 1 : 0) != expect[n];
        }
        if (errors > kMaxBitErrors || unclear > kMaxUnclearBits) continue;
        tags.emplace_back(id, p);
        found[id] = p;
        valid[id] = good;
        add_known(id, p, good);
        added = true;
      }
      if (!added) return;
    }
  }

  BoardDetection detect_tags(const cv::Mat& grey) {
    std::vector<std::pair<int, std::array<Vec2, 4>>> raw;
    if (aruco_dict) aruco_candidates(grey, raw);
    else apriltag_candidates(grey, raw);
    std::map<int, int> count;
    std::vector<std::pair<int, std::array<Vec2, 4>>> tags;
    std::map<int, std::array<bool, 4>> valid;  // corner-squares boards: corners that passed the saddle check
    const bool saddles = board.spec().corner_squares;
    const auto add_candidates = [&](std::vector<std::pair<int, std::array<Vec2, 4>>>& candidates) {
      for (auto& [id, p] : candidates) {
        if (!board.tag_corner_ids(id)) continue;
        ++count[id];
        if (saddles) {
          valid[id] = refine_saddle_corners(grey, p);
        } else {
          if (options.refine_tag_edges) refine_tag_corners(grey, p, options.max_edge_refine_shift_px, board.tag_black_bits());
          if (options.refine_tag_model) fit_tag_model(grey, pattern(id), p, quiet_bits, options.max_edge_refine_shift_px);
        }
        tags.emplace_back(id, p);
      }
    };
    const auto recover = [&] {
      // Duplicates first (a tag seen twice is dropped below): recover only around unique tags.
      std::vector<std::pair<int, std::array<Vec2, 4>>> unique;
      for (const auto& t : tags)
        if (count[t.first] == 1) unique.push_back(t);
      const size_t before = unique.size();
      recover_missing_tags(grey, unique, valid);
      for (size_t i = before; i < unique.size(); ++i) {
        ++count[unique[i].first];  // its valid corners: set by recover_missing_tags
        tags.push_back(unique[i]);
      }
    };
    add_candidates(raw);
    if (aruco_dict && options.recover_missing_tags) recover();
    if (aruco_dict && options.upsampled_pass && static_cast<int>(count.size()) < board.num_tags()) {
      // Not every tag yet: the board's region at twice the resolution, then the layout again.
      std::vector<std::pair<int, std::array<Vec2, 4>>> more;
      upsampled_candidates(grey, tags, count, more);
      if (!more.empty()) {
        add_candidates(more);
        if (options.recover_missing_tags) recover();
      }
    }
    BoardDetection out;
    std::vector<cv::Point2f> pts;
    for (const auto& [id, p] : tags) {
      if (count[id] != 1) continue;  // a tag seen twice: one of them is a false decode
      const auto ids = *board.tag_corner_ids(id);
      int kept = 0;
      for (int k = 0; k < 4; ++k)
        if (!saddles || valid[id][static_cast<size_t>(k)]) out.corners.push_back({ids[k], p[k]}), ++kept;
      if (kept > 0) ++out.tags_found;
    }
    if (options.refine_subpix && !out.corners.empty()) {
      for (const auto& c : out.corners) pts.emplace_back(static_cast<float>(c.uv_px.x()), static_cast<float>(c.uv_px.y()));
      const int w = options.subpix_half_window;
      cv::cornerSubPix(grey, pts, cv::Size(w, w), cv::Size(-1, -1),
                       cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.01));
      for (size_t i = 0; i < pts.size(); ++i) out.corners[i].uv_px = Vec2(pts[i].x, pts[i].y);
    }
    std::sort(out.corners.begin(), out.corners.end(),
              [](const CornerObservation& a, const CornerObservation& b) { return a.corner_id < b.corner_id; });
    return out;
  }
};

// Fisheye calibration: every decoded tag counts, partial boards at the rim
// of the fisheye circle included. One detector per call: BoardDetector is not
// thread-safe and calibration runs one call per image.
std::vector<CornerObservation> detect_fisheye_calibration(const cv::Mat& grey, const Board& board, bool) {
  DetectorOptions opt;
  opt.refine_tag_edges = true;  // curved edges: AprilTag's straight-line corners are 0.27 px off (median)
  opt.refine_tag_model = false;  // a homography does not fit a tag under fisheye distortion
  BoardDetector detector(board, opt);
  return detector.detect(grey).corners;
}

// Each tag's black square: its corners k -> k + 1.
std::vector<std::pair<int, int>> tag_edges(const Board& board) {
  std::vector<std::pair<int, int>> edges;
  for (int t = 0; t < board.num_tags(); ++t)
    if (const auto ids = board.tag_corner_ids(board.spec().first_id + t))
      for (int k = 0; k < 4; ++k) edges.emplace_back((*ids)[k], (*ids)[(k + 1) % 4]);
  return edges;
}

std::string describe(const Board& board) {
  return fmt::format("{}x{} AprilTag grid", board.spec().cols, board.spec().rows);
}

std::unique_ptr<BoardTypeDetector> make_detector(const Board& board, const DetectorOptions& options) {
  return std::make_unique<AprilGridDetector>(board, options);
}

}  // namespace aprilgrid_detector
}  // namespace

const BoardTypeInfo& aprilgrid_type_info() {
  static const BoardTypeInfo info{BoardType::aprilgrid, "aprilgrid", &aprilgrid_layout(), /*saddle_corners=*/false,
                                  aprilgrid_detector::make_detector, aprilgrid_detector::detect_fisheye_calibration,
                                  aprilgrid_detector::tag_edges, aprilgrid_detector::describe};
  return info;
}

}  // namespace egocap::capture
