// Checkerboards (BoardType::checkerboard): their detector
// (cv::findChessboardCornersSB, the origin told from the layout; capture/detect.h),
// fisheye calibration's detection (capture/fisheye_images.h), the printed
// wireframe, and their BoardTypeInfo (capture/board_type.h). Their inner
// corners are saddle points: prediction-guided refinement applies
// (capture/guided_corners.cpp).

#include <algorithm>
#include <cmath>
#include <optional>

#include <fmt/format.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "capture/board_type.h"

namespace egocap::capture {
namespace {
// Named so that a unity build (EGOCAP_UNITY) can hold every board type in one file.
namespace checkerboard_detector {

struct CheckerboardDetector final : BoardTypeDetector {
  Board board;
  DetectorOptions options;

  CheckerboardDetector(Board b, DetectorOptions o) : board(std::move(b)), options(o) {}

  BoardDetection detect(const cv::Mat& grey, bool) override { return detect_checkerboard(grey); }

  // Mean grey value in a small window around a pixel; nullopt outside the image.
  static std::optional<double> sample(const cv::Mat& grey, const cv::Point2d& p, int r) {
    const int x = static_cast<int>(std::lround(p.x)), y = static_cast<int>(std::lround(p.y));
    if (x - r < 0 || y - r < 0 || x + r >= grey.cols || y + r >= grey.rows) return std::nullopt;
    double s = 0;
    for (int dy = -r; dy <= r; ++dy)
      for (int dx = -r; dx <= r; ++dx) s += grey.at<uint8_t>(y + dy, x + dx);
    return s / ((2 * r + 1) * (2 * r + 1));
  }

  // findChessboardCornersSB with `flags`, on a large image after a half-size
  // search (DetectorOptions::chessboard_coarse_min_width_px says why).
  bool find_corners(const cv::Mat& grey, const cv::Size& pattern, int flags, std::vector<cv::Point2f>* found) const {
    const int n = pattern.width * pattern.height;
    if (options.chessboard_coarse_min_width_px == 0 || grey.cols < options.chessboard_coarse_min_width_px)
      return cv::findChessboardCornersSB(grey, pattern, *found, flags);
    cv::Mat half;
    cv::resize(grey, half, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
    std::vector<cv::Point2f> coarse;
    if (!cv::findChessboardCornersSB(half, pattern, coarse, 0) || static_cast<int>(coarse.size()) != n) return false;
    // Half-size pixel centres to full size: (p + 0.5) * 2 - 0.5 (cv::resize's mapping).
    for (auto& p : coarse) p = cv::Point2f(2.0f * p.x + 0.5f, 2.0f * p.y + 0.5f);
    double spacing = 0;
    for (int r = 0; r < pattern.height; ++r)
      for (int c = 0; c + 1 < pattern.width; ++c)
        spacing = std::max(spacing, static_cast<double>(cv::norm(coarse[r * pattern.width + c] -
                                                                  coarse[r * pattern.width + c + 1])));
    const cv::Rect box = cv::boundingRect(coarse);
    const int margin = static_cast<int>(1.5 * spacing) + 16;
    const cv::Rect roi = (box + cv::Size(2 * margin, 2 * margin) - cv::Point(margin, margin)) &
                         cv::Rect(0, 0, grey.cols, grey.rows);
    if (cv::findChessboardCornersSB(grey(roi), pattern, *found, flags) && static_cast<int>(found->size()) == n) {
      for (auto& p : *found) p += cv::Point2f(static_cast<float>(roi.x), static_cast<float>(roi.y));
      return true;
    }
    if (!options.chessboard_subpix) return false;  // the half-size corners alone are too coarse
    *found = coarse;
    return true;
  }

  BoardDetection detect_checkerboard(const cv::Mat& grey) {
    BoardDetection out;
    const int C = board.spec().inner_cols, R = board.spec().inner_rows;
    std::vector<cv::Point2f> found;
    const int flags = options.chessboard_flags >= 0 ? options.chessboard_flags
                                                    : (cv::CALIB_CB_EXHAUSTIVE | cv::CALIB_CB_ACCURACY);
    if (!find_corners(grey, cv::Size(C, R), flags, &found)) return out;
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
    if (board.symmetric() && (best == 0 || best == 3)) {
      // A half turn maps the board onto itself: both orders fit equally. One
      // fixed choice: corner 0 is the end of the grid nearer the image's top-left.
      const cv::Point2f &a = found.front(), &z = found.back();
      best = a.x + a.y <= z.x + z.y ? 0 : 3;
    }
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

// Fisheye calibration: OpenCV's classic detector refined with a window sized
// to the local corner spacing, then findChessboardCornersSB as the fallback
// (capture/fisheye_images.h). Corner k of OpenCV's row-major order is board
// corner id k.
std::vector<CornerObservation> detect_fisheye_calibration(const cv::Mat& gray, const Board& board, bool fallbacks) {
  const cv::Size pattern(board.spec().inner_cols, board.spec().inner_rows);
  std::vector<cv::Point2f> corners;
  bool found = cv::findChessboardCorners(gray, pattern, corners,
                                         cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE);
  if (found) {
    // Refinement window: under 40 % of the closest corner spacing (small squares at a fisheye rim).
    double spacing = 1e9;
    for (int r = 0; r < pattern.height; ++r)
      for (int c = 0; c < pattern.width; ++c) {
        const auto& p = corners[r * pattern.width + c];
        if (c + 1 < pattern.width) spacing = std::min(spacing, cv::norm(p - corners[r * pattern.width + c + 1]));
        if (r + 1 < pattern.height) spacing = std::min(spacing, cv::norm(p - corners[(r + 1) * pattern.width + c]));
      }
    const int win = std::clamp(static_cast<int>(0.4 * spacing), 2, 11);
    cv::cornerSubPix(gray, corners, cv::Size(win, win), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-3));
  } else if (fallbacks) {
    const int sb = cv::CALIB_CB_EXHAUSTIVE | cv::CALIB_CB_ACCURACY;
    found = cv::findChessboardCornersSB(gray, pattern, corners, sb);
    // Then with a normalised image, then at twice the size (small squares of
    // a catadioptric or fisheye rim). Measured on OCamCalib's MiniOmni sample
    // set (7 x 11, 752 x 480): 11 of 15 images, 14 with these two.
    if (!found) found = cv::findChessboardCornersSB(gray, pattern, corners, sb | cv::CALIB_CB_NORMALIZE_IMAGE);
    if (!found) {
      cv::Mat up;
      cv::resize(gray, up, cv::Size(), 2.0, 2.0, cv::INTER_CUBIC);
      found = cv::findChessboardCornersSB(up, pattern, corners, sb | cv::CALIB_CB_NORMALIZE_IMAGE);
      // Pixel centres: upscaled (i + 0.5) / 2 - 0.5 in the original (cv::resize's mapping).
      for (auto& c : corners) c = cv::Point2f((c.x + 0.5f) * 0.5f - 0.5f, (c.y + 0.5f) * 0.5f - 0.5f);
    }
  }
  std::vector<CornerObservation> out;
  if (!found) return out;
  for (size_t k = 0; k < corners.size(); ++k) out.push_back({static_cast<int>(k), Vec2(corners[k].x, corners[k].y)});
  return out;
}

// The grid of inner corners: each to its right and lower neighbour.
std::vector<std::pair<int, int>> grid_edges(const Board& board) {
  std::vector<std::pair<int, int>> edges;
  const int cols = board.spec().inner_cols, rows = board.spec().inner_rows;
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) {
      if (c + 1 < cols) edges.emplace_back(r * cols + c, r * cols + c + 1);
      if (r + 1 < rows) edges.emplace_back(r * cols + c, (r + 1) * cols + c);
    }
  return edges;
}

std::string describe(const Board& board) {
  return fmt::format("{}x{} inner corners checkerboard", board.spec().inner_cols, board.spec().inner_rows);
}

std::unique_ptr<BoardTypeDetector> make_detector(const Board& board, const DetectorOptions& options) {
  return std::make_unique<CheckerboardDetector>(board, options);
}

}  // namespace checkerboard_detector
}  // namespace

const BoardTypeInfo& checkerboard_type_info() {
  static const BoardTypeInfo info{BoardType::checkerboard, "checkerboard", &checkerboard_layout(), /*saddle_corners=*/true,
                                  checkerboard_detector::make_detector, checkerboard_detector::detect_fisheye_calibration,
                                  checkerboard_detector::grid_edges, checkerboard_detector::describe};
  return info;
}

}  // namespace egocap::capture
