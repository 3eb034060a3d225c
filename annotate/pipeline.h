#pragma once
// `egocap annotate`: for every capture sequence with mocap in the store, read
// the mocap, map it onto the 18 labels, sync it to the frames, project it into
// every fisheye camera with the rig trajectory, decide visibility, mirror the
// right camera onto the left, and write MocapJointRow + Label2dRow rows.
//
// Inputs (all from the store, written by `egocap ingest` / `egocap track-rig`):
//   SessionRow root_path + manifest (the sequence's "mocap": {file, format});
//   fisheye CameraRows with model JSON and rig_from_camera (hand-eye); a
//   fisheye camera without rig_from_camera is an InputError naming it;
//   FrameRows (timestamp_s) and RigPoseRows. AnnotateOptions::rig_file may supply
//   rig_from_camera for cameras the store has none for. A frame without a rig pose or with
//   status missing gets visibility 0 for every label; single_view carries
//   label_flags::kWeakRigPose, interpolated kInterpolatedRigPose.
// Resumable: one job per sequence and options ("annotate:<session>/<sequence>@<hash
// of the options>", params = the options); every batch of frames commits together with the job cursor, so
// a killed run resumes at the first uncommitted batch and a finished sequence
// is skipped. Progress: one Progress over all frames.
// Checks before any row is written (InputError, nothing written): the mocap's
// head near the rig in every frame (AnnotateOptions::max_head_to_rig_m; a few
// frames beyond it while the rest agree are left unlabelled, with a warning:
// max_rig_disagreement_fraction), and a
// girth fit whose silhouettes match the mocap at all (girth_fit.h kMismatch).
// Warnings: two labels the mapping puts on one point (mapping.h
// coincident_labels), two fisheye cameras with the same lens model, a girth
// fit rejected as not evidence (the default girth is used; the warning says how
// many labels the fit would have changed).
// Mirroring: the labels of camera `mirror_from` are stored again as derived rows
// for camera `mirror_to` (mirrored_from = mirror_from, kMirrored flag), through
// mirror_labels() with the source image's width. Defaults: the fisheye camera
// whose name contains "right" onto the one containing "left".

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include <nlohmann/json.hpp>

#include "annotate/occlusion.h"
#include "storage/shard.h"
#include "storage/store.h"

namespace egocap::annotate {

enum class MocapRegistrationUse { kAuto, kRequire, kIgnore };

struct AnnotateOptions {
  std::string mapping = "captury";  ///< built-in name or mapping .json path
  std::string units = "auto";       ///< mocap units (annotate/bvh.h)
  std::string axes = "y_up";        ///< world_from_mocap axes spec (annotate/labels.h)
  double mocap_offset_s = 0;        ///< t_mocap = t_video + offset
  /// A sequence's stored mocap registration (egocap register-mocap,
  /// annotate/mocap_registration.h) places its mocap instead of axes and
  /// mocap_offset_s: kAuto uses it where one is stored, kRequire refuses a
  /// sequence without one, kIgnore places every mocap by axes and offset. A
  /// registration made from another mocap file or with other units is refused.
  MocapRegistrationUse mocap_registration = MocapRegistrationUse::kAuto;
  /// The caller was given axes or mocap_offset_s explicitly (the CLI's flags):
  /// with kAuto and a stored registration that is a conflict (InputError), not
  /// a silent choice between them.
  bool placement_given = false;
  bool allow_partial_mocap = false; ///< frames outside the mocap get visibility 0 instead of an error
  /// The rig is worn on the head: in every frame with a rig pose, the mocap's
  /// head label must lie within this distance (metres) of the mean centre of
  /// the fisheye cameras, else the run is refused (InputError naming axes,
  /// units and offset: the mocap is not in the studio's frame). A head-mounted
  /// rig's cameras sit 0.1-0.35 m from the head's centre (the tracker's default
  /// mount: 0.15 m; the software studio's boom: about 0.3 m); the rest allows
  /// for mocap noise and a small sync error.
  /// 0 turns the check off. Not part of the job's options (it changes no label).
  double max_head_to_rig_m = 0.6;
  /// A few frames beyond that limit, when every other frame is within it, are
  /// not a misplaced mocap but a glitch of the rig pose or of the mocap in
  /// those frames (a single static view's wrong planar pose, a marker swap):
  /// up to this fraction of the frames with a rig pose (at least one frame)
  /// are left unlabelled (visibility 0, as a frame without rig pose), named in
  /// a warning and counted in AnnotateSummary::frames_rig_pose_rejected; more
  /// is the InputError above. 0: any frame beyond the limit refuses the run.
  double max_rig_disagreement_fraction = 0.05;
  bool occlusion = true;            ///< the body occlusion test (else visible = in image)
  OcclusionOptions occlusion_options;
  /// The subject's build for the occlusion body (OcclusionBody girth_scale).
  /// Given: used as is for every joint. Unset: fitted per sequence (one scale,
  /// then each segment's own: GirthFitOptions::segment_refine_range) to the fisheye silhouettes
  /// (girth_fit.h) when `silhouette_alpha` is set and fit_girth is on, from
  /// `girth_fit_frames` frames spread over the sequence (rig pose ok, mocap
  /// inside), every fisheye camera; else 1 (the model's proportions).
  std::optional<double> girth_scale;
  bool fit_girth = true;
  int girth_fit_frames = 4;
  /// The matte of a fisheye image (BGR 8-bit in, CV_32F alpha in [0, 1] out,
  /// same size): the green-screen key. Supplied by the caller (the CLI wires
  /// augment's chroma keyer), since annotate does not key images itself.
  std::function<cv::Mat(const cv::Mat& bgr8)> silhouette_alpha;
  bool mirror = true;
  std::string mirror_from;          ///< empty = auto ("right" in the name)
  std::string mirror_to;            ///< empty = auto ("left" in the name)
  /// A rig definition (schemas/rig.schema.json: {"cameras": [{"name", "rig_from_camera"}]})
  /// giving rig_from_camera for fisheye cameras whose store row has none (no hand-eye run).
  std::string rig_file;
  std::optional<std::string> session;   ///< only this session
  std::optional<std::string> sequence;  ///< only this sequence
  int batch_frames = 200;           ///< frames per transaction
  /// This process's shard of the frames (storage/shard.h); null: all. A
  /// shard labels its frames under its own job names; the girth fit, which
  /// reads frames across the sequence, runs in every shard that has frames
  /// of it, the same fit from the same store.
  const storage::ShardSlice* shard = nullptr;
  bool quiet = false;

  nlohmann::json to_json() const;
};

struct AnnotateSummary {
  int sequences = 0;        ///< sequences annotated in this run
  int sequences_skipped = 0;  ///< already done (job finished) or without mocap
  int64_t frames = 0;
  int64_t labels_written = 0;   ///< Label2dRows incl. mirrored
  int64_t visible = 0, occluded = 0, not_labelled = 0;  ///< original labels by visibility
  int64_t frames_without_rig_pose = 0;  ///< including frames_rig_pose_rejected
  /// Frames left unlabelled because the mocap's head was beyond max_head_to_rig_m
  /// of their rig pose while the rest of the sequence agreed (see AnnotateOptions).
  int64_t frames_rig_pose_rejected = 0;
  /// Girth scale used per annotated sequence ("<session>/<sequence>", scale, how: "given",
  /// "fitted to n fisheye silhouettes: ..., soft IoU x", "default: the fit ... was
  /// rejected (why); it would have changed the visibility of k of n labels" (a fit
  /// at a bound of its range or with a poor soft IoU, girth_fit.h), or "default").
  /// A fit whose silhouettes do not match the mocap at all is an InputError.
  struct Girth {
    std::string sequence;
    double scale = 1.0;
    JointGirths joints = uniform_girth(1.0);  ///< per joint, as the occlusion body used them
    std::string how;
    /// How well the silhouettes matched the fitted body (girth_fit.h), when a fit
    /// ran, accepted or not.
    std::optional<double> soft_iou;
  };
  std::vector<Girth> girths;
  std::string brief() const;
};

AnnotateSummary run_annotate(storage::Store& store, const AnnotateOptions& options);

}  // namespace egocap::annotate
