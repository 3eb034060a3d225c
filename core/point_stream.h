#pragma once
// Text streams of points for shell use (`egocap camera project/unproject`).
//   project:   lines "X Y Z" (metres, camera frame) -> "u v" (pixels), or
//              "nan nan" when the model refuses the point (behind the camera,
//              outside the model's valid field of view, the camera centre
//              (0, 0, 0) itself, a non-finite coordinate).
//   unproject: lines "u v" (pixels) -> unit rays "X Y Z", or "nan nan nan"
//              outside the valid field of view.
// Blank lines and lines starting with '#' are copied through unchanged.
// A malformed line is an InputError naming `source` and the line number.

#include <cstdint>
#include <istream>
#include <ostream>
#include <string>

#include "core/camera.h"

namespace egocap {

struct PointStreamStats {
  int64_t points = 0;     ///< data lines read
  int64_t invalid = 0;    ///< of which not visible / not unprojectable
};

PointStreamStats project_point_stream(const CameraModel& cam, std::istream& in, std::ostream& out,
                                      const std::string& source = "stdin");
PointStreamStats unproject_pixel_stream(const CameraModel& cam, std::istream& in, std::ostream& out,
                                        const std::string& source = "stdin");

}  // namespace egocap
