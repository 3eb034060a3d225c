#include "core/image_circle.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include <Eigen/Dense>
#include <fmt/format.h>

#include "core/error.h"
#include "core/random.h"

namespace egocap {

void ImageCircleOptions::validate(const std::string& where) const {
  if (black_level < 0 || black_level > 254)
    throw_input_error(where, "black_level must be in [0, 254], got {}", black_level);
  if (!(relative_level >= 0 && relative_level < 1))
    throw_input_error(where, "relative_level must be in [0, 1), got {}", relative_level);
  if (min_run_px < 1 || min_run_px > 64) throw_input_error(where, "min_run_px must be in [1, 64], got {}", min_run_px);
  if (min_rim_points < 8) throw_input_error(where, "min_rim_points must be at least 8, got {}", min_rim_points);
  if (!(max_rms_px > 0)) throw_input_error(where, "max_rms_px must be positive, got {}", max_rms_px);
}

std::string ImageCircleMeasurement::brief() const {
  if (!circle) return fmt::format("no image circle in {} frames: {}", frames, why);
  return fmt::format("image circle centre ({:.2f}, {:.2f}) px, radius {:.2f} px, from {} frames ({} rim points, {} "
                     "dropped, RMS {:.3f} px)",
                     circle->centre_px.x(), circle->centre_px.y(), circle->radius_px, frames, rim_points,
                     rim_points_dropped, rms_px);
}

nlohmann::json ImageCircleMeasurement::to_json() const {
  nlohmann::json j = {{"frames", frames}, {"rim_points", rim_points}, {"rim_points_dropped", rim_points_dropped},
                      {"rms_px", rms_px}};
  if (circle) {
    j["centre_px"] = {circle->centre_px.x(), circle->centre_px.y()};
    j["radius_px"] = circle->radius_px;
  } else {
    j["why"] = why;
  }
  return j;
}

ImageCircleMeter::ImageCircleMeter(ImageCircleOptions options) : options_(options) {
  options_.validate("image circle options");
}

void ImageCircleMeter::add(const cv::Mat& frame, const std::string& where) {
  const int depth = frame.depth(), channels = frame.channels();
  if ((depth != CV_8U && depth != CV_16U) || (channels != 1 && channels != 3 && channels != 4) || frame.empty())
    throw_input_error(where, "image circle: expected an 8- or 16-bit image with 1, 3 or 4 channels");
  if (lit_.empty()) {
    lit_ = cv::Mat::zeros(frame.size(), CV_8U);
  } else if (frame.size() != lit_.size()) {
    throw_input_error(where, "image circle: frame is {}x{}, the lens's earlier frames {}x{}", frame.cols, frame.rows,
                      lit_.cols, lit_.rows);
  }
  const int colour_channels = std::min(channels, 3);  // alpha is not light
  const int w = frame.cols, h = frame.rows;
  // The frame's level: its brightest channel, in 8-bit units, per pixel.
  auto brightest = [&](int y, int x) {
    if (depth == CV_8U) {
      const uchar* p = frame.ptr<uchar>(y) + x * channels;
      int v = 0;
      for (int c = 0; c < colour_channels; ++c) v = std::max<int>(v, p[c]);
      return v;
    }
    const uint16_t* p = frame.ptr<uint16_t>(y) + x * channels;
    int v = 0;
    for (int c = 0; c < colour_channels; ++c) v = std::max<int>(v, p[c] / 257);
    return v;
  };
  // Lit: above the black level and above relative_level × the median of the
  // pixels above it (a lens's rim fades over a few pixels; the half-way point
  // of that fade, not its faint tail, is where the lens stops).
  std::array<int64_t, 256> histogram{};
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) ++histogram[static_cast<size_t>(brightest(y, x))];
  int64_t above = 0;
  for (int v = options_.black_level + 1; v < 256; ++v) above += histogram[static_cast<size_t>(v)];
  int median = options_.black_level;
  for (int64_t seen = 0, v = options_.black_level + 1; v < 256 && above > 0; ++v) {
    seen += histogram[static_cast<size_t>(v)];
    if (2 * seen >= above) {
      median = static_cast<int>(v);
      break;
    }
  }
  const int level = std::max(options_.black_level, static_cast<int>(options_.relative_level * median));
  // This frame's lit pixels, then the majority of each 3x3 neighbourhood: a
  // sensor's black is noisy (JPEG and read noise speckle it above the black
  // level here and there), the lens's lit disc is not.
  frame_lit_.create(h, w, CV_8U);
  for (int y = 0; y < h; ++y) {
    uchar* out = frame_lit_.ptr<uchar>(y);
    for (int x = 0; x < w; ++x) out[x] = brightest(y, x) > level ? 1 : 0;
  }
  for (int y = 0; y < h; ++y) {
    const uchar* above = frame_lit_.ptr<uchar>(std::max(0, y - 1));
    const uchar* row = frame_lit_.ptr<uchar>(y);
    const uchar* below = frame_lit_.ptr<uchar>(std::min(h - 1, y + 1));
    uchar* out = lit_.ptr<uchar>(y);
    for (int x = 0; x < w; ++x) {
      const int l = std::max(0, x - 1), r = std::min(w - 1, x + 1);
      const int votes = above[l] + above[x] + above[r] + row[l] + row[x] + row[r] + below[l] + below[x] + below[r];
      if (votes >= 5) out[x] = 255;
    }
  }
  ++frames_;
}

namespace {

/// First index i in [0, n) starting a run of `run` lit samples (step through
/// `at`), or -1. `reverse` scans from the end and returns the run's last index.
template <typename At>
int first_run(int n, int run, bool reverse, At&& at) {
  int count = 0;
  for (int k = 0; k < n; ++k) {
    const int i = reverse ? n - 1 - k : k;
    count = at(i) ? count + 1 : 0;
    if (count == run) return reverse ? i + run - 1 : i - run + 1;
  }
  return -1;
}

struct CircleFit {
  Vec2 centre = Vec2::Zero();
  double radius = 0;
  double rms = 0;
};

CircleFit fit_circle(const std::vector<Vec2>& pts) {
  // Algebraic fit, then Gauss-Newton on the geometric distance |p - c| - r.
  Eigen::MatrixXd a(pts.size(), 3);
  Eigen::VectorXd b(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) {
    a.row(static_cast<Eigen::Index>(i)) << pts[i].x(), pts[i].y(), 1.0;
    b(static_cast<Eigen::Index>(i)) = -pts[i].squaredNorm();
  }
  const Eigen::Vector3d def = a.colPivHouseholderQr().solve(b);
  CircleFit f;
  f.centre = Vec2(-def(0) / 2, -def(1) / 2);
  f.radius = std::sqrt(std::max(0.0, f.centre.squaredNorm() - def(2)));
  for (int it = 0; it < 20; ++it) {
    Eigen::MatrixXd j(pts.size(), 3);
    Eigen::VectorXd r(pts.size());
    for (size_t i = 0; i < pts.size(); ++i) {
      const Vec2 d = pts[i] - f.centre;
      const double n = std::max(d.norm(), 1e-12);
      j.row(static_cast<Eigen::Index>(i)) << -d.x() / n, -d.y() / n, -1.0;
      r(static_cast<Eigen::Index>(i)) = n - f.radius;
    }
    const Eigen::Vector3d step = j.colPivHouseholderQr().solve(-r);
    f.centre += step.head<2>();
    f.radius += step(2);
    if (step.norm() < 1e-9) break;
  }
  double ss = 0;
  for (const Vec2& p : pts) ss += std::pow((p - f.centre).norm() - f.radius, 2);
  f.rms = std::sqrt(ss / static_cast<double>(pts.size()));
  return f;
}

}  // namespace

ImageCircleMeasurement ImageCircleMeter::measure() const {
  ImageCircleMeasurement out;
  out.frames = frames_;
  out.width = lit_.cols;
  out.height = lit_.rows;
  if (frames_ == 0) {
    out.why = "no frames";
    return out;
  }
  const int w = lit_.cols, h = lit_.rows, run = options_.min_run_px;
  std::vector<Vec2> rim;
  for (int y = 0; y < h; ++y) {
    const uchar* row = lit_.ptr<uchar>(y);
    auto at = [&](int x) { return row[x] != 0; };
    const int x0 = first_run(w, run, false, at);
    if (x0 < 0) continue;
    const int x1 = first_run(w, run, true, at);
    if (x0 > 0) rim.emplace_back(x0 - 0.5, y);
    if (x1 < w - 1) rim.emplace_back(x1 + 0.5, y);
  }
  for (int x = 0; x < w; ++x) {
    auto at = [&](int y) { return lit_.at<uchar>(y, x) != 0; };
    const int y0 = first_run(h, run, false, at);
    if (y0 < 0) continue;
    const int y1 = first_run(h, run, true, at);
    if (y0 > 0) rim.emplace_back(x, y0 - 0.5);
    if (y1 < h - 1) rim.emplace_back(x, y1 + 0.5);
  }
  if (static_cast<int>(rim.size()) < options_.min_rim_points) {
    out.why = fmt::format("{} rim points (at least {} needed): the frames show no black border around the lens",
                          rim.size(), options_.min_rim_points);
    return out;
  }
  const size_t all = rim.size();
  // A dark object at the rim in every frame moves a stretch of rim points
  // inwards; a least-squares fit to all points would bend towards them. So the
  // circle is first found by consensus (circles through three rim points, a
  // fixed-seed draw: the one most points lie within 1.5 px of), then refined
  // by least squares on the points near it.
  Random rng = stream(20240607u, "image_circle consensus");
  const auto pick = [&] { return static_cast<size_t>(rng.below(all)); };
  CircleFit best;
  size_t best_support = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const Vec2 &a = rim[pick()], &b = rim[pick()], &c = rim[pick()];
    Eigen::Matrix2d m;
    m << 2 * (b - a).transpose(), 2 * (c - a).transpose();
    if (std::abs(m.determinant()) < 1e-6) continue;
    const Vec2 centre = m.partialPivLu().solve(Vec2(b.squaredNorm() - a.squaredNorm(), c.squaredNorm() - a.squaredNorm()));
    const double radius = (a - centre).norm();
    size_t support = 0;
    for (const Vec2& p : rim) support += std::abs((p - centre).norm() - radius) <= 1.5 ? 1 : 0;
    if (support > best_support) best_support = support, best = CircleFit{centre, radius, 0};
  }
  CircleFit fit = best;
  double limit = 1.5;
  std::vector<Vec2> used;
  for (int round = 0; round < 20 && best_support >= 3; ++round) {
    std::vector<Vec2> near;
    near.reserve(all);
    for (const Vec2& p : rim)
      if (std::abs((p - fit.centre).norm() - fit.radius) <= limit) near.push_back(p);
    if (near.size() < 3) break;
    const bool settled = near.size() == used.size();
    fit = fit_circle(near);
    used = std::move(near);
    limit = std::max(1.0, 3.0 * fit.rms);
    if (settled) break;
  }
  rim.swap(used);
  out.rim_points = static_cast<int>(rim.size());
  out.rim_points_dropped = static_cast<int>(all - rim.size());
  out.rms_px = fit.rms;
  if (out.rim_points < options_.min_rim_points || !(fit.rms <= options_.max_rms_px) || !(fit.radius > 0) ||
      !fit.centre.allFinite()) {
    out.why = fmt::format("the lit region's rim is not a circle ({} of {} rim points fit, RMS {:.2f} px, at most {:.2f} "
                          "allowed)",
                          out.rim_points, all, fit.rms, options_.max_rms_px);
    return out;
  }
  // A rim all round (or, for a circle wider than the sensor, in its corners):
  // used points in at least three quadrants around the centre, 5 % in each.
  // A straight edge is a circle of huge radius to the fit, seen from one side.
  std::array<int, 4> quadrant{};
  for (const Vec2& p : rim) ++quadrant[(p.x() >= fit.centre.x() ? 0 : 1) + (p.y() >= fit.centre.y() ? 0 : 2)];
  const int covered = static_cast<int>(std::count_if(quadrant.begin(), quadrant.end(), [&](int n) {
    return n >= 0.05 * static_cast<double>(rim.size());
  }));
  if (covered < 3 || fit.radius > std::hypot(w, h)) {
    out.why = fmt::format("the lit region's rim is not a circle around the image (radius {:.1f} px, rim points in {} of "
                          "4 quadrants around its centre)",
                          fit.radius, covered);
    return out;
  }
  out.circle = ImageCircle{fit.centre, fit.radius};
  return out;
}

ImageCircleAngles image_circle_angles(const OCamCamera& cam, const ImageCircle& circle) {
  ImageCircleAngles out;
  bool any = false;
  for (int k = 0; k < 360; ++k) {
    const double phi = deg_to_rad(k);
    // Half a pixel inside the rim: the outermost lit pixel centres.
    const double r = std::max(0.0, circle.radius_px - 0.5);
    const auto ray = cam.unproject(circle.centre_px + r * Vec2(std::cos(phi), std::sin(phi)));
    if (!ray) {
      ++out.beyond_valid_fov;
      continue;
    }
    const double angle = std::acos(std::clamp(ray->z(), -1.0, 1.0));
    out.min_rad = any ? std::min(out.min_rad, angle) : angle;
    out.max_rad = any ? std::max(out.max_rad, angle) : angle;
    any = true;
  }
  return out;
}

ImageCircleMeasurement measure_image_circle(const std::vector<cv::Mat>& frames, const std::string& where,
                                            const ImageCircleOptions& options) {
  ImageCircleMeter meter(options);
  for (const auto& f : frames) meter.add(f, where);
  return meter.measure();
}

}  // namespace egocap
