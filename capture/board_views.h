#pragma once
// The rig's board as the static cameras show it at one frame, detected again
// from the session's images for a check of a stored rig pose against them
// (egocap validate --static-images: validate/fault_checks.h rig_glitch). The
// cameras, board and board_from_rig are the session's, as track-rig takes
// them (the manifest ingest recorded); detection is track-rig's detector, in
// the region the given pose predicts (capture/track.h predict_board_roi), the
// whole image when that finds fewer than min_corners. A checkerboard's
// corners are instead refined from the given pose's prediction where they
// pass track-rig's guided-corner tests (capture/track.h guided_view_corners,
// as track-rig does for the views its detection misses), the other views
// detected in the predicted region only.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "capture/detect.h"
#include "capture/rig_pose.h"
#include "capture/session.h"
#include "core/geometry.h"
#include "storage/store.h"

namespace egocap::capture {

/// One static camera's view of the board at a frame.
struct StaticBoardCorners {
  StaticView view;                 ///< the camera (pinhole model, cam_from_world)
  std::vector<Vec3> points_in_rig; ///< the detected corners on the board, rig frame (metres)
  std::vector<Vec2> uv_px;         ///< where the image shows them
};

class StaticBoardObserver {
 public:
  /// Sequence `sequence` of the session; InputError as RigTracker's (a view
  /// without calibration, a non-pinhole camera, no static view).
  StaticBoardObserver(const Session& session, const std::string& sequence, DetectorOptions detector = {},
                      int min_corners = 4);
  /// The session of a stored sequence (its manifest as ingest recorded it).
  static StaticBoardObserver for_stored_sequence(const storage::Store& store, storage::SequenceId sequence,
                                                 DetectorOptions detector = {});
  ~StaticBoardObserver();
  StaticBoardObserver(StaticBoardObserver&&) noexcept;

  /// Every view that shows >= min_corners corners of the board at `frame`
  /// (views whose image is missing or unreadable are left out), searched
  /// near where `world_from_rig` puts the board; views on two threads.
  std::vector<StaticBoardCorners> observe(int frame, const std::optional<Rigid3>& world_from_rig, int threads = 2);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace egocap::capture
