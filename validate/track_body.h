#pragma once
// egocap track-body: the bundled tracker (tracker/tracker.h) run over a
// stored sequence's fisheye frames, its poses stored beside the labels.
//
// What it takes from the store (after ingest, track-rig and annotate):
//   - the fisheye cameras' models and rig_from_camera (hand-eye);
//   - each frame's fisheye images (the session's files) and rig pose;
//   - annotate's mocap joints (mocap_joints, source "mocap:…"): the subject's
//     bone lengths (tracker/inverse_kinematics.h shape_from_labels) and the
//     head frame the skeleton hangs from. One frame of the rig is the mount:
//     the body is fitted to each frame's mocap labels in the rig frame, and
//     the mount is the mean of those head frames (rotation averaged on the
//     quaternions, translation averaged); `--init mocap` also starts every
//     frame from the mocap's pose (the fit with the mount held).
//   Without mocap there is no head frame yet (a studio's mount calibration is
//   the blind chain's, issue 20): the command refuses.
// Personalisation: the bone lengths above; the garment colours from the
// first usable frame — the body is rendered at the mocap's pose and each
// garment takes the median colour of the image where it is opaque (α ≥ 0.9)
// and dominant; the backdrop's colour (for the composite colour term and the
// backdrop layer) as the median of what `backdrop_alpha` calls background.
// Gaussian sizes keep the model's (annotate's girth fit is not stored).
//
// Results: one storage::BodyPoseRow per tracked frame (source "tracker"), one
// with the same frame's energy at the annotation's pose (source "annotation":
// the mocap's pose, fitted with the mount held, not optimised; iterations 0)
// and the 18 labels of the solved pose in mocap_joints (source "tracker", world
// frame), written per frame in one transaction each. Resumable: frames whose
// row was made with the same settings are skipped; `--init previous` takes
// its start and E_smooth's previous poses from the stored rows, so a resumed
// run gives what an uninterrupted one gives. Frames without a usable rig pose,
// an image of a fisheye camera or mocap are skipped and counted.
// Bad input — no fisheye camera, a camera without rig_from_camera, a
// detection file that does not fit the sequence — is an InputError before
// anything is written.

#include <filesystem>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>

#include <opencv2/core.hpp>

#include "storage/shard.h"
#include "storage/store.h"
#include "tracker/tracker.h"

namespace egocap::validate {

enum class BodyInit { kPrevious, kMocap };

struct TrackBodyOptions {
  std::optional<std::string> session, sequence;    ///< only these (default: every capture sequence)
  std::optional<std::filesystem::path> detections;  ///< tracker/detections.h file (JSON or CSV)
  BodyInit init = BodyInit::kPrevious;
  /// A check of the tracker's basin on the lab's own footage: each start taken
  /// from the mocap (a sequence's first frame, or every frame with kMocap) is
  /// moved by a uniform draw in ±init_jitter_rad on every pose parameter
  /// (clamped to the limits), seeded by init_jitter_seed and the frame index.
  /// 0: the mocap's pose as it is.
  double init_jitter_rad = 0.0;
  std::uint64_t init_jitter_seed = 1;
  tracker::TrackerOptions tracker;                  ///< energy, solver, iterations, stochastic
  /// Green-screen matte of a fisheye image (BGR 8-bit in, CV_32F alpha in
  /// [0, 1] out), for the backdrop's colour; empty: no backdrop colour (the
  /// paper's colour term without the backdrop layer).
  std::function<cv::Mat(const cv::Mat&)> backdrop_alpha;
  /// The previous poses (the start with kPrevious, E_smooth's) are dropped at
  /// every frame whose index is a multiple of this (0: never): a chunk starts
  /// as a sequence does, so that a shard (storage/shard.h, chunks of this
  /// many frames) tracks what one process tracks.
  int restart_every_frames = 100;
  /// This process's shard of the frames; null: all. The personalisation still
  /// comes from the sequence's first usable frame, in every shard.
  const storage::ShardSlice* shard = nullptr;
  bool quiet = false;
};

struct TrackBodySummary {
  int sequences = 0;
  int frames_tracked = 0, frames_resumed = 0, frames_skipped = 0;
  int converged = 0;
  double seconds_per_frame = 0;  ///< mean solve time of the tracked frames
  std::string brief() const;
};

TrackBodySummary run_track_body(storage::Store& store, const TrackBodyOptions& options);

}  // namespace egocap::validate
