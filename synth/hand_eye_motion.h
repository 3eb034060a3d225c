#pragma once
// The hand–eye calibration sequence's staging: where the calibration board
// lies and how the wearer's head moves while the fisheye cameras see it and
// the static ring sees the rig's board (synth/session_synth.cpp renders it).

#include "capture/board.h"
#include "core/geometry.h"
#include "synth/motion.h"
#include "tracker/body_model.h"

namespace egocap::synth {

/// Pose of the calibration board (board frame → world, metres): flat on the
/// floor in front of the wearer, printed side up.
Rigid3 hand_eye_world_from_calibration_board(const Board& calibration_board);

/// Head motion of the hand–eye sequence at time t_s (seconds): standing at
/// the origin facing +x, looking down at the floor board and around.
MotionSample hand_eye_motion(const tracker::BodyModel& body, double t_s);

}  // namespace egocap::synth
