#pragma once
// A session manifest from a folder of recordings (`egocap session init`).
//
// A lab has video files (or image folders), calibration takes and a mocap
// export, not a session.json. Laid out as below, the folder says everything a
// manifest needs but the frame rate of image sequences (stated by an option):
//
//   DIR/
//     boards/rig_board.json           the board on the head rig (required)
//     boards/calib_board.json         the board of the fisheye and hand-eye takes
//     boards/studio_board.json        the board of the studio calibration take
//     sequences/<take>/static/<camera>.mp4         an outside-in camera: a video
//     sequences/<take>/static/<camera>/000000.png  ... or numbered stills
//     sequences/<take>/fisheye/<camera>.mp4        a head-mounted camera (same two forms)
//     sequences/<take>/mocap.bvh | mocap.csv       the take's mocap export
//     sequences/<take>/board.json                  (optional) this take's own board
//     calibration/static/[calibrated/]<camera>.yml|.yaml|.xml|.json   (once the studio is calibrated)
//     calibration/fisheye/<camera>.txt|.json                          (once the lenses are calibrated)
//     calibration/rig/[calibrated/]rig.json                           (once the rig is calibrated)
// (calibrated/: where calibrate studio and calibrate rig write by default; it wins.)
//
// A take's kind is its name's: studio_calibration*, fisheye_calibration*,
// hand_eye* are calibration takes; every other take is a capture. Videos are any
// extension OpenCV's backends open (.mp4 .mov .avi .mkv); stills are named by
// their frame index, all with the same number of digits and extension (.png
// .jpg .jpeg .tif .tiff .bmp). This is the layout `egocap synth` writes.
//
// What the folder lacks (an uncalibrated camera, a capture take without
// mocap, a camera missing from a take, videos of unequal length) is not an
// error: the manifest is written without it and each gap is reported with the
// command or file that fills it. What makes a manifest impossible (no board
// file, no take, a video that does not open, stills with no frame rate) is an
// InputError naming the file.

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "capture/session.h"

namespace egocap::capture {

struct SessionInitOptions {
  std::string name;             ///< the session's name; empty: the folder's name
  std::string subject = "s01";  ///< the wearer: every take's subject
  std::string split = "train";  ///< the subject's split: "train" or "validation"
  /// Frames per second of takes recorded as stills (a video states its own).
  std::optional<double> frame_rate_hz;
  /// The head-mounted lenses' full field of view, degrees, as their maker
  /// states it (SessionFisheyeCamera::field_of_view_deg); none when unset.
  std::optional<double> fisheye_field_of_view_deg;

  /// InputError naming the option when a value is out of range.
  void validate() const;
};

struct SessionInit {
  Session session;  ///< root = the folder; paths absolute (session_to_json makes them relative)
  /// What is still missing before the chain runs, one line each, with the
  /// command or file that supplies it (empty: ready to ingest).
  std::vector<std::string> missing;
  /// What was found, one line per take (its kind, frames, cameras, mocap).
  std::vector<std::string> found;
};

/// The manifest the folder `dir` holds by the layout above (nothing is written).
SessionInit init_session(const std::filesystem::path& dir, const SessionInitOptions& options);

}  // namespace egocap::capture
