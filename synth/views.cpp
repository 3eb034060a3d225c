#include "synth/views.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/random.h"
#include "tracker/transmittance.h"

namespace egocap::synth {
namespace {

using tracker::PosedBody;
using tracker::PosedGaussian;

// Studio colours, RGB display values in [0, 1].
const Vec3 kStudioFloor(0.36, 0.35, 0.33);
const Vec3 kStudioWall(0.62, 0.63, 0.65);
const Vec3 kGreenFloor(0.16, 0.50, 0.20);
const Vec3 kGreenScreen(0.22, 0.62, 0.27);
const Vec3 kCeiling(0.22, 0.22, 0.23);
// Board print: black ink and white paper under studio light.
constexpr double kInk = 0.06, kPaper = 0.92;

/// Background colour seen along a world ray from `o` (metres) in direction `d` (unit).
Vec3 studio_colour(const Vec3& o, const Vec3& d, bool green) {
  const double wall_r = green ? 4.5 : 6.0;
  // Cylinder |xy| = wall_r.
  const double a = d.x() * d.x() + d.y() * d.y();
  const double b = 2 * (o.x() * d.x() + o.y() * d.y());
  const double c = o.x() * o.x() + o.y() * o.y() - wall_r * wall_r;
  double t_wall = 1e9;
  if (a > 1e-12) {
    const double disc = b * b - 4 * a * c;
    if (disc >= 0) t_wall = (-b + std::sqrt(disc)) / (2 * a);
  }
  if (d.z() < -1e-9) {
    const double t_floor = -o.z() / d.z();
    if (t_floor < t_wall) {
      const Vec3 p = o + t_floor * d;
      const double r = std::hypot(p.x(), p.y()) / wall_r;
      const double shade = 1.0 - 0.25 * r * r;  // light pool in the middle
      return (green ? kGreenFloor : kStudioFloor) * shade;
    }
  }
  const double z = o.z() + t_wall * d.z();
  if (z > 3.0) return kCeiling;
  const double shade = 0.85 + 0.15 * std::clamp(z / 3.0, 0.0, 1.0);
  return (green ? kGreenScreen : kStudioWall) * shade;
}

/// Blur (in place) and sensor noise of a linear BGR image in 8-bit units
/// (CV_32FC3, 0..255), rounded and saturated to CV_8UC3; pixels where
/// `valid` (optional, CV_8U) is 0 are black (outside a fisheye circle).
/// Noise: N(0, noise_sigma) per channel from one cv::RNG per image row, seeded
/// by (noise_seed, row) — rows are independent, so the image does not depend
/// on how rows are shared among threads.
void blur_noise_to_bgr8(const cv::Mat& bgr255_in, const cv::Mat* valid, const ViewOptions& o, uint64_t noise_seed,
                        cv::Mat& out) {
  // The blurred image lives in a per-thread buffer reused view after view
  // (a fresh 15 MB image per view costs its page faults every time).
  thread_local cv::Mat blurred;
  const cv::Mat* src = &bgr255_in;
  if (o.blur_sigma_px > 0) {
    cv::GaussianBlur(bgr255_in, blurred, cv::Size(0, 0), o.blur_sigma_px);
    src = &blurred;
  }
  const cv::Mat& bgr255 = *src;
  out.create(bgr255.size(), CV_8UC3);
  const int w = bgr255.cols;
  cv::parallel_for_(cv::Range(0, bgr255.rows), [&](const cv::Range& range) {
    cv::Mat noise(1, w, CV_32FC3, cv::Scalar(0, 0, 0));
    for (int v = range.start; v < range.end; ++v) {
      if (o.noise_sigma > 0) {
        cv::RNG rng(stream_seed(noise_seed, "row-noise", static_cast<uint64_t>(v)));
        rng.fill(noise, cv::RNG::NORMAL, 0.0, o.noise_sigma);
      }
      const auto* in = bgr255.ptr<cv::Vec3f>(v);
      const auto* nz = noise.ptr<cv::Vec3f>(0);
      const std::uint8_t* va = valid ? valid->ptr<std::uint8_t>(v) : nullptr;
      auto* px = out.ptr<cv::Vec3b>(v);
      for (int u = 0; u < w; ++u) {
        if (va && va[u] == 0) {
          px[u] = cv::Vec3b(0, 0, 0);
          continue;
        }
        for (int c = 0; c < 3; ++c) px[u][c] = cv::saturate_cast<std::uint8_t>(in[u][c] + nz[u][c]);
      }
    }
  });
}

/// The studio seen by a camera (RGB float, 0..1; black where there is no
/// ray): the plain studio (`green` = false) or the green screen (true).
void studio_background_into(const CameraModel& camera, const Rigid3& cam_from_world, bool green, cv::Mat& bg) {
  const int w = image_width(camera), h = image_height(camera);
  bg.create(h, w, CV_32FC3);
  const Rigid3 world_from_cam = cam_from_world.inverse();
  const auto rays = tracker::cached_ray_table(camera, 1);
  const Mat3 r = world_from_cam.rotation_matrix();
  cv::parallel_for_(cv::Range(0, h), [&](const cv::Range& range) {
    for (int v = range.start; v < range.end; ++v) {
      auto* row = bg.ptr<cv::Vec3f>(v);
      for (int u = 0; u < w; ++u) {
        if (!rays->valid(u, v)) {
          row[u] = cv::Vec3f(0, 0, 0);
          continue;
        }
        const Vec3 d = (r * rays->ray(u, v).cast<double>()).normalized();
        const Vec3 c = studio_colour(world_from_cam.translation, d, green);
        row[u] = cv::Vec3f(static_cast<float>(c.x()), static_cast<float>(c.y()), static_cast<float>(c.z()));
      }
    }
  });
}

cv::Mat studio_background(const CameraModel& camera, const Rigid3& cam_from_world, bool green) {
  cv::Mat bg;
  studio_background_into(camera, cam_from_world, green, bg);
  return bg;
}

/// The green studio of a fisheye view, in a per-thread buffer reused view
/// after view (valid until the next call on this thread).
const cv::Mat& green_background(const CameraModel& camera, const Rigid3& cam_from_world) {
  thread_local cv::Mat bg;
  studio_background_into(camera, cam_from_world, true, bg);
  return bg;
}

}  // namespace

double transmittance(std::span<const PosedGaussian> gaussians, const Vec3& origin, const Vec3& direction,
                     double s_m, const std::vector<bool>& ignore) {
  const auto skip = [&](const PosedGaussian& g) { return !ignore.empty() && ignore[&g - gaussians.data()]; };
  return std::exp(-tracker::segment_optical_depth(gaussians, origin, direction, s_m, 4.0, skip));
}

std::vector<bool> label_own_segments(const tracker::BodyModel& body, Label label) {
  const int j = kLabelJoint[static_cast<int>(label)];
  const int parent = kJointParent[j];
  std::vector<bool> own(body.gaussians().size(), false);
  for (size_t i = 0; i < own.size(); ++i) {
    const int gj = static_cast<int>(body.gaussians()[i].joint);
    own[i] = gj == j || (parent >= 0 && gj == parent && label != Label::kHead);
  }
  return own;
}

cv::Mat static_background(const CameraModel& camera, const Rigid3& cam_from_world) {
  return studio_background(camera, cam_from_world, false);
}

namespace {

/// Renders the body into `rr` (its buffers reused; the views composite from
/// the premultiplied colour, the renderer's own 8-bit colour is not needed).
void render_body(const PosedBody& body, const CameraModel& camera, const Rigid3& cam_from_world,
                 const ViewOptions& o, tracker::RenderResult& rr) {
  tracker::RenderOptions ro;
  ro.want_premultiplied = true;
  ro.want_colour = false;
  ro.supersample = o.body_supersampling;
  ro.num_threads = o.num_threads;
  tracker::render_into(body.gaussians, *tracker::cached_ray_table(camera, ro.supersample), cam_from_world, ro, rr);
}

/// The body over a background: BGR in 8-bit units (CV_32FC3, 0..255),
/// I = 255 (premultiplied + (1 − alpha) · background); no body → background.
/// Written into a per-thread buffer (reused; valid until the next call).
cv::Mat& composite_body(const tracker::RenderResult* rr, const cv::Mat& background_rgb) {
  thread_local cv::Mat buffer;
  // A plain reference: the lambda below runs on other threads, where the
  // name `buffer` would denote their own thread_local object.
  cv::Mat& bgr = buffer;
  bgr.create(background_rgb.size(), CV_32FC3);
  const int w = bgr.cols;
  cv::parallel_for_(cv::Range(0, bgr.rows), [&](const cv::Range& range) {
    for (int v = range.start; v < range.end; ++v) {
      const auto* bg = background_rgb.ptr<cv::Vec3f>(v);
      const auto* pm = rr ? rr->premultiplied_bgr.ptr<cv::Vec3f>(v) : nullptr;
      const float* al = rr ? rr->alpha.ptr<float>(v) : nullptr;
      auto* out = bgr.ptr<cv::Vec3f>(v);
      for (int u = 0; u < w; ++u) {
        const cv::Vec3f b(bg[u][2], bg[u][1], bg[u][0]);
        out[u] = pm ? 255.0f * (pm[u] + (1.0f - al[u]) * b) : 255.0f * b;
      }
    }
  });
  return bgr;
}

/// Composites the board layer under the body: I = C_body (1 − T_b) + T_b (c·B + (1 − c)·bg),
/// T_b the body's transmittance up to the board along the pixel's ray.
/// `bgr255` holds composite_body()'s output; `rr` is null when there is no body.
void composite_board(cv::Mat& bgr255, const BoardLayer& layer, const tracker::RenderResult* rr,
                     std::span<const PosedGaussian> gaussians, const CameraModel& camera,
                     const Rigid3& cam_from_world) {
  if (layer.roi.empty()) return;
  const Rigid3 world_from_cam = cam_from_world.inverse();
  const Mat3 r = world_from_cam.rotation_matrix();
  const auto rays = tracker::cached_ray_table(camera, 1);
  for (int y = 0; y < layer.roi.height; ++y) {
    const int v = y + layer.roi.y;
    const float* cov_row = layer.coverage.ptr<float>(y);
    const float* depth_row = layer.depth_m.ptr<float>(y);
    const float* albedo_row = layer.albedo.ptr<float>(y);
    auto* px_row = bgr255.ptr<cv::Vec3f>(v);
    for (int x = 0; x < layer.roi.width; ++x) {
      const float cov = cov_row[x];
      if (cov <= 0) continue;
      const int u = x + layer.roi.x;
      const double a = rr ? rr->alpha.at<float>(v, u) : 0.0;
      double t_b = 1.0;
      if (a > 1e-4 && rays->valid(u, v))
        t_b = transmittance(gaussians, world_from_cam.translation, (r * rays->ray(u, v).cast<double>()).normalized(),
                            depth_row[x]);
      const double board = 255.0 * (kInk + (kPaper - kInk) * albedo_row[x]);
      cv::Vec3f& px = px_row[x + layer.roi.x];
      // px holds 255 (premult + (1 − alpha)·bg); recover bg and the body colour.
      const cv::Vec3f pm = rr ? 255.0f * rr->premultiplied_bgr.at<cv::Vec3f>(v, u) : cv::Vec3f(0, 0, 0);
      const cv::Vec3f bg = a < 1.0 - 1e-6 ? (px - pm) * static_cast<float>(1.0 / (1.0 - a)) : cv::Vec3f(0, 0, 0);
      const cv::Vec3f body_colour = a > 1e-6 ? pm * static_cast<float>(1.0 / a) : cv::Vec3f(0, 0, 0);
      const cv::Vec3f behind = static_cast<float>(cov * board) * cv::Vec3f(1, 1, 1) + (1.0f - cov) * bg;
      px = body_colour * static_cast<float>(1.0 - t_b) + behind * static_cast<float>(t_b);
    }
  }
}

}  // namespace

StaticFrame render_static_view(const PosedBody& body, const capture::Board& board, const Rigid3& world_from_board,
                               const CameraModel& camera, const Rigid3& cam_from_world, const cv::Mat& background,
                               const ViewOptions& o, uint64_t noise_seed) {
  StaticFrame f;
  thread_local tracker::RenderResult rr;  // buffers reused view after view
  render_body(body, camera, cam_from_world, o, rr);
  cv::Mat& bgr = composite_body(&rr, background);
  BoardRenderOptions bo;
  bo.supersampling = o.board_supersampling;
  const Rigid3 cam_from_board = cam_from_world * world_from_board;
  const BoardLayer layer = render_board_layer(board, camera, cam_from_board, bo);
  composite_board(bgr, layer, &rr, body.gaussians, camera, cam_from_world);
  blur_noise_to_bgr8(bgr, nullptr, o, noise_seed, f.image_bgr8);

  // Corners: where they are and whether this camera sees them.
  const Rigid3 world_from_cam = cam_from_world.inverse();
  const std::vector<int>& ids = board.corner_ids();
  const std::vector<Vec3>& pts = board.corner_points();
  for (size_t i = 0; i < ids.size(); ++i) {
    CornerView cv_;
    cv_.id = ids[i];
    const Vec3 p_cam = cam_from_board * pts[i];
    const auto uv = project(camera, p_cam);
    if (uv && in_image(camera, *uv) && layer.front_facing) {
      cv_.uv = *uv;
      const Vec3 p_world = world_from_board * pts[i];
      const Vec3 d = (p_world - world_from_cam.translation);
      const double t = transmittance(body.gaussians, world_from_cam.translation, d.normalized(), d.norm());
      cv_.visibility = t >= 0.5 ? 2 : 1;
    } else if (uv) {
      cv_.uv = *uv;
    }
    f.corners.push_back(cv_);
  }
  return f;
}

FisheyeFrame render_fisheye_view(const PosedBody& body, const CameraModel& camera, const Rigid3& cam_from_world,
                                 const ViewOptions& o, uint64_t noise_seed) {
  thread_local tracker::RenderResult rr;  // buffers reused view after view
  render_body(body, camera, cam_from_world, o, rr);
  return composite_fisheye_view(rr, camera, cam_from_world, o, noise_seed);
}

FisheyeFrame composite_fisheye_view(tracker::RenderResult& layer, const CameraModel& camera,
                                    const Rigid3& cam_from_world, const ViewOptions& o, uint64_t noise_seed) {
  FisheyeFrame f;
  const cv::Mat& bgr = composite_body(&layer, green_background(camera, cam_from_world));
  blur_noise_to_bgr8(bgr, &tracker::cached_ray_table(camera, 1)->valid_mask(), o, noise_seed, f.image_bgr8);
  // Handed out: the next render into `layer` must not write into them.
  f.alpha = std::move(layer.alpha);
  f.garment_id = std::move(layer.garment_id);
  f.valid = std::move(layer.valid);
  layer.alpha.release();
  layer.garment_id.release();
  layer.valid.release();
  return f;
}

cv::Mat render_fisheye_board_view(const capture::Board& board, const Rigid3& world_from_board, const CameraModel& camera,
                                  const Rigid3& cam_from_world, const PosedBody* body, const ViewOptions& o,
                                  uint64_t noise_seed) {
  thread_local tracker::RenderResult rr;
  if (body) render_body(*body, camera, cam_from_world, o, rr);
  cv::Mat& bgr = composite_body(body ? &rr : nullptr, green_background(camera, cam_from_world));
  BoardRenderOptions bo;
  bo.supersampling = o.board_supersampling;
  const BoardLayer layer = render_board_layer(board, camera, cam_from_world * world_from_board, bo);
  static const std::vector<PosedGaussian> kNone;
  composite_board(bgr, layer, body ? &rr : nullptr,
                  body ? std::span<const PosedGaussian>(body->gaussians) : std::span<const PosedGaussian>(kNone),
                  camera, cam_from_world);
  cv::Mat out;
  blur_noise_to_bgr8(bgr, &tracker::cached_ray_table(camera, 1)->valid_mask(), o, noise_seed, out);
  return out;
}

}  // namespace egocap::synth
