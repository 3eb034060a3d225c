#pragma once
// Image formation of the studio's cameras.
//
// Static (pinhole) views: a plain studio (grey floor, light grey walls), the
// rig's board (board_render.h, supersampled albedo) and the actor (tracker
// renderer). Where the board is, the body in front of it is composited with
// the transmittance T(s_board) of the body along the pixel's ray up to the
// board's depth, so a hand in front of the board hides it and a body behind
// it is hidden. Then a mild blur (Gaussian, sigma 0.6 px: lens + sensor MTF)
// and sensor noise (Gaussian, `noise_sigma` in 8-bit grey levels) are applied.
//
// Fisheye views: the actor in front of a green screen (a cylinder of radius
// 4.5 m around the volume, 3 m high) and a green floor, grey ceiling; pixels
// outside the lens's valid field of view (no ray) are black. Same blur and
// noise inside the image circle.
//
// Transmittance along a ray (the tracker's closed form, render.h):
//   τ(s) = Σ_i c̄_i σ_i √(π/2) [erf((s − μ̄_i)/(√2 σ_i)) + erf(μ̄_i/(√2 σ_i))],  T(s) = exp(−τ(s)).
// Visibility of a point at distance s along its ray from a camera (labels,
// board corners): occluded when T(s) < 0.5 counting only the Gaussians NOT
// in `ignore` — a label inside its own limb is not hidden by that limb, the
// Gaussians of its own segments are ignored (label_own_segments()).

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include <opencv2/core.hpp>

#include "capture/board.h"
#include "core/camera.h"
#include "core/skeleton.h"
#include "synth/board_render.h"
#include "tracker/body_model.h"
#include "tracker/render.h"

namespace egocap::synth {

struct ViewOptions {
  double noise_sigma = 2.0;   ///< sensor noise, 8-bit grey levels (0 = none)
  double blur_sigma_px = 0.6; ///< 0 = none
  int board_supersampling = 4;
  int body_supersampling = 1; ///< tracker RenderOptions::supersample
  int num_threads = 0;        ///< renderer threads (0 = all cores)
};

/// T(s) along origin + s·direction (direction unit) through the Gaussians,
/// skipping those flagged in `ignore` (may be empty): tracker's
/// segment_optical_depth (tracker/transmittance.h), culled at 4σ.
double transmittance(std::span<const tracker::PosedGaussian> gaussians, const Vec3& origin, const Vec3& direction,
                     double s_m, const std::vector<bool>& ignore = {});

/// Flags (per Gaussian of the model) of the segments a label sits in: the
/// Gaussians attached to its joint and to the joint's parent (for the head:
/// the head's; for the hands and feet: their wrist's/ankle's and the segment
/// above).
std::vector<bool> label_own_segments(const tracker::BodyModel& body, Label label);

/// The static studio background of a pinhole camera (RGB float, 0..1), computed once.
cv::Mat static_background(const CameraModel& camera, const Rigid3& cam_from_world);

/// A board corner as a static camera sees it.
struct CornerView {
  int id = 0;
  Vec2 uv = Vec2::Zero();
  /// 2 visible, 1 hidden by the body (T < 0.5 before it), 0 outside the
  /// image, behind the camera or seen from the board's back.
  int visibility = 0;
};

struct StaticFrame {
  cv::Mat image_bgr8;
  std::vector<CornerView> corners;  ///< every corner of the board, id order
};

StaticFrame render_static_view(const tracker::PosedBody& body, const capture::Board& board, const Rigid3& world_from_board,
                               const CameraModel& camera, const Rigid3& cam_from_world, const cv::Mat& background,
                               const ViewOptions& options, uint64_t noise_seed);

struct FisheyeFrame {
  cv::Mat image_bgr8;  ///< CV_8UC3
  cv::Mat alpha;       ///< CV_32F, body coverage 1 − T(∞)
  cv::Mat garment_id;  ///< CV_8U, tracker::Garment values
  cv::Mat valid;       ///< CV_8U, 255 inside the valid field of view
};

FisheyeFrame render_fisheye_view(const tracker::PosedBody& body, const CameraModel& camera,
                                 const Rigid3& cam_from_world, const ViewOptions& options, uint64_t noise_seed);

/// The same view from a body layer another renderer made (synth/surface_body.h
/// render_surface_into): `layer` holds premultiplied_bgr, alpha, garment_id and
/// valid as tracker::RenderResult does; it is composited over the same green
/// studio with the same blur and noise, and its images move into the frame.
FisheyeFrame composite_fisheye_view(tracker::RenderResult& layer, const CameraModel& camera,
                                    const Rigid3& cam_from_world, const ViewOptions& options, uint64_t noise_seed);

/// A plain scene with no body (calibration sequences): the fisheye sees a
/// board over the green studio; the board is composited over the background.
cv::Mat render_fisheye_board_view(const capture::Board& board, const Rigid3& world_from_board, const CameraModel& camera,
                                  const Rigid3& cam_from_world, const tracker::PosedBody* body,
                                  const ViewOptions& options, uint64_t noise_seed);

}  // namespace egocap::synth
