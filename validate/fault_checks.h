#pragma once
// Named faults a labelled sequence shows without re-reading its images: the
// evidence is what track-rig and annotate stored — the rig's pose per frame
// (studio world, metres) and the 18 mocap label points annotate placed at each
// frame (studio world, metres, after its clock offset and world placement) —
// and where the two fisheye cameras sit on the rig.
//
// Each check has its own statistic, threshold and reason (FrameVerdict):
//   mocap_offset     the labels' head trajectory against the rig's: the rig is
//                    worn on the head, so the mocap head is a fixed point p of
//                    the rig frame at the right clock. δ minimises
//                    Σ_i ρ(|h_i − world_from_rig(t_i − δ) · p|) over δ and p
//                    (h_i: the head label at frame i; the rig interpolated
//                    between its ok poses, the cubic through 4 for translation,
//                    slerp for rotation: the precise trajectory is the one
//                    interpolated; ρ Huber; p in closed form per δ), searched
//                    on a grid of a twentieth of a frame over ± max_offset_frames,
//                    then a parabola through the profile's minimum. Labels
//                    made with clock offset o, of a mocap whose true offset is
//                    o*, show δ = o* − o: annotate with o + δ fixes them.
//                    σ_δ from the profile's curvature (2 s² / C''). Flagged (every
//                    frame) when |δ| ≥ offset_flag_frames and |δ| > 3 σ_δ.
//   rig_glitch       a frame's rig pose against its neighbours' motion: a cubic
//                    in time fitted to the ± glitch_half_window frames around it
//                    (itself left out), translation and rotation (as rotation
//                    vectors about the frame's nearest neighbour) predicted at
//                    its time; and against the mocap: the head label's distance
//                    from its point on the rig (p at the clock check's δ). The
//                    worst frame above threshold is flagged and dropped from
//                    every other frame's neighbours, and the rest are scored
//                    again, so one glitch does not flag its neighbours.
//                    Thresholds: 6 mm / 0.3° off the neighbours (synth's walk
//                    has velocity kinks: its TRUE head trajectory is up to 5.6 mm
//                    off its own cubic, rotation 0.08°), and max(3 mm, 6 × the
//                    median head residual) off the mocap — the sharper test when
//                    the mocap is precise (0.5 mm RMS noise-free), none under a
//                    marker-less system's 1.5 cm noise; and, when the static
//                    views were read (FrameEvidence::static_views), against the
//                    images: the pose's reprojection RMS over each view's board
//                    corners, the median over the views (one view's misdetected
//                    corners do not count; a view above 5 px is a misdetection
//                    and left out), above max(0.4 px, 5 × the sequence's
//                    median) — a pose that is not the one the images give,
//                    whatever the mocap.
//   left_right_swap  the labels' left side against the rig's: with L the
//                    direction from the right fisheye camera to the left one,
//                    (left − right label) · L for shoulders, elbows, hips and
//                    knees; a pair at < −swap_margin_m is on the wrong side (a
//                    mapping or mocap with left and right exchanged).
//   tracker_agreement (per fisheye camera, where track-body ran) the mean
//                    distance in the image between each label (the mocap point
//                    annotate placed, projected) and the tracker's joint
//                    (projected), over the labels inside the image, the head
//                    left out; flagged above max(3 % of the image height,
//                    3 × the sequence's median): the images and the labels
//                    disagree.
//   mocap_joint      per label: far (more than far_from_head_m from the head
//                    label, or its bone's length off its median by more than
//                    max(bone_change_m, bone_change_fraction × median): a
//                    zeroed or lost joint), frozen (unchanged to
//                    frozen_epsilon_m for ≥ 2 frames while its bone's other end
//                    moves more than frozen_motion_m), or a spike (its distance
//                    from the cubic through its ± 4 neighbours above
//                    spike_min_m and spike_sigmas × that label's median
//                    residual over the sequence; the cubic a trimmed fit, the
//                    best of every subset leaving out up to 3 neighbours, so a
//                    fault of a few frames does not bend its clean
//                    neighbours' fits).
//   label_visibility (per fisheye camera, where track-body ran) each label's
//                    stored visibility against the tracker's body (the model's
//                    Gaussians on the mocap's bone lengths, as track-body
//                    solves with) at two poses: the tracker's (fitted to the
//                    images, so independent of annotate's occlusion body) and
//                    the annotation's (fitted to the labels, the head frame
//                    held; track-body stores both). τ is the optical depth of
//                    the OTHER body parts on the ray from the camera to the
//                    label's point on that body (its two segments left out,
//                    the rule annotate and synth's truth use). A label marked
//                    visible with τ > visibility_hidden_depth at both poses
//                    (behind another part), or marked occluded with
//                    τ < visibility_clear_depth at both (nothing in front), is
//                    contradicted; a view with any is flagged. Both poses must
//                    agree so that neither a limb the tracker lost (its feet
//                    at 128×128: a clean seed 1 walk put 176 visible ankles
//                    and feet behind another part at the tracker's pose
//                    alone) nor a label at the silhouette's edge decides.
//                    The edge is where the body's build decides, and this
//                    body has the model's girth, not the subject's (annotate
//                    fits 1.077 on synth seed 1's subject, 0.884 on seed 2's
//                    surface body): the bands are set so that neither clean
//                    sequence has a label beyond them at both poses (20400
//                    labels, 0), T < 0.1 for a label marked visible, T > 0.8
//                    for one marked occluded. A single label turned is
//                    therefore found only where the body leaves no doubt
//                    (seed 1: 90 % of visible labels lie beyond the band, 34 %
//                    of occluded ones; seed 2's surface body 73 % and 58 %);
//                    a systematic fault (annotate without its occlusion test)
//                    shows in nearly every frame. Without the annotation's
//                    pose (an older track-body), the tracker's alone.
// Frames without an ok rig pose or without mocap labels are not scored.

#include <array>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/geometry.h"
#include "core/skeleton.h"
#include "tracker/body_model.h"

namespace egocap::validate {

/// A static camera's view of the rig's board at a frame, detected again from
/// its image (validate --static-images; capture/board_views.h): the corners,
/// each with its place on the rig.
struct StaticBoardView {
  std::string camera;
  CameraModel model;
  Rigid3 cam_from_world;
  std::vector<Vec3> points_in_rig;   ///< metres, rig frame
  std::vector<Vec2> uv_px;           ///< the detected corners
};

/// One frame of a sequence as the checks see it.
struct FrameEvidence {
  int64_t index = 0;                             ///< frame number in the sequence
  double t_s = 0;                                ///< video time, seconds
  std::optional<Rigid3> world_from_rig;          ///< ok or single-view rig poses (studio world, metres)
  bool weak_rig_pose = false;                    ///< single-view: scored by rig_glitch, never a neighbour or clock evidence
  std::optional<std::array<Vec3, kNumLabels>> labels_in_world;  ///< annotate's mocap labels (metres)
  /// The bundled tracker's joints (egocap track-body, source "tracker"), when it ran.
  std::optional<std::array<Vec3, kNumLabels>> tracker_in_world;
  /// The tracker's solved pose (track-body's body_poses row, source
  /// "tracker"), when it ran: the 37 parameters of tracker/body_model.h and the
  /// skeleton's head frame in the rig frame.
  std::optional<tracker::Pose> tracker_pose;
  /// The same body fitted to this frame's mocap labels (the head frame held:
  /// track-body's row of source "annotation").
  std::optional<tracker::Pose> annotation_pose;
  Rigid3 rig_from_head;  ///< with tracker_pose: the skeleton's head frame in the rig frame (metres)
  /// The stored visibility of each fisheye view's original labels, in
  /// SequenceEvidence::fisheyes order (empty: not read; a view without labels
  /// at this frame: every label kNotLabelled).
  std::vector<std::array<Visibility, kNumLabels>> label_visibility;
  /// The static views' board corners (empty unless read: static_views_read).
  std::vector<StaticBoardView> static_views;
  bool static_views_read = false;
};

/// A fisheye camera as the tracker-agreement check projects into it.
struct FisheyeView {
  std::string name;
  CameraModel model;
  Rigid3 rig_from_camera;
};

struct SequenceEvidence {
  std::string name;                 ///< for messages ("session/walk")
  double frame_rate_hz = 30;
  Vec3 left_camera_in_rig = Vec3::Zero();   ///< fisheye camera centres in the rig frame (metres)
  Vec3 right_camera_in_rig = Vec3::Zero();
  std::vector<FisheyeView> fisheyes;        ///< for tracker_agreement (none: not checked)
  std::vector<FrameEvidence> frames;        ///< by index
};

struct FaultCheckOptions {
  double max_offset_frames = 4;     ///< the offset search's range, ± frames
  double offset_flag_frames = 0.5;  ///< |δ| at or above this is reported as a clock fault
  double huber_m = 0.05;            ///< the offset fit's Huber scale (mocap noise stays quadratic)
  int glitch_half_window = 3;       ///< neighbours each side for the rig's local cubic
  /// Rig glitch thresholds (any flags): off the neighbours' motion in
  /// translation and rotation, and off the mocap head's point on the rig.
  double glitch_min_mm = 6.0;
  double glitch_min_deg = 0.3;
  double glitch_head_min_mm = 3.0;  ///< raised to glitch_head_sigmas × the sequence's median head residual
  double glitch_head_sigmas = 6.0;
  /// With the static views read: the pose's reprojection RMS over the board
  /// corners they show, above max(this, rig_reprojection_sigmas × the
  /// sequence's median RMS), is a glitch. Measured on a clean 300-frame
  /// 1280x1024 session (seed 1): median 0.08 px, p99 0.16, at most 0.19 px.
  double rig_reprojection_min_px = 0.4;
  double rig_reprojection_sigmas = 5.0;
  /// A view whose RMS at the stored pose is above this is a misdetection
  /// (another board's corners, the grid numbered the other way), not evidence.
  double rig_reprojection_max_view_px = 5.0;
  double swap_margin_m = 0.03;
  double far_from_head_m = 2.5;
  /// A bone (label to the label its bone hangs from) longer or shorter than its
  /// median over the sequence by more than max(bone_change_m, bone_change_fraction × median).
  double bone_change_m = 0.1;
  double bone_change_fraction = 0.3;
  double frozen_epsilon_m = 1e-5;
  double frozen_motion_m = 0.005;
  double spike_min_m = 0.06;
  double spike_sigmas = 5;  ///< × the label's median residual over the sequence
  /// tracker_agreement: a view whose mean label-to-tracker distance exceeds
  /// max(this fraction of the image height, tracker_sigmas × the sequence's median).
  double tracker_min_fraction = 0.03;
  double tracker_sigmas = 3;
  /// label_visibility: optical depth of the other body parts in front of a
  /// label, the tracker's body at both poses. Marked visible above
  /// hidden_depth (T < 0.1), or marked occluded below clear_depth (T > 0.8):
  /// contradicted. On the two clean 300-frame walks (see top) no label lies
  /// beyond either; T < 0.2 would take 33 visible ones of the surface body,
  /// T > 0.7 seven occluded ones of seed 1.
  double visibility_hidden_depth = 2.3;
  double visibility_clear_depth = 0.22;
  void validate(const std::string& where = "validate") const;
  nlohmann::json to_json() const;
};

/// The clock check of a sequence.
struct OffsetEstimate {
  bool estimated = false;           ///< false: too few frames with both rig and mocap (reason says)
  double offset_s = 0;              ///< δ: add to annotate's offset (see top)
  double sigma_s = NAN;
  Vec3 head_in_rig_m = Vec3::Zero();
  double rms_m = 0;                 ///< head residual RMS at δ
  int frames = 0;
  bool flagged = false;
  std::string reason;
};

/// One check's verdict on one frame.
struct FrameVerdict {
  int64_t index = 0;
  std::string check;                ///< "mocap_offset", "rig_glitch", "left_right_swap", "mocap_joint" (+ validate.h's image checks)
  double value = NAN;               ///< the statistic, in the unit the check states (brief())
  bool flagged = false;
  std::string message;              ///< the reason when flagged, else the figures
  std::string camera;               ///< the camera a per-view check is about; empty for the frame's
};

struct FaultReport {
  OffsetEstimate offset;
  std::vector<FrameVerdict> verdicts;  ///< by frame index, then check
  /// mocap_joint's spike threshold per label, metres (NaN: too few frames to score).
  std::array<double, kNumLabels> spike_threshold_m{};
  int frames_scored = 0, frames_flagged = 0;
  /// Orders the verdicts by frame then check and counts frames_scored /
  /// frames_flagged from them (after verdicts are added).
  void tally();
  std::string brief() const;
};

/// The image check (validate.h "labels_on_body"): of the labelled points of one
/// view (pixels; NaN ones skipped), the fraction that fall on the body in its
/// green-screen matte — α ≥ 0.5 somewhere within `radius_px` — and how many
/// were inside the image. A label is a joint centre, inside its own limb, so
/// in the right image nearly all are on the body, visible or occluded alike.
struct OnBody {
  int labels = 0;   ///< labelled points inside the image
  int on_body = 0;
  double fraction() const { return labels > 0 ? static_cast<double>(on_body) / labels : NAN; }
};
OnBody labels_on_body(const cv::Mat& alpha, const std::vector<Vec2>& uv_px, int radius_px);

/// The lens check (validate.h "fisheye_lens"): a fisheye lens lights a disc of
/// the sensor centred (to a fraction of a pixel in synth; within a few pixels
/// on a real lens) on its distortion centre, and two lenses, even of one make,
/// differ by pixels there. Per camera, the image circle measured in its own
/// frames (core/image_circle.h) against the centre of its lens file (`own_px`)
/// and of the other camera's (`crossed_px`). Flagged (both cameras):
///   - the two lens files are one (the same polynomials and centre: one
///     camera's calibration given to both);
///   - exchanged: each camera's circle nearer the other's lens by more than
///     `margin_px` (the lens files, or the image folders, exchanged);
/// and one camera alone when its circle is `max_own_px` from its lens's
/// centre (a lens file of some other lens). A camera whose circle was not
/// measured (no black border) is not scored.
struct LensCheck {
  double own_px = NAN, crossed_px = NAN;
  bool flagged = false;
  std::string message;
};
struct LensEvidence {
  std::string camera;
  CameraModel model;
  std::optional<Vec2> circle_centre_px;   ///< measured in the camera's frames
};
std::array<LensCheck, 2> check_lens_files(const LensEvidence& left, const LensEvidence& right, double margin_px = 1.0,
                                          double max_own_px = 8.0);

/// The visibility check (see top; label_visibility.cpp): one verdict per
/// fisheye view of every frame with a rig pose, the tracker's pose and stored
/// visibilities; value: the number of contradicted labels.
void check_label_visibility(const SequenceEvidence& sequence, const FaultCheckOptions& options,
                            std::vector<FrameVerdict>& out);

/// Runs every check on one sequence. InputError when options are out of range.
FaultReport check_faults(const SequenceEvidence& sequence, const FaultCheckOptions& options = {});

/// The clock check alone (see top).
OffsetEstimate estimate_mocap_offset(const SequenceEvidence& sequence, const FaultCheckOptions& options = {});

}  // namespace egocap::validate
