// BoardDetector: one board type's detector (capture/board_type.h) behind one
// interface, whole images or search regions; to_grey8.

#include "capture/detect.h"

#include <opencv2/imgproc.hpp>

#include "capture/board_type.h"
#include "core/error.h"

namespace egocap::capture {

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

void DetectorOptions::validate(const std::string& where) const {
  if (!(quad_decimate >= 1)) throw_input_error(where, "quad_decimate: expected >= 1, got {}", quad_decimate);
  if (!(roi_quad_decimate >= 1)) throw_input_error(where, "roi_quad_decimate: expected >= 1, got {}", roi_quad_decimate);
  if (nthreads < 1) throw_input_error(where, "nthreads: expected >= 1, got {}", nthreads);
  if (max_hamming < 0) throw_input_error(where, "max_hamming: expected >= 0, got {}", max_hamming);
  if (!(min_decision_margin >= 0)) throw_input_error(where, "min_decision_margin: expected >= 0, got {}", min_decision_margin);
  if (!(max_edge_refine_shift_px > 0))
    throw_input_error(where, "max_edge_refine_shift_px: expected > 0, got {}", max_edge_refine_shift_px);
  if (subpix_half_window < 1) throw_input_error(where, "subpix_half_window: expected >= 1, got {}", subpix_half_window);
  if (chessboard_coarse_min_width_px < 0)
    throw_input_error(where, "chessboard_coarse_min_width_px: expected >= 0 (0: off), got {}",
                      chessboard_coarse_min_width_px);
  if (chessboard_flags < -1) throw_input_error(where, "chessboard_flags: expected -1 or OpenCV's flags, got {}", chessboard_flags);
}

void GuidedCornerOptions::validate(const std::string& where) const {
  if (!(min_spacing_px > 0)) throw_input_error(where, "min_spacing_px: expected > 0, got {}", min_spacing_px);
  if (!(window_squares > 0 && window_squares < 1))
    throw_input_error(where, "window_squares: expected (0, 1), got {}", window_squares);
  if (!(max_shift_frac > 0)) throw_input_error(where, "max_shift_frac: expected > 0, got {}", max_shift_frac);
  if (!(max_shift_px > 0)) throw_input_error(where, "max_shift_px: expected > 0, got {}", max_shift_px);
  if (!(min_contrast >= 0)) throw_input_error(where, "min_contrast: expected >= 0, got {}", min_contrast);
  if (!(min_quadrant_separation >= 0))
    throw_input_error(where, "min_quadrant_separation: expected >= 0, got {}", min_quadrant_separation);
  if (!(min_correlation >= -1 && min_correlation <= 1))
    throw_input_error(where, "min_correlation: expected [-1, 1], got {}", min_correlation);
  if (!(max_asymmetry >= 0)) throw_input_error(where, "max_asymmetry: expected >= 0, got {}", max_asymmetry);
}

struct BoardDetector::Impl {
  Impl(Board b, const DetectorOptions& options) : board(std::move(b)) {
    options.validate();
    detector = board_type_info(board.type()).make_detector(board, options);
  }
  Board board;
  std::unique_ptr<BoardTypeDetector> detector;
};

BoardDetector::BoardDetector(Board board, DetectorOptions options)
    : impl_(std::make_unique<Impl>(std::move(board), options)) {}
BoardDetector::~BoardDetector() = default;
BoardDetector::BoardDetector(BoardDetector&&) noexcept = default;
BoardDetector& BoardDetector::operator=(BoardDetector&&) noexcept = default;

const Board& BoardDetector::board() const { return impl_->board; }

BoardDetection BoardDetector::detect(const cv::Mat& image) {
  return impl_->detector->detect(to_grey8(image), /*search_region=*/false);
}

BoardDetection BoardDetector::detect(const cv::Mat& image, const cv::Rect& roi_px) {
  if (image.empty()) throw InputError("detect: empty image");
  const cv::Rect r = roi_px & cv::Rect(0, 0, image.cols, image.rows);
  if (r.width < 8 || r.height < 8) return {};
  // A continuous copy of the crop (AprilTag and to_grey8 want contiguous rows).
  BoardDetection d = impl_->detector->detect(to_grey8(image(r).clone()), /*search_region=*/true);
  for (auto& c : d.corners) c.uv_px += Vec2(r.x, r.y);
  return d;
}

}  // namespace egocap::capture
