#pragma once
// Tracking the rig board through a session's sequence: per-view frame reading
// (FrameReader over core/frame_source.h), per-view detection, per-frame
// pose (capture/rig_pose.h). It writes nothing: track_sequence_into_store
// (capture/store_io.h) records what it returns, resumably.
//
// Frame status per view (storage::ImageStatus, the word the store records):
// ok, missing (no file / past the video's end), unreadable (a file that does
// not decode). Neither is fatal.

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "capture/board.h"
#include "capture/detect.h"
#include "capture/rig_pose.h"
#include "capture/session.h"
#include "core/frame_source.h"

namespace egocap::capture {

/// The frames of one view, with the store's word for their status: a thin
/// adaptor over core's FrameSource (core/frame_source.h: image sequences and
/// videos, the stored "<video>#<frame>" paths, sequential reads of a video
/// without seeking), mapping its FrameStatus onto storage::ImageStatus.
class FrameReader {
 public:
  explicit FrameReader(const ViewSource& source);
  /// Frame `frame` (0-based); empty Mat with `status` set when not ok, and
  /// `message` saying why.
  cv::Mat read(int frame, storage::ImageStatus* status, std::string* message = nullptr);
  /// As read, into `image` (its buffer reused: FrameSource::read_into); false
  /// and `image` empty when not ok.
  bool read_into(int frame, cv::Mat& image, storage::ImageStatus* status, std::string* message = nullptr);
  /// Existence only (no decoding) — what ingest records. Videos: frame < frame count.
  storage::ImageStatus probe(int frame);
  /// Stored path of a frame: its image file; for a video "<video file>#<frame>".
  std::string path_of(int frame) const { return source_.path_of(frame); }

 private:
  FrameSource source_;
};

/// The store's word for core's frame status (the same three cases).
storage::ImageStatus to_image_status(FrameStatus status);

struct TrackOptions {
  DetectorOptions detector;
  RigPoseOptions pose;
  /// Search each view only around the board's predicted position: the last
  /// solved pose (at most roi_max_age_frames frames back) projected into the
  /// view, its bounding box grown by roi_margin_frac of its size plus
  /// roi_margin_px on every side. Views that would see the board's back are
  /// not searched. When the ROI search yields no pose (board lost, a jump),
  /// the frame is searched again in full images.
  bool predict_roi = true;
  double roi_margin_frac = 0.5;
  int roi_margin_px = 24;
  int roi_max_age_frames = 3;
  /// Checkerboard: prediction-guided corners (capture/detect.h
  /// refine_predicted_corners). findChessboardCornersSB needs the whole grid
  /// and misses many views a pose could use. Once the frame has a pose from
  /// the views that did find the board (one is enough), or, when none did,
  /// from the previous frames (constant-velocity extrapolation of the last
  /// two poses, at most roi_max_age_frames back), the board's corners are
  /// projected into every view that found nothing or whose corners the
  /// solve rejected, refined there, and the frame is solved again from all
  /// views (solve_board_pose: Huber loss, outlier views rejected). Guided
  /// corners further than guided_max_residual_px from that solve's
  /// reprojection are dropped and the frame re-solved; a view keeps its
  /// guided corners only with at least guided_min_corners of them. The
  /// guided solve is kept when it uses more views than the detections alone
  /// (from the previous frames: at least two). A second round re-predicts
  /// from the guided solve (a better pose than a single view's) for the
  /// views still without corners. Off: the old behaviour (whole boards only).
  bool guided_corners = true;
  /// Checkerboard, with a prediction from the previous frames: track the
  /// corners, don't search. The guided corners above, predicted from the
  /// extrapolated pose in every view, come first; when their solve uses at
  /// least as many views as the last solved frame (and two), the detector
  /// does not run. Otherwise (a view lost, the board jumped) the frame goes
  /// the detector's way as before. findChessboardCornersSB on the predicted
  /// regions was 70 % of track-rig's time on a checkerboard video walk
  /// (134 ms per 8-view 1280×1024 frame on 2 cores).
  bool track_saddle_corners = true;
  GuidedCornerOptions guided;
  int guided_min_corners = 6;
  double guided_max_residual_px = 1.0;
  /// Views detected in parallel (detect_parallel), one detector per view.
  int detection_threads = 2;
  /// The prediction restarts (full images, no earlier pose) at every frame
  /// whose index is a multiple of this; 0: never. It is the unit track-rig
  /// shards in (storage/shard.h: chunks of this many frames), so that a shard
  /// starting at such a frame tracks what one process tracks. Once per 100
  /// frames a full search costs ~3 % of the ROI-tracked time.
  int restart_every_frames = 100;

  /// Throws InputError("<where>: <field>: ...") when a value makes no sense
  /// (the nested options as "<where>: detector: <field>: ...").
  void validate(const std::string& where = "track options") const;
};

struct TrackedFrame {
  FramePose pose;
  std::map<std::string, storage::ImageStatus> image_status;  ///< per static camera
  std::map<std::string, std::string> image_message;     ///< why, when not ok
  std::map<std::string, int> corners_seen;             ///< per static camera
  bool roi_search = false;  ///< the pose came from the predicted-ROI search (false: full images)
  std::vector<ViewObservations> observations;  ///< the detections the pose was solved from (views with corners)
  std::vector<std::string> guided_views;  ///< views whose corners in `observations` are prediction-guided
  bool guided_from_previous = false;      ///< the guided prediction came from the previous frames' poses
};

/// Every inner corner of a checkerboard at world_from_board as `view` would
/// see it (in front of the camera; not clipped to the image), with the local
/// square steps (projections of the corner ± half a square along x and y).
/// Empty when the view would see the board's back.
std::vector<PredictedCorner> predict_board_corners(const Board& board, const StaticView& view,
                                                   const Rigid3& world_from_board);

/// Prediction-guided corners (refine_predicted_corners) of the board at
/// world_from_board in views[v] for each v in `targets`; images in view
/// order, BGR or grey (only the predicted board's box is converted). Views
/// with fewer than `min_corners` kept corners are left out. `stats`, when
/// given, receives the summed counts.
std::vector<ViewObservations> guided_view_corners(const Board& board, const std::vector<StaticView>& views,
                                                  const std::vector<cv::Mat>& images, const Rigid3& world_from_board,
                                                  const std::vector<int>& targets, const GuidedCornerOptions& options,
                                                  int min_corners, GuidedCornerStats* stats = nullptr);

/// The frame's pose from `detected` (the views' own detections) plus guided
/// corners in the other views, as TrackOptions::guided_corners describes;
/// `prediction` is the pose the corners are predicted from (the detections'
/// solve, or an extrapolation). Returns the better of the two solves and
/// the observations it used; `guided_views` receives the views whose corners
/// are guided. Exposed for the benchmark and tests; RigTracker::track calls it.
FramePose solve_with_guided_corners(const Board& board, const std::vector<StaticView>& views,
                                    const std::vector<cv::Mat>& images, const std::vector<ViewObservations>& detected,
                                    const FramePose& detected_pose, const Rigid3& prediction,
                                    const Rigid3& board_from_rig, const TrackOptions& options,
                                    std::vector<ViewObservations>* used_observations,
                                    std::vector<std::string>* guided_views);

/// Where the board at world_from_board would appear in a view: the bounding
/// box of its outline, grown by margin_frac of its size + margin_px, clipped
/// to the image. Empty when the view would see the board's back or the box
/// misses the image; the whole image when part of the board is behind the camera.
cv::Rect predict_board_roi(const Board& board, const StaticView& view, const Rigid3& world_from_board,
                           double margin_frac, int margin_px);

/// Tracks one capture sequence of a session. The studio cameras come from the
/// session's static calibrations (InputError naming the file for a camera
/// that is not pinhole or has no extrinsics, or for a view whose camera is
/// missing from the calibration list); board_from_rig from the session's rig
/// file when it has one, else identity (rig frame = board frame).
class RigTracker {
 public:
  RigTracker(const Session& session, const std::string& sequence, TrackOptions options = {});
  int num_frames() const { return num_frames_; }
  const std::vector<StaticView>& views() const { return views_; }
  const Rigid3& board_from_rig() const { return board_from_rig_; }
  const Board& board() const { return board_; }
  /// Reads, detects and solves frame `frame` (never throws for bad frames).
  TrackedFrame track(int frame);
  /// Detection only, for the benchmark: per-view observations of images given
  /// in view order; with `rois`, view v is searched in rois[v] only (empty: skipped).
  std::vector<ViewObservations> detect_views(const std::vector<cv::Mat>& images,
                                             const std::vector<cv::Rect>* rois = nullptr);
  /// Forgets the last poses (the next frame is searched in full images).
  void reset_prediction() { last_pose_frame_ = prev_pose_frame_ = -1; }
  /// The first frame of the restart chunk `frame` is in
  /// (TrackOptions::restart_every_frames; 0 when it never restarts).
  int chunk_start(int frame) const {
    const int k = options_.restart_every_frames;
    return k > 0 ? frame - frame % k : 0;
  }
  /// Hands a solved frame's pose (ok or single-view; world_from_rig as the
  /// store gives it back, and the views its solve used) to the prediction, as track() does for every frame
  /// it solves. The prediction (search regions, guided corners, the
  /// extrapolation) is the only state track() carries from frame to frame: a
  /// resumed job rebuilds it by calling this for the frames solved before its
  /// cursor and not before its chunk_start, in frame order, and then tracks
  /// bit for bit what an uninterrupted run tracks.
  void remember_solved_pose(int frame, const Rigid3& world_from_rig, int num_views);
  /// The board's pose predicted for `frame` from the last two solved poses
  /// (constant velocity; the last pose alone when there is no earlier one
  /// within roi_max_age_frames). Meaningful after a solved frame.
  Rigid3 extrapolated_pose(int frame) const;

 private:
  Board board_;
  TrackOptions options_;
  std::vector<StaticView> views_;
  std::vector<FrameReader> readers_;  // parallel to views_
  std::vector<cv::Mat> images_;       // this frame's views, decoded into the last frame's buffers
  std::vector<BoardDetector> detectors_;  // one per view (parallel detection)
  Rigid3 board_from_rig_;
  Rigid3 rig_from_board_;
  int num_frames_ = 0;
  Rigid3 last_world_from_board_;
  int last_pose_frame_ = -1;
  Rigid3 prev_world_from_board_;  // the solved pose before last_world_from_board_
  int prev_pose_frame_ = -1;
  int last_num_views_ = 0;  // views used by the last solved frame
};

/// Detects the board in view v's image with detectors[v] (one detector per
/// view, so each is used by one thread only), on `threads` worker threads.
/// Empty images give empty observations.
std::vector<ViewObservations> detect_parallel(std::vector<BoardDetector>& detectors,
                                              const std::vector<cv::Mat>& images, int threads = 2,
                                              const std::vector<cv::Rect>* rois = nullptr);

/// The rig definition's board_from_rig for a session (identity without a rig file).
Rigid3 session_board_from_rig(const Session& session);

}  // namespace egocap::capture
