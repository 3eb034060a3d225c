#pragma once
// egocap qc session: a recording session's pre-flight check on the studio
// floor, before anything is ingested (issue 19) — what a lab wants to know
// while the actor is still in the suit:
//   - the manifest reads (read_session: schema, references, files), and what
//     a valid manifest may still get wrong (session_warnings);
//   - every camera's calibration file reads, and its image size is its
//     frames' (a lens file of another resolution labels nothing);
//   - every frame of every view is present (a file per frame, or a video
//     long enough), and the sampled frames decode;
//   - per capture sequence, the rig's board seen by at least 2 static cameras
//     (what track-rig needs to solve a pose) in what fraction of the sampled
//     frames (every board_stride-th), and by each camera;
//   - per fisheye camera with a fisheye_calibration sequence, how much of its
//     lens's field of view the calibration board's corners cover: the image
//     circle (measured in those frames, else the model's, else the image's
//     inscribed circle) split into 6 rings of equal radius × 12 sectors; the
//     fraction of the 72 cells with a detected corner, of the outer two
//     rings' 24, and the largest corner radius over the circle's. OCamCalib's
//     polynomial is only as good as the rim the board reached.
// Problems (each a line naming the camera, sequence, frame or file) make the
// check fail; figures below the thresholds of PreflightOptions are problems.
// Pixels are OpenCV's.

#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace egocap::capture {

struct PreflightOptions {
  int board_stride = 10;               ///< capture frames checked for the board: every this-many-th
  int max_lens_frames = 40;            ///< fisheye calibration frames checked per camera (spread)
  int min_board_corners = 4;           ///< a static view with fewer corners does not see the board
  double min_two_view_fraction = 0.9;  ///< board seen by >= 2 static cameras in fewer sampled frames: a problem
  double min_lens_coverage = 0.5;      ///< fraction of the 72 cells: below, a problem
  int threads = 2;
  bool quiet = false;
  void validate() const;               ///< InputError naming the option out of range
};

struct ViewPreflight {
  std::string sequence, camera;
  bool fisheye = false;
  int frames = 0, present = 0;         ///< declared, and found (files / video length)
  std::vector<int> missing;            ///< the first missing frames (at most 10)
  int decoded = 0, undecodable = 0;    ///< of the sampled frames
  int width_px = 0, height_px = 0;     ///< of the first decoded frame
};

struct CameraFilePreflight {
  std::string camera, file;            ///< file empty: no calibration in the manifest
  bool fisheye = false;
  bool readable = false;
  int width_px = 0, height_px = 0;     ///< the model's image size
  std::string message;                 ///< why it does not read
};

struct BoardPreflight {
  std::string sequence;
  int frames_sampled = 0, frames_two_views = 0;
  std::vector<std::pair<std::string, int>> frames_per_camera;  ///< static camera, sampled frames it sees the board in
  std::vector<int> frames_under_two;                           ///< sampled frames seen by 0 or 1 camera (at most 20)
  double two_view_fraction() const { return frames_sampled ? static_cast<double>(frames_two_views) / frames_sampled : 0; }
};

struct LensPreflight {
  std::string camera, sequence;
  int frames_checked = 0, frames_with_board = 0, corners = 0;
  std::string circle_source;            ///< "measured", "lens file" or "image"
  double circle_radius_px = 0;
  double coverage = 0, outer_coverage = 0, max_radius_fraction = 0;
};

struct PreflightReport {
  std::string session;
  std::vector<CameraFilePreflight> camera_files;
  std::vector<ViewPreflight> views;
  std::vector<BoardPreflight> boards;
  std::vector<LensPreflight> lenses;
  std::vector<std::string> problems;
  bool ok() const { return problems.empty(); }
  nlohmann::json to_json() const;
  std::string text() const;            ///< the figures and the problems, a line each
};

/// Checks the session folder (or its session.json). InputError when the
/// manifest itself does not read (what read_session says); every other fault
/// is a problem in the report.
PreflightReport preflight_session(const std::filesystem::path& session, const PreflightOptions& options = {});

}  // namespace egocap::capture
