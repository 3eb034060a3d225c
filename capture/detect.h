#pragma once
// Board detection in one image: corner ids (capture/board.h numbering) and
// sub-pixel positions in OpenCV's pixel convention (centre of the top-left
// pixel at (0, 0)).
//
//   aprilgrid     AprilTag 3 (apriltag_detector_detect). Its corners are at
//                 +0.5 px (apriltag#121): converted once here (subtract 0.5).
//                 Its corner k is p[k] (counter-clockwise), which is the board's
//                 corner k of that tag. Tags not on the board, decoded with
//                 more than `max_hamming` corrected bits or below
//                 `min_decision_margin`, or seen twice, are dropped.
//   checkerboard  cv::findChessboardCornersSB (whole board only). Its corner
//                 order may start at any end of the grid (opencv#22083); the
//                 origin is found from the layout: of the orderings that keep
//                 the board's handedness (the front is seen), the one whose
//                 predicted square colours correlate with the image wins.
// Partially visible / occluded boards are normal: what was found is returned
// (for a checkerboard, all or nothing).
//
// Ownership: a BoardDetector owns its AprilTag detector and family objects
// (created in the constructor, destroyed in the destructor). detect() mutates
// the AprilTag detector's internal state: use one BoardDetector per thread.

#include <memory>
#include <vector>

#include <opencv2/core.hpp>

#include "capture/board.h"
#include "core/geometry.h"

namespace egocap {

struct CornerObservation {
  int corner_id = -1;  ///< Board corner id
  Vec2 uv_px = Vec2::Zero();  ///< OpenCV pixel convention
};

struct BoardDetection {
  std::vector<CornerObservation> corners;  ///< sorted by corner_id
  int tags_found = 0;  ///< aprilgrid: tags kept; checkerboard: 1 when found
  bool empty() const { return corners.empty(); }
};

struct DetectorOptions {
  // AprilTag 3
  float quad_decimate = 2.0f;  ///< detection on a decimated image; corners refined at full resolution
  /// quad_decimate for detect(image, roi): a search region is small, so quads
  /// are found at full resolution. Measured on synth's studio (tags ~20 px):
  /// decimation 2 misses most tags of the slanted views.
  float roi_quad_decimate = 1.0f;
  int nthreads = 1;
  bool refine_edges = true;
  int max_hamming = 1;
  double min_decision_margin = 25.0;
  /// Re-measure each tag's outer corners at full resolution from its four outer
  /// edges (capture/detect.cpp refine_tag_corners): sub-pixel edge positions
  /// along the edge normals, a robust quadratic per edge (edges curve under
  /// fisheye distortion), corners where the curves meet. AprilTag 3's own
  /// corners come from straight-line fits on the decimated segmentation and
  /// are 0.2-0.9 px off on small slanted tags, more on curved fisheye edges.
  /// Measured against synth's truth: fisheye calibration images median 0.268 →
  /// 0.042 px, p95 1.02 → 0.18 px. It needs bits of >= 4 px: on the old rig
  /// board's ~20 px tags (2.5 px bits) it gave 0.306 → 0.293 px only; synth's
  /// rig board now has 140 mm tags (~4-5 px bits in the studio views), see
  /// tests/capture/detect_test.cpp for the figures. On by default.
  bool refine_tag_edges = true;
  /// Then fit each tag's known printed pattern (its id gives its bits) through a
  /// homography, with blur, gain and offset, to the image patch
  /// (capture/detect.cpp fit_tag_model): every pixel of every bit edge votes.
  /// For pinhole views (the homography is exact for a plane); fisheye
  /// calibration turns it off (curved edges). Tags where the fit fails or
  /// leaves a large residual (partly hidden) keep the edge-refined corners.
  bool refine_tag_model = true;
  /// A refined corner further than this from AprilTag's is discarded (kept as AprilTag's).
  double max_edge_refine_shift_px = 3.0;
  /// Refine AprilTag corners with cv::cornerSubPix (window half-size below).
  /// Off by default: AprilTag's edge refinement is unbiased on the tag's
  /// L-shaped outer corners, cornerSubPix (built for saddle points) is not —
  /// see tests/capture/detect_test.cpp for the measurement.
  bool refine_subpix = false;
  int subpix_half_window = 2;
  // checkerboard
  /// -1: CALIB_CB_EXHAUSTIVE | CALIB_CB_ACCURACY (0.03-0.05 px RMS on rendered
  /// boards). Measured: NORMALIZE_IMAGE | ACCURACY is much faster on views
  /// without a board but only ~0.15 px RMS (tests/capture/detect_test.cpp);
  /// EXHAUSTIVE costs ~2 s per 1280x1024 view on a loaded 2-core machine (bench_capture).
  int chessboard_flags = -1;
  /// Refine findChessboardCornersSB's corners with cv::cornerSubPix (saddle
  /// points: what it is built for), window half-size 0.35 x the smallest corner
  /// spacing, 2..5 px. Measured on synth's slanted 1280x1024 studio views:
  /// 0.15 px RMS -> 0.09-0.11 px against the true corners.
  bool chessboard_subpix = true;
};

class BoardDetector {
 public:
  explicit BoardDetector(Board board, DetectorOptions options = {});
  ~BoardDetector();
  BoardDetector(BoardDetector&&) noexcept;
  BoardDetector& operator=(BoardDetector&&) noexcept;
  BoardDetector(const BoardDetector&) = delete;
  BoardDetector& operator=(const BoardDetector&) = delete;

  /// `image`: 8-bit grey or BGR(A), any size. Never throws for image content;
  /// InputError for an empty image or an unsupported type.
  BoardDetection detect(const cv::Mat& image);
  /// Detection inside `roi_px` only (clipped to the image; corners in full-image
  /// pixels). An empty or off-image ROI gives an empty detection. The search
  /// region is what makes tracking cheap: the board covers ~1 % of a studio view.
  BoardDetection detect(const cv::Mat& image, const cv::Rect& roi_px);

  const Board& board() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// 8-bit single-channel view/copy of an image (BGR/BGRA → grey, 16-bit scaled).
cv::Mat to_grey8(const cv::Mat& image);

}  // namespace egocap
