#pragma once
// Board detection in one image: corner ids (capture/board.h numbering) and
// sub-pixel positions in OpenCV's pixel convention (centre of the top-left
// pixel at (0, 0)). BoardDetector runs the board type's own detector
// (capture/board_type.h): capture/aprilgrid_detector.cpp,
// capture/checkerboard_detector.cpp; the prediction-guided corners below are
// capture/guided_corners.cpp.
//
//   aprilgrid     border_bits 1: AprilTag 3 (apriltag_detector_detect). Its
//                 corners are at +0.5 px (apriltag#121): converted once here
//                 (subtract 0.5). Its corner k is p[k] (counter-clockwise),
//                 which is the board's corner k of that tag.
//                 border_bits 2 (Kalibr's AprilGrid, whose touching corner
//                 squares defeat AprilTag 3): OpenCV's aruco with the same
//                 family's dictionary and markerBorderBits = 2, four passes
//                 merged (capture/aprilgrid_detector.cpp aruco_candidates); its corners,
//                 clockwise from the tag's top-left, are reordered to board.h's.
//                 Tags it missed are predicted from the layout and kept when
//                 their bits read as printed (recover_missing_tags); while some
//                 are still missing, aruco runs again on the board's region
//                 upsampled 2x (upsampled_pass), and the layout once more.
//                 Then the sub-pixel refinement: on a corner_squares board each
//                 tag corner is a saddle (cv::cornerSubPix, ±1.5 bits);
//                 otherwise the edge and model refinements of DetectorOptions.
//                 Tags not on the board, decoded with more than `max_hamming`
//                 corrected bits or below `min_decision_margin` (AprilTag 3),
//                 or seen twice, are dropped.
//   checkerboard  cv::findChessboardCornersSB (whole board only; partial
//                 boards through refine_predicted_corners below). Its corner
//                 order may start at any end of the grid (opencv#22083); the
//                 origin is found from the layout: of the orderings that keep
//                 the board's handedness (the front is seen), the one whose
//                 predicted square colours correlate with the image wins. A
//                 symmetric board (Board::symmetric) fits two orders equally:
//                 the one whose corner 0 is nearer the image's top-left is
//                 reported (fine for intrinsics; rig pose and hand-eye refuse
//                 such boards).
// Partially visible / occluded boards are normal: what was found is returned
// (for a checkerboard, all or nothing).
//
// Ownership: a BoardDetector owns its AprilTag detector and family objects
// (created in the constructor, destroyed in the destructor). detect() mutates
// the AprilTag detector's internal state: use one BoardDetector per thread.

#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "capture/board.h"
#include "core/geometry.h"

namespace egocap::capture {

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
  /// edges (capture/aprilgrid_detector.cpp refine_tag_corners): sub-pixel edge positions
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
  /// (capture/aprilgrid_detector.cpp fit_tag_model): every pixel of every bit edge votes.
  /// For pinhole views (the homography is exact for a plane); fisheye
  /// calibration turns it off (curved edges). Tags where the fit fails or
  /// leaves a large residual (partly hidden) keep the edge-refined corners.
  bool refine_tag_model = true;
  /// A refined corner further than this from AprilTag's is discarded (kept as AprilTag's).
  double max_edge_refine_shift_px = 3.0;
  /// 2-bit grids (aruco): look for the tags aruco missed where the found
  /// tags' layout puts them, keeping those whose bits read their printed
  /// pattern (capture/aprilgrid_detector.cpp recover_missing_tags).
  bool recover_missing_tags = true;
  /// 2-bit grids (aruco), when some tag is still missing: aruco again on the
  /// board's region upsampled 2x, then the layout recovery again
  /// (capture/aprilgrid_detector.cpp upsampled_candidates). Tags it adds are decoded by
  /// aruco, like the first passes'.
  bool upsampled_pass = true;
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
  /// Images at least this wide (0: never) are searched first at half size
  /// with plain findChessboardCornersSB (no flags): where it finds no board,
  /// there is none to report; where it finds one, the configured search runs
  /// again at full resolution in a crop around it (1.5 squares and 16 px of
  /// margin), and when that fails the half-size corners, scaled, go to
  /// cornerSubPix. Measured on synth's 1280x1024 studio views (checkerboard
  /// 8 x 5, 22-44 px squares): the plain half-size search finds every board
  /// that the full EXHAUSTIVE | ACCURACY search finds, at ~1/20 of its cost
  /// (0.06 against 1.3 s a view on the loaded 2-core machine); a view
  /// without a board costs the same 1/20. Boards with squares under ~12 px at
  /// full size are lost by it: smaller images keep the full search.
  int chessboard_coarse_min_width_px = 960;

  /// Throws InputError("<where>: <field>: ...") when a value makes no sense.
  void validate(const std::string& where = "detector options") const;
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

// ---------------------------------------------------------------------------
// Prediction-guided checkerboard corners.
//
// findChessboardCornersSB reports a board only when it finds the whole grid;
// it misses boards that are partly outside the image or under an arm, and
// (measured on synth's studio, seed 2) also whole, clean boards seen at
// 40-60 degrees with 10-20 px squares. When the board's pose is known from
// other views (or the previous frames), each corner's image position is
// predicted; a predicted corner is refined as a saddle point and kept only
// when the image around it looks like that corner of this board.

/// One checkerboard inner corner predicted in an image.
struct PredictedCorner {
  int corner_id = -1;
  Vec2 uv_px = Vec2::Zero();        ///< predicted position, OpenCV pixel convention
  /// Image displacement of one square along the board's +x (columns) and +y
  /// (rows) at the corner (the local affine map of the board plane, px per square).
  Vec2 step_x_px = Vec2::Zero();
  Vec2 step_y_px = Vec2::Zero();
};

struct GuidedCornerOptions {
  /// Corners whose predicted grid-line spacing (the smaller height of the
  /// parallelogram spanned by step_x and step_y: a sheared square brings the
  /// next parallel edge closer than its side) is below this are not refined:
  /// at grazing views the saddle spans a few pixels (synth's edge-on views
  /// have 0.2-3 px; its 40-60 degree views 4-8 px, which refine well).
  double min_spacing_px = 4.0;
  /// Half-size of the saddle refinement's window, in squares of the local
  /// grid (a parallelogram |a|, |b| <= this around the corner, never reaching
  /// the neighbouring edges at 1 square, whatever the shear).
  double window_squares = 0.4;
  /// A refined corner further than this from its prediction is rejected (it
  /// slid to another feature). In units of that spacing, capped in px.
  double max_shift_frac = 0.3;
  double max_shift_px = 3.0;
  /// Mean grey difference between the two expected-white and the two
  /// expected-black quadrants around the corner (8-bit levels); and each
  /// white quadrant must be brighter than each black one by at least
  /// min_quadrant_separation x that contrast (an occluder over one quadrant fails it).
  double min_contrast = 20.0;
  double min_quadrant_separation = 0.5;
  /// Normalised correlation of the neighbourhood (|a|, |b| <= 0.6 squares,
  /// off the blurred edges) with the ideal saddle of this corner's colours:
  /// an occluder over the corner, even one symmetric about it, fails it.
  double min_correlation = 0.9;
  /// Point symmetry of the window around the refined corner: a checkerboard
  /// saddle looks the same turned by half a turn. Mean |I(p+d) - I(p-d)| over
  /// the window, divided by the contrast; an arm, the board's edge or an
  /// occluding contour through the window breaks it.
  double max_asymmetry = 0.2;

  /// Throws InputError("<where>: <field>: ...") when a value makes no sense.
  void validate(const std::string& where = "guided corner options") const;
};

/// Why predicted corners were dropped (counts), for diagnostics and tests.
struct GuidedCornerStats {
  int predicted = 0, too_small = 0, outside = 0, shifted = 0, low_contrast = 0, asymmetric = 0, accepted = 0;
};

/// Refines predicted inner corners of a checkerboard in an 8-bit grey image
/// (a saddle point from the prediction: cv::cornerSubPix's estimate over a
/// window shaped by the predicted grid, capture/guided_corners.cpp refine_saddle) and
/// keeps those that pass the checks of GuidedCornerOptions: window and
/// quadrant samples inside the image, shift, quadrant contrast and colours as
/// the board prints them (Board::albedo), point symmetry. Returns the kept corners sorted by id.
/// InputError for an AprilGrid board (its corners are not saddles) or a
/// non-8-bit-grey image. Never throws for image content.
std::vector<CornerObservation> refine_predicted_corners(const cv::Mat& grey, const Board& board,
                                                        const std::vector<PredictedCorner>& predicted,
                                                        const GuidedCornerOptions& options = {},
                                                        GuidedCornerStats* stats = nullptr);

}  // namespace egocap::capture
