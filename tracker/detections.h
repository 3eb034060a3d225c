#pragma once
// 2D joint detections for E_detection (tracker/energy.h), per frame and
// fisheye camera — e.g. a trained network's heat-map maxima — read from
//
// JSON (schemas/detections.schema.json):
//   {"format": "egocap-detections", "version": 1,
//    "labels": ["head", "neck", ..., "left_foot"],      the 18 labels, core order
//    "frames": [{"frame": 0, "views": {"fisheye_left": [[u, v, confidence], ... 18 ...], ...}}, ...]}
//   a label the detector did not find has confidence 0 (its u, v are ignored);
// CSV, one detection per row, a header first:
//   frame,camera,label,u,v,confidence
//   0,fisheye_left,right_wrist,512.3,700.1,0.93
// Pixels are OpenCV's (x right, y down, the top-left pixel's centre at (0, 0))
// at the camera's full resolution; confidence in [0, 1]; frames are the
// sequence's frame indices (0-based).

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "tracker/energy.h"

namespace egocap::tracker {

struct DetectionSet {
  /// frame -> camera name -> detections (labels with confidence > 0)
  std::map<int, std::map<std::string, std::vector<Detection>>> frames;
  /// Detections of a frame for the given cameras, in that order (empty
  /// lists where the file has none).
  std::vector<std::vector<Detection>> for_frame(int frame, const std::vector<std::string>& cameras) const;
};

/// Reads a .json or .csv detection file. Throws InputError naming the file and
/// the frame, row or field at fault: a label list that is not the 18 labels, a
/// view with other than 18 entries, an unknown label, a confidence outside
/// [0, 1], a non-finite or negative pixel, a duplicate entry.
DetectionSet read_detections(const std::filesystem::path& path);

/// Checks a set against a sequence: every frame in [0, num_frames), every
/// camera one of `cameras`. Throws InputError naming the file, frame, camera.
void check_detections(const DetectionSet& set, const std::filesystem::path& path, int num_frames,
                      const std::vector<std::string>& cameras);

}  // namespace egocap::tracker
