#pragma once
// Rendering a planar board (capture/board.h) into a camera, anti-aliased.
//
// Each pixel of the board's bounding box is supersampled on an S×S grid of
// sub-pixel positions (offsets (i + 0.5)/S - 0.5 around the pixel centre,
// OpenCV pixel convention); each sample's ray (core unproject, so lens
// distortion is exact) is intersected with the board plane and the board's
// albedo looked up there. A pixel's board value is the mean albedo of the
// samples that hit the board, its coverage the fraction that hit, its depth
// the mean ray distance (metres, along the unit ray from the camera centre)
// of those samples. The back of the board (seen from behind) is a plain
// plate of albedo `back_albedo`.

#include <opencv2/core.hpp>

#include "capture/board.h"
#include "core/camera.h"
#include "core/geometry.h"

namespace egocap::synth {

struct BoardLayer {
  cv::Rect roi;           ///< pixels covered (clipped to the image); empty when the board is not seen
  cv::Mat albedo;         ///< CV_32F, roi-sized, mean albedo of the hitting samples (0..1)
  cv::Mat coverage;       ///< CV_32F, roi-sized, fraction of samples on the board (0..1)
  cv::Mat depth_m;        ///< CV_32F, roi-sized, mean ray distance of hitting samples (0 where none)
  bool front_facing = false;  ///< the camera sees the printed side
};

struct BoardRenderOptions {
  int supersampling = 4;     ///< S (S×S samples per pixel)
  double back_albedo = 0.45; ///< albedo of the board's back plate
};

BoardLayer render_board_layer(const capture::Board& board, const CameraModel& camera, const Rigid3& cam_from_board,
                              const BoardRenderOptions& options = {});

}  // namespace egocap::synth
