#pragma once
// The hand–eye calibration sequence's staging: where the calibration board
// lies and how the wearer's head moves while the fisheye cameras see it and
// the static ring sees the rig's board (synth/session_synth.cpp renders it).
//
// Constraints the staging meets (checked from the geometry with
// transmittance() for seeds 1-3, both boards, 16 frames, and on the rendered
// sessions' truth/hand_eye/board_corners.json; the rendered consequences are
// tested by tests/capture/calibrate_rig_test.cpp and synth_e2e_test.cpp):
//  - the rig board (mounted above and behind the head, facing up and back at
//    45°) keeps facing the static ring: the head pitch stays within
//    −12°..+17°, so the board's normal stays 28°–57° above the horizontal
//    backward direction (the ring sees it from 0–15° elevation); pitched
//    15–48° down, as before, the board faced the ceiling and the ring saw it
//    at grazing angles;
//  - both fisheyes (optical axes down, ≈ 180° field of view) see the whole
//    calibration board, which lies on a table-height stand 0.45 m in front of
//    the lenses (≈ 0.8 m away: AprilTag bits of ≈ 3 px; on the floor, 1.7 m
//    away, they were ≈ 1.4 px);
//  - rotation diversity for a well-conditioned hand–eye: yaw ±31°, pitch
//    −12°..+17°, roll ±17°, on incommensurate periods (every 12-frame prefix
//    of the sequence, sampled at 0.133 s, spans the three axes);
//  - arm occlusion: the right arm goes up over and behind the head for
//    t ∈ [0.5, 1.3] s (frames ≈ 4–9), hiding part of the rig board from some
//    static views (truth board_corners.json visibility 1).

#include "capture/board.h"
#include "core/geometry.h"
#include "synth/motion.h"
#include "tracker/body_model.h"

namespace egocap::synth {

/// Height of the calibration board's stand above the floor (metres).
inline constexpr double kHandEyeBoardHeightM = 0.90;

/// Pose of the calibration board (board frame → world, metres): horizontal,
/// printed side up, on a stand kHandEyeBoardHeightM high in front of the
/// wearer (centre at x = 0.65 m).
Rigid3 hand_eye_world_from_calibration_board(const capture::Board& calibration_board);

/// Head motion of the hand–eye sequence at time t_s (seconds): standing at
/// the origin facing +x, looking around near level (see the constraints above).
MotionSample hand_eye_motion(const tracker::BodyModel& body, double t_s);

/// The right arm's raise in [0, 1] at time t_s (1: hand over and behind the head).
double hand_eye_arm_raise(double t_s);

}  // namespace egocap::synth
