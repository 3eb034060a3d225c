#include "synth/board_render.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include "tracker/render.h"

namespace egocap::synth {

BoardLayer render_board_layer(const capture::Board& board, const CameraModel& camera, const Rigid3& cam_from_board,
                              const BoardRenderOptions& options) {
  BoardLayer layer;
  const int w = image_width(camera), h = image_height(camera);
  const Rigid3 board_from_cam = cam_from_board.inverse();
  // The camera centre in the board frame: z < 0 sees the front (z points into the board).
  const Vec3 centre_b = board_from_cam.translation;
  if (std::abs(centre_b.z()) < 1e-9) return layer;  // edge-on
  layer.front_facing = centre_b.z() < 0;

  // Bounding box from a 17×17 grid over the board (distortion bends edges; a
  // fisheye may see only part of it).
  const Vec2 lo = board.min_xy_m(), hi = board.max_xy_m();
  double umin = std::numeric_limits<double>::max(), vmin = umin, umax = -umin, vmax = -umin;
  bool any = false;
  const int n = 16;
  for (int i = 0; i <= n; ++i) {
    for (int j = 0; j <= n; ++j) {
      const Vec3 p_b(lo.x() + (hi.x() - lo.x()) * i / n, lo.y() + (hi.y() - lo.y()) * j / n, 0.0);
      const auto uv = project(camera, cam_from_board * p_b);
      if (!uv) continue;
      any = true;
      umin = std::min(umin, uv->x());
      umax = std::max(umax, uv->x());
      vmin = std::min(vmin, uv->y());
      vmax = std::max(vmax, uv->y());
    }
  }
  if (!any) return layer;
  const int x0 = std::max(0, static_cast<int>(std::floor(umin)) - 2);
  const int y0 = std::max(0, static_cast<int>(std::floor(vmin)) - 2);
  const int x1 = std::min(w, static_cast<int>(std::ceil(umax)) + 3);
  const int y1 = std::min(h, static_cast<int>(std::ceil(vmax)) + 3);
  if (x1 <= x0 || y1 <= y0) return layer;
  layer.roi = cv::Rect(x0, y0, x1 - x0, y1 - y0);
  layer.albedo = cv::Mat::zeros(layer.roi.size(), CV_32F);
  layer.coverage = cv::Mat::zeros(layer.roi.size(), CV_32F);
  layer.depth_m = cv::Mat::zeros(layer.roi.size(), CV_32F);

  const int s = std::max(1, options.supersampling);
  const Mat3 r = board_from_cam.rotation_matrix();
  // Sub-pixel rays: bilinear interpolation of the camera's (cached) pixel-
  // centre rays, renormalised. The ray field is smooth: the interpolation
  // error is ≤ |∂²d/∂u²|/8 per px² — for the studio's lenses < 1e-7 rad, i.e.
  // < 1e-4 px, against ~1 µs of Newton undistortion per sample saved. Where a
  // neighbour has no ray (image border, fisheye rim) the sample is unprojected.
  const auto table = tracker::cached_ray_table(camera, 1);
  const auto sample_ray = [&](int x, int y, double ox, double oy) -> std::optional<Vec3> {
    const int xa = ox < 0 ? x - 1 : x, ya = oy < 0 ? y - 1 : y;
    const double fx = ox < 0 ? 1.0 + ox : ox, fy = oy < 0 ? 1.0 + oy : oy;
    if (xa >= 0 && ya >= 0 && xa + 1 < w && ya + 1 < h && table->valid(xa, ya) && table->valid(xa + 1, ya) &&
        table->valid(xa, ya + 1) && table->valid(xa + 1, ya + 1)) {
      const Vec3 d = (1 - fy) * ((1 - fx) * table->ray(xa, ya).cast<double>() + fx * table->ray(xa + 1, ya).cast<double>()) +
                     fy * ((1 - fx) * table->ray(xa, ya + 1).cast<double>() + fx * table->ray(xa + 1, ya + 1).cast<double>());
      return d.normalized();
    }
    return unproject(camera, Vec2(x + ox, y + oy));
  };
  for (int y = y0; y < y1; ++y) {
    float* a_row = layer.albedo.ptr<float>(y - y0);
    float* c_row = layer.coverage.ptr<float>(y - y0);
    float* d_row = layer.depth_m.ptr<float>(y - y0);
    for (int x = x0; x < x1; ++x) {
      double sum_a = 0, sum_d = 0;
      int hits = 0;
      for (int sy = 0; sy < s; ++sy) {
        for (int sx = 0; sx < s; ++sx) {
          const auto ray = sample_ray(x, y, (sx + 0.5) / s - 0.5, (sy + 0.5) / s - 0.5);
          if (!ray) continue;
          const Vec3 d_b = r * *ray;
          if (std::abs(d_b.z()) < 1e-12) continue;
          const double t = -centre_b.z() / d_b.z();
          if (t <= 0) continue;
          const Vec3 p = centre_b + t * d_b;
          const Vec2 xy(p.x(), p.y());
          if (!board.on_board(xy)) continue;
          const double a = layer.front_facing ? board.albedo(xy) : options.back_albedo;
          if (a < 0) continue;
          sum_a += a;
          sum_d += t;
          ++hits;
        }
      }
      if (hits > 0) {
        a_row[x - x0] = static_cast<float>(sum_a / hits);
        c_row[x - x0] = static_cast<float>(static_cast<double>(hits) / (s * s));
        d_row[x - x0] = static_cast<float>(sum_d / hits);
      }
    }
  }
  return layer;
}

}  // namespace egocap::synth
