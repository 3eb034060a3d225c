#pragma once
// Measuring a fisheye lens's image circle (core/camera.h ImageCircle) in its
// frames: the disc of the sensor the lens lights. Calibration files do not
// carry it, and the field of view derived from a file's polynomials is often
// wider than the lens, so whoever needs it (calibrate fisheye, ingest) measures
// it here, in the frames the lens took.
//
// Method:
//   1. Lit mask: in each frame, a pixel is lit when its brightest channel
//      (8-bit units; 16-bit frames / 257) exceeds the frame's level,
//      max(black_level, relative_level × the median of the pixels above
//      black_level) — a real lens's rim fades over several pixels, and how far
//      its faint tail reaches depends on the scene's brightness (measured on a
//      real 640x480 lens's photos: 20 px further in a bright corner at level
//      12 than in a dark one) — and so are at least 5 of the 9 pixels of its
//      3x3 neighbourhood (sensor noise speckles the black); the mask is the
//      union over the frames (a scene dark near the rim in one frame is lit in
//      another).
//   2. Rim points: in every row, where the first run of `min_run_px` lit
//      pixels starts and where the last one ends, at the boundary between pixel
//      centres (x0 − 0.5, x1 + 0.5); the same down every column. A run touching
//      the image's border is not a rim (there the sensor ends, not the lens).
//   3. Circle: an algebraic least-squares fit (x² + y² + D x + E y + F = 0),
//      then Gauss–Newton on the geometric distances; points farther than
//      max(1 px, 3 × RMS) from the circle are dropped and the fit repeated
//      until none is.
// The result is empty, with `why` saying so, when the frames show no black
// border (fewer than min_rim_points rim points: the lens covers the sensor), or
// when the rim is not a circle (RMS above max_rms_px after the outliers).
// Pixels: OpenCV's (centre of the top-left pixel at (0, 0)).
// Measured (tests/core/image_circle_test.cpp): a drawn disc with noise and a
// dark scene at the rim comes back within 0.1 px in centre and radius. On the
// 12 calibration photos of a real 640x480 lens whose rim shows only in the
// image's corners, the circle moves by a few pixels with the levels chosen
// (centre (325.9, 255.9) / (333.1, 257.3), radius 339.2 / 342.4 px at level
// 20 / 30): a lens's rim is a fade, not an edge.

#include <optional>
#include <string>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "core/camera.h"

namespace egocap {

struct ImageCircleOptions {
  int black_level = 12;      ///< 8-bit levels: lit above this …
  double relative_level = 0.25;  ///< … and above this fraction of the median of the pixels above it
  int min_run_px = 3;        ///< lit pixels in a row that make a rim (an isolated hot pixel does not)
  int min_rim_points = 32;   ///< fewer: no black border seen
  double max_rms_px = 1.5;   ///< worse: the lit region is not a disc

  /// Throws InputError("<where>: <field> ...") for values out of range.
  void validate(const std::string& where) const;
};

struct ImageCircleMeasurement {
  std::optional<ImageCircle> circle;  ///< empty: no circle seen (see why)
  int frames = 0;                     ///< frames added to the lit mask
  int width = 0, height = 0;          ///< their size, pixels
  int rim_points = 0;                 ///< rim points the final fit used
  int rim_points_dropped = 0;         ///< rim points dropped as outliers
  double rms_px = 0;                  ///< RMS distance of the used rim points to the circle
  std::string why;                    ///< when circle is empty: why

  std::string brief() const;  ///< one line for logs
  nlohmann::json to_json() const;
};

/// Accumulates the lit mask frame by frame (frames are not kept), then fits.
class ImageCircleMeter {
 public:
  explicit ImageCircleMeter(ImageCircleOptions options = {});
  /// A frame of the lens: CV_8U or CV_16U with 1, 3 or 4 channels. InputError
  /// naming `where` when its size differs from the first frame's or its type is
  /// none of those.
  void add(const cv::Mat& frame, const std::string& where);
  int frames() const { return frames_; }
  ImageCircleMeasurement measure() const;

 private:
  ImageCircleOptions options_;
  cv::Mat lit_;        ///< CV_8U, 255 where lit in some frame
  cv::Mat frame_lit_;  ///< CV_8U, the frame being added: 1 where lit
  int frames_ = 0;
};

/// What a lens model says about a circle's rim: the angles from the optical
/// axis (radians) of its rays at 360 points around the rim (half a pixel
/// inside it: the outermost lit pixel centres), and how many of them have no
/// ray (beyond the model's valid field of view).
struct ImageCircleAngles {
  double min_rad = 0, max_rad = 0;  ///< over the rim points that have a ray (0 when none has)
  int beyond_valid_fov = 0;         ///< of 360
};
ImageCircleAngles image_circle_angles(const OCamCamera& cam, const ImageCircle& circle);

/// measure() of a meter fed `frames` (named `where` in errors).
ImageCircleMeasurement measure_image_circle(const std::vector<cv::Mat>& frames, const std::string& where,
                                            const ImageCircleOptions& options = {});

}  // namespace egocap
