#pragma once
// What the actor does: a smooth function of time giving the head's pose in
// the studio (world_from_head, the body's root) and the 37 pose parameters.
//
// Built-in motions (t in seconds, any t, also negative: the mocap clock
// starts before the video):
//   walk     walks a closed loop (an ellipse 1.4 m × 1.0 m around the volume
//            centre, 12 s per lap) facing the walking direction: hip/knee/ankle
//            gait cycle at 0.9 Hz, counter-swinging arms, slight torso twist
//            and head bob.
//   gesture  stands near the centre turning slowly (one full turn in 16 s, so
//            every static camera sees the rig's board), waves the right hand
//            up over the head and behind it (the hand passes in front of the
//            board for the cameras behind the actor), reaches forward with the
//            left hand, nods.
//   crouch   squats down and up (hips, knees, ankles, torso lean; arms forward
//            for balance), 4 s per cycle, turning slowly.
// Every pose is clamped to the model's limits (tracker::clamp_to_limits) and
// the head height is set so that the lowest foot point touches the floor
// (world z = 0): the feet never sink into the floor or hover.

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/geometry.h"
#include "tracker/body_model.h"

namespace egocap::synth {

struct MotionSample {
  Rigid3 world_from_head;
  tracker::Pose pose;
};

/// A motion: t (seconds) -> sample. Must be deterministic and thread-safe.
using Motion = std::function<MotionSample(double t_s)>;

/// Names of the built-in motions ("walk", "gesture", "crouch").
const std::vector<std::string>& builtin_motion_names();
/// A built-in motion for this body (its proportions set the floor contact).
/// InputError for an unknown name.
Motion make_builtin_motion(const std::string& name, const tracker::BodyModel& body);

/// Label points observed over time (e.g. a mocap file mapped onto the 18
/// labels by the CLI with annotate's mapping): for each time, the world
/// positions (metres, studio frame, z up) of the labels whose flag is set.
struct LabelTrack {
  std::vector<double> times_s;                             ///< ascending
  std::vector<std::array<Vec3, kNumLabels>> positions_m;   ///< per time
  std::array<bool, kNumLabels> observed{};                 ///< which labels the source has
};

/// A motion that follows a label track: per sample time, inverse kinematics
/// (Levenberg–Marquardt on the 6 root + 37 pose parameters, numeric Jacobian,
/// a small pull towards the rest pose of 0.02 m/rad, limits enforced by
/// clamping) fits the body's labels to the observed ones; times between
/// samples are interpolated (slerp/lerp of the root, lerp of the parameters).
/// Times outside the track hold its first/last sample. `rms_m` (if given)
/// receives the fit's RMS label residual over all samples (it includes the
/// difference between the source's proportions and the body's).
Motion make_tracked_motion(const LabelTrack& track, const tracker::BodyModel& body, double* rms_m = nullptr);

/// Head height above the floor (m) at which the pose's lowest foot label
/// touches z = 0 when the head frame is upright with this rotation.
double floor_contact_head_height(const tracker::BodyModel& body, const Eigen::Quaterniond& world_from_head_rotation,
                                 const tracker::Pose& pose);

}  // namespace egocap::synth
