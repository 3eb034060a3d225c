#pragma once
// What each board type does its own way, one entry per type: the word board
// files name it by, its layout (capture/board_pattern.h), its detector, how fisheye calibration finds it, whether
// its corners are saddle points of the print (prediction-guided refinement),
// the printed edges between its corners, and how a message names a board of
// it. Callers ask the entry (board_type_info(board.type())) instead of
// branching on the type.
//
// Adding a board type (README "how to add a board type"): its enumerator and
// fields (BoardSpec, capture/board.h); one unit with its layout (JSON and
// Kalibr fields, checks, corners, albedo: as capture/aprilgrid_board.cpp and
// capture/checkerboard_board.cpp); one unit defining its BoardTypeInfo (as capture/aprilgrid_detector.cpp and
// capture/checkerboard_detector.cpp do) and its line in board_types()
// (capture/board_type.cpp); its branch in schemas/board.schema.json; synth's
// print of it, when synth should render one (synth/session_synth.cpp
// synth_boards()).
//
// Pixels are OpenCV's (centre of the top-left pixel at (0, 0)); corner ids
// are capture/board.h's.

#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

#include "capture/board.h"
#include "capture/board_pattern.h"
#include "capture/detect.h"

namespace egocap::capture {

/// One board type's detector for one board. BoardDetector (capture/detect.h)
/// owns one and is its only caller: one thread at a time.
class BoardTypeDetector {
 public:
  virtual ~BoardTypeDetector() = default;
  /// `grey`: CV_8UC1, continuous rows. `search_region`: `grey` is a crop
  /// around the board's predicted place, not a whole view (AprilTag then
  /// finds quads at DetectorOptions::roi_quad_decimate). Never throws for
  /// image content.
  virtual BoardDetection detect(const cv::Mat& grey, bool search_region) = 0;
};

struct BoardTypeInfo {
  BoardType type;
  /// The board file's "type" (schemas/board.schema.json), also Kalibr's target_type.
  std::string_view name;
  /// Its fields, their checks and its printed pattern.
  const BoardLayout* layout = nullptr;
  /// Its corners are saddle points of the print (a checkerboard's inner
  /// corners): refine_predicted_corners (capture/detect.h) refines them from a
  /// prediction, and track-rig's guided corners (TrackOptions::guided_corners) use it.
  bool saddle_corners = false;
  /// The detector BoardDetector runs (owns a copy of `board`).
  std::unique_ptr<BoardTypeDetector> (*make_detector)(const Board& board, const DetectorOptions& options) = nullptr;
  /// Fisheye calibration's detection (capture/fisheye_images.h) in one grey
  /// image (CV_8UC1): the corners found, sorted by id; empty when none.
  /// `fallbacks`: FisheyeDetectionOptions::try_sb.
  std::vector<CornerObservation> (*detect_fisheye_calibration)(const cv::Mat& grey, const Board& board,
                                                                bool fallbacks) = nullptr;
  /// Pairs of corner ids joined by a printed edge: the board's wireframe.
  std::vector<std::pair<int, int>> (*corner_edges)(const Board& board) = nullptr;
  /// The board in a message, e.g. "5x4 inner corners checkerboard", "3x2 AprilTag grid".
  std::string (*describe)(const Board& board) = nullptr;
};

/// Each type's entry, defined in the type's unit.
const BoardTypeInfo& aprilgrid_type_info();     // capture/aprilgrid_detector.cpp
const BoardTypeInfo& checkerboard_type_info();  // capture/checkerboard_detector.cpp

/// Every board type, in BoardType order.
std::span<const BoardTypeInfo* const> board_types();
const BoardTypeInfo& board_type_info(BoardType type);
/// The type a board file names; nullptr for a word no type has.
const BoardTypeInfo* find_board_type(std::string_view name);
/// The names for a message: "aprilgrid or checkerboard".
std::string board_type_names();

}  // namespace egocap::capture
