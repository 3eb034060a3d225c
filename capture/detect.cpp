#include "capture/detect.h"

#include <algorithm>
#include <map>
#include <optional>

#include <apriltag/apriltag.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag25h9.h>
#include <apriltag/tag36h11.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace egocap {

cv::Mat to_grey8(const cv::Mat& image) {
  if (image.empty()) throw InputError("detect: empty image");
  cv::Mat m = image;
  if (m.depth() == CV_16U) m.convertTo(m, CV_8U, 1.0 / 257.0);
  else if (m.depth() == CV_32F) m.convertTo(m, CV_8U, 255.0);
  else if (m.depth() != CV_8U) throw InputError("detect: unsupported image depth (expected 8/16-bit or float)");
  if (m.channels() == 3) cv::cvtColor(m, m, cv::COLOR_BGR2GRAY);
  else if (m.channels() == 4) cv::cvtColor(m, m, cv::COLOR_BGRA2GRAY);
  else if (m.channels() != 1) throw InputError("detect: unsupported channel count");
  if (!m.isContinuous()) m = m.clone();
  return m;
}


namespace {

/// Bilinear grey value at (x, y) (OpenCV pixel centres); nullopt when the
/// 2×2 neighbourhood leaves the image.
std::optional<double> bilinear(const cv::Mat& grey, double x, double y) {
  if (!(x >= 0 && y >= 0 && x < grey.cols - 1 && y < grey.rows - 1)) return std::nullopt;
  const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
  const double fx = x - x0, fy = y - y0;
  const uint8_t* r0 = grey.ptr<uint8_t>(y0) + x0;
  const uint8_t* r1 = grey.ptr<uint8_t>(y0 + 1) + x0;
  return (1 - fy) * ((1 - fx) * r0[0] + fx * r0[1]) + fy * ((1 - fx) * r1[0] + fx * r1[1]);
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
/// order around the quad) from its edges: each corner is the intersection
/// of the two edge curves that meet there (Newton from the curves' ends).
/// Two passes: the second samples along the first pass's curves with a
/// tighter window. A corner is kept as it was when an edge cannot be fitted
/// or the intersection moves it by more than `max_shift_px`.
void refine_tag_corners(const cv::Mat& grey, std::array<Vec2, 4>& p, double max_shift_px) {
  const std::array<Vec2, 4> original = p;
  std::array<double, 4> sag{0, 0, 0, 0};
  for (int pass = 0; pass < 2; ++pass) {
    const Vec2 centre = 0.25 * (p[0] + p[1] + p[2] + p[3]);
    std::array<std::optional<EdgeCurve>, 4> edges;
    for (int j = 0; j < 4; ++j) {
      const Vec2 &a = p[static_cast<size_t>(j)], &b = p[static_cast<size_t>((j + 1) % 4)];
      const double bit_px = (b - a).norm() / 8.0;  // tag36h11 / 25h9 / 16h5: the black border is one bit wide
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

}  // namespace

struct BoardDetector::Impl {
  Board board;
  DetectorOptions options;
  apriltag_family_t* family = nullptr;  // owned; destroyed after the detector
  void (*family_destroy)(apriltag_family_t*) = nullptr;
  apriltag_detector_t* detector = nullptr;  // owned

  Impl(Board b, DetectorOptions o) : board(std::move(b)), options(o) {
    if (board.type() != BoardType::aprilgrid) return;
    const std::string& f = board.spec().family;
    if (f == "tag36h11") family = tag36h11_create(), family_destroy = tag36h11_destroy;
    else if (f == "tag25h9") family = tag25h9_create(), family_destroy = tag25h9_destroy;
    else if (f == "tag16h5") family = tag16h5_create(), family_destroy = tag16h5_destroy;
    else throw InputError("board: unsupported tag family '" + f + "'");
    detector = apriltag_detector_create();
    apriltag_detector_add_family_bits(detector, family, std::min(2, std::max(0, options.max_hamming)));
    detector->quad_decimate = options.quad_decimate;
    detector->nthreads = std::max(1, options.nthreads);
    detector->refine_edges = options.refine_edges;
  }
  ~Impl() {
    if (detector) apriltag_detector_destroy(detector);  // does not free the family
    if (family) family_destroy(family);
  }
  Impl(const Impl&) = delete;
  Impl& operator=(const Impl&) = delete;

  BoardDetection detect_tags(const cv::Mat& grey) {
    image_u8_t im{grey.cols, grey.rows, static_cast<int32_t>(grey.step[0]), const_cast<uint8_t*>(grey.ptr<uint8_t>())};
    zarray_t* dets = apriltag_detector_detect(detector, &im);  // we own dets and its detections
    std::map<int, int> count;
    std::vector<std::pair<int, std::array<Vec2, 4>>> tags;
    for (int i = 0; i < zarray_size(dets); ++i) {
      apriltag_detection_t* d = nullptr;
      zarray_get(dets, i, &d);
      if (d->hamming > options.max_hamming || d->decision_margin < options.min_decision_margin) continue;
      if (!board.tag_corner_ids(d->id)) continue;
      ++count[d->id];
      std::array<Vec2, 4> p;
      for (int k = 0; k < 4; ++k) p[k] = Vec2(d->p[k][0] - 0.5, d->p[k][1] - 0.5);  // AprilTag's +0.5 convention
      if (options.refine_tag_edges) refine_tag_corners(grey, p, options.max_edge_refine_shift_px);
      tags.emplace_back(d->id, p);
    }
    apriltag_detections_destroy(dets);
    BoardDetection out;
    std::vector<cv::Point2f> pts;
    for (const auto& [id, p] : tags) {
      if (count[id] != 1) continue;  // a tag seen twice: one of them is a false decode
      const auto ids = *board.tag_corner_ids(id);
      for (int k = 0; k < 4; ++k) out.corners.push_back({ids[k], p[k]});
      ++out.tags_found;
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

  // Mean grey value in a small window around a pixel; nullopt outside the image.
  static std::optional<double> sample(const cv::Mat& grey, const cv::Point2d& p, int r) {
    const int x = static_cast<int>(std::lround(p.x)), y = static_cast<int>(std::lround(p.y));
    if (x - r < 0 || y - r < 0 || x + r >= grey.cols || y + r >= grey.rows) return std::nullopt;
    double s = 0;
    for (int dy = -r; dy <= r; ++dy)
      for (int dx = -r; dx <= r; ++dx) s += grey.at<uint8_t>(y + dy, x + dx);
    return s / ((2 * r + 1) * (2 * r + 1));
  }

  BoardDetection detect_checkerboard(const cv::Mat& grey) {
    BoardDetection out;
    const int C = board.spec().inner_cols, R = board.spec().inner_rows;
    std::vector<cv::Point2f> found;
    const int flags = options.chessboard_flags >= 0 ? options.chessboard_flags
                                                    : (cv::CALIB_CB_EXHAUSTIVE | cv::CALIB_CB_ACCURACY);
    if (!cv::findChessboardCornersSB(grey, cv::Size(C, R), found, flags)) return out;
    if (static_cast<int>(found.size()) != C * R) return out;
    if (options.chessboard_subpix) {
      double d_min = 1e9;
      for (int i = 0; i < R; ++i)
        for (int j = 0; j < C; ++j) {
          const cv::Point2f& p = found[static_cast<size_t>(i * C + j)];
          if (j + 1 < C) d_min = std::min(d_min, cv::norm(p - found[static_cast<size_t>(i * C + j + 1)]));
          if (i + 1 < R) d_min = std::min(d_min, cv::norm(p - found[static_cast<size_t>((i + 1) * C + j)]));
        }
      const int w = std::min(5, static_cast<int>(0.35 * d_min));
      if (w >= 2)
        cv::cornerSubPix(grey, found, cv::Size(w, w), cv::Size(-1, -1),
                         cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 40, 0.001));
    }
    const double s = board.spec().square_size_m;
    // Board-plane coordinates (in squares) of each detected grid slot under the 4 orderings.
    double best_score = -2;
    int best = -1;
    cv::Mat best_H;
    for (int variant = 0; variant < 4; ++variant) {
      const bool flip_r = variant & 1, flip_c = variant & 2;
      std::vector<cv::Point2f> board_xy(found.size());
      for (int i = 0; i < R; ++i)
        for (int j = 0; j < C; ++j) {
          const int r = flip_r ? R - 1 - i : i, c = flip_c ? C - 1 - j : j;
          board_xy[static_cast<size_t>(i * C + j)] = cv::Point2f(static_cast<float>(c), static_cast<float>(r));
        }
      const cv::Mat H = cv::findHomography(board_xy, found, 0);
      if (H.empty()) continue;
      // Handedness: the image of +x crossed with the image of +y must be positive (front seen).
      const auto map = [&](double x, double y) {
        const cv::Mat p = H * (cv::Mat_<double>(3, 1) << x, y, 1.0);
        return cv::Point2d(p.at<double>(0) / p.at<double>(2), p.at<double>(1) / p.at<double>(2));
      };
      const cv::Point2d o = map((C - 1) / 2.0, (R - 1) / 2.0), ex = map((C - 1) / 2.0 + 1, (R - 1) / 2.0),
                        ey = map((C - 1) / 2.0, (R - 1) / 2.0 + 1);
      const double cross = (ex - o).x * (ey - o).y - (ex - o).y * (ey - o).x;
      if (cross <= 0) continue;
      // Colour correlation over every square centre that lands in the image.
      std::vector<double> img, expect;
      for (int sy = -1; sy < R; ++sy)
        for (int sx = -1; sx < C; ++sx) {
          const cv::Point2d p = map(sx + 0.5, sy + 0.5);
          const double side = std::hypot((ex - o).x, (ex - o).y);
          const auto v = sample(grey, p, std::max(0, static_cast<int>(side / 6)));
          if (!v) continue;
          img.push_back(*v);
          expect.push_back(board.albedo(Vec2((sx + 0.5) * s, (sy + 0.5) * s)));
        }
      if (img.size() < 4) continue;
      double mi = 0, me = 0;
      for (size_t k = 0; k < img.size(); ++k) mi += img[k], me += expect[k];
      mi /= img.size(), me /= img.size();
      double sie = 0, sii = 0, see = 0;
      for (size_t k = 0; k < img.size(); ++k) {
        sie += (img[k] - mi) * (expect[k] - me);
        sii += (img[k] - mi) * (img[k] - mi);
        see += (expect[k] - me) * (expect[k] - me);
      }
      const double corr = (sii > 0 && see > 0) ? sie / std::sqrt(sii * see) : -1;
      if (corr > best_score) best_score = corr, best = variant;
    }
    if (best < 0 || best_score < 0.5) return out;  // orientation not decidable: report nothing rather than guess
    const bool flip_r = best & 1, flip_c = best & 2;
    for (int i = 0; i < R; ++i)
      for (int j = 0; j < C; ++j) {
        const int r = flip_r ? R - 1 - i : i, c = flip_c ? C - 1 - j : j;
        const cv::Point2f& p = found[static_cast<size_t>(i * C + j)];
        out.corners.push_back({r * C + c, Vec2(p.x, p.y)});
      }
    std::sort(out.corners.begin(), out.corners.end(),
              [](const CornerObservation& a, const CornerObservation& b) { return a.corner_id < b.corner_id; });
    out.tags_found = 1;
    return out;
  }
};

BoardDetector::BoardDetector(Board board, DetectorOptions options)
    : impl_(std::make_unique<Impl>(std::move(board), options)) {}
BoardDetector::~BoardDetector() = default;
BoardDetector::BoardDetector(BoardDetector&&) noexcept = default;
BoardDetector& BoardDetector::operator=(BoardDetector&&) noexcept = default;

const Board& BoardDetector::board() const { return impl_->board; }

BoardDetection BoardDetector::detect(const cv::Mat& image) {
  const cv::Mat grey = to_grey8(image);
  if (impl_->board.type() == BoardType::aprilgrid) return impl_->detect_tags(grey);
  return impl_->detect_checkerboard(grey);
}

BoardDetection BoardDetector::detect(const cv::Mat& image, const cv::Rect& roi_px) {
  if (image.empty()) throw InputError("detect: empty image");
  const cv::Rect r = roi_px & cv::Rect(0, 0, image.cols, image.rows);
  if (r.width < 8 || r.height < 8) return {};
  // A continuous copy of the crop (AprilTag and to_grey8 want contiguous rows).
  if (impl_->detector) impl_->detector->quad_decimate = impl_->options.roi_quad_decimate;
  BoardDetection d = detect(image(r).clone());
  if (impl_->detector) impl_->detector->quad_decimate = impl_->options.quad_decimate;
  for (auto& c : d.corners) c.uv_px += Vec2(r.x, r.y);
  return d;
}

}  // namespace egocap
