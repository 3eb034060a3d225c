#pragma once
// Capture ↔ store: how a session, its cameras, sequences and frames, and the
// rig poses of track-rig are recorded in the label store (storage/store.h).
// The CLI (cli/cmd_capture.cpp) only parses arguments and calls these.

#include <cstdint>
#include <string>
#include <vector>

#include "capture/rig_pose.h"
#include "capture/session.h"
#include "capture/track.h"
#include "core/image_circle.h"
#include "storage/shard.h"
#include "storage/store.h"

namespace egocap::capture {

/// A frame's pose as a store row: world_from_rig, RMS (NaN for interpolated
/// frames), uncertainty, covariance (solved frames only), views and corners used.
storage::RigPoseRow rig_pose_row(storage::FrameId frame, const FramePose& pose);

/// A stored row back as a FramePose (status, world_from_rig, world_from_board
/// = world_from_rig · rig_from_board, sigmas); `frame_index` is the sequence index.
FramePose frame_pose_from_row(const storage::RigPoseRow& row, int frame_index, const Rigid3& rig_from_board);

/// The image circle of fisheye camera `camera` (core/image_circle.h), measured
/// in up to `max_frames` of its frames spread evenly over every sequence with a
/// view of it (unreadable frames are skipped). Frames showing no black border
/// give no circle (`why` says so).
ImageCircleMeasurement measure_fisheye_image_circle(const Session& session, const std::string& camera,
                                                    int max_frames = 8);

struct IngestSummary {
  int cameras = 0;
  int sequences = 0;
  int64_t frames = 0;
  int64_t frame_images_missing = 0;
};

/// Records the session (manifest, subjects, cameras with their calibrations
/// and rig poses, sequences, frames and per-frame image status) in one
/// transaction. Missing image files are recorded, and logged per camera, not
/// fatal; a video view with fewer frames than the sequence's num_frames is an
/// InputError naming the file and both counts (nothing is stored). A
/// studio_calibration sequence is not stored (calibrate studio reads it).
/// Fisheye rig_from_camera: from the session's rig file, else
/// rig_from_board · board_from_camera from the camera's board_from_camera file.
/// A fisheye lens's field of view (what annotate bounds visibility by): its
/// file's valid range, capped by the manifest's field_of_view_deg when it
/// states a narrower lens; its image circle: the file's (calibrate fisheye
/// records the one its images showed), else measured in the camera's frames
/// (measure_fisheye_image_circle). Both are stored with the camera's model.
IngestSummary ingest_session(const Session& session, storage::Store& store);

struct TrackSummary {
  int frames = 0;
  int solved = 0;
  int single_view = 0;
  int interpolated = 0;
  int missing = 0;
  bool already_done = false;
};

/// track-rig for one ingested sequence: resumable (a store job with a frame
/// cursor, batches of 10 frames per transaction), unreadable frames recorded,
/// short gaps bridged (rig_pose.h bridge_gaps) once all frames are solved.
/// Progress: a core Progress bar (silenced by Progress::set_enabled(false)).
/// InputError when the sequence/cameras/frames are not ingested; JobError
/// (and the job marked failed) when no view ever sees the board.
/// With `shard` (storage/shard.h) only the shard's frames are tracked, under
/// the shard's job name, and nothing is bridged: the run on the merged store
/// bridges (and fails on a board never seen) for the whole sequence.
TrackSummary track_sequence_into_store(storage::Store& store, const Session& session, storage::SessionId session_id,
                                       const SessionSequence& sequence, const TrackOptions& options = {},
                                       const storage::ShardSlice* shard = nullptr);

/// Which ingested sequences track-rig solves: of every session in the store
/// (in store order), its capture and hand_eye sequences with static views
/// (in manifest order), narrowed by name where a name is given.
struct TrackRigSelection {
  std::string session;   ///< a session's name; empty: every session
  std::string sequence;  ///< a sequence's name; empty: every sequence of the kinds above
  const storage::ShardSlice* shard = nullptr;  ///< this process's shard of the frames; null: all
};

/// track_sequence_into_store for every selected sequence (the sessions'
/// manifests as ingest recorded them). InputError naming the store when it
/// holds no session, or when the selection matches no sequence.
std::vector<TrackSummary> track_rig(storage::Store& store, const TrackRigSelection& selection,
                                    const TrackOptions& options = {});

}  // namespace egocap::capture
