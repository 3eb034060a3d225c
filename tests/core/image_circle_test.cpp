// Measuring a fisheye lens's image circle (core/image_circle.h) on drawn
// frames whose circle is known exactly: a pixel is lit when its centre lies
// inside the disc, so the rim lies between the last dark and the first lit
// pixel centre, as the measurement assumes.

#include <cmath>
#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/camera_io.h"
#include "core/error.h"
#include "core/image_circle.h"
#include "test_support.h"

namespace egocap {
namespace {

/// A frame of a lens with `truth` as its circle: a grey-green scene with
/// sensor noise inside, black (noise clipped at 0) outside; `dark_arc` darkens
/// the scene below the black level on the right third of the rim (a dark
/// object next to the rim in that frame).
cv::Mat lens_frame(cv::Size size, const ImageCircle& truth, uint32_t seed, bool dark_arc = false) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, 2.0);
  cv::Mat out(size, CV_8UC3);
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x) {
      const Vec2 p(x, y);
      cv::Vec3b& px = out.at<cv::Vec3b>(y, x);
      if (!truth.contains(p)) {
        const int v = std::clamp(static_cast<int>(std::lround(std::abs(noise(rng)))), 0, 255);
        px = cv::Vec3b(v, v, v);
        continue;
      }
      const double r = (p - truth.centre_px).norm() / truth.radius_px;
      double level = 150 - 90 * r * r;  // lens fall-off towards the rim
      if (dark_arc && x > truth.centre_px.x() + 0.5 * truth.radius_px && r > 0.8) level = 4;
      for (int c = 0; c < 3; ++c)
        px[c] = cv::saturate_cast<uchar>(level * (c == 1 ? 1.2 : 0.8) + noise(rng));
    }
  return out;
}

TEST(ImageCircle, MeasuresADrawnCircleToATenthOfAPixel) {
  const ImageCircle truth{Vec2(322.3, 251.6), 231.4};
  // Frame 0 has a dark object at the right rim; frame 1 lights it.
  const std::vector<cv::Mat> frames = {lens_frame({640, 512}, truth, 1, true), lens_frame({640, 512}, truth, 2)};
  const ImageCircleMeasurement m = measure_image_circle(frames, "drawn frames");
  ASSERT_TRUE(m.circle) << m.why;
  // Rim points are quantised to half-pixel boundaries (±0.5 px each); over
  // ~1800 of them the fit's error is measured at < 0.05 px.
  EXPECT_NEAR(m.circle->centre_px.x(), truth.centre_px.x(), 0.1);
  EXPECT_NEAR(m.circle->centre_px.y(), truth.centre_px.y(), 0.1);
  EXPECT_NEAR(m.circle->radius_px, truth.radius_px, 0.1);
  EXPECT_EQ(m.frames, 2);
  EXPECT_GT(m.rim_points, 1500);
  EXPECT_LT(m.rms_px, 0.5);

  // The dark object alone moves the rim inwards on that arc: the outliers are
  // dropped and the circle still comes back within a pixel.
  const ImageCircleMeasurement one = measure_image_circle({frames[0]}, "one frame");
  ASSERT_TRUE(one.circle) << one.why;
  EXPECT_GT(one.rim_points_dropped, 50);
  EXPECT_NEAR(one.circle->radius_px, truth.radius_px, 1.0);
  EXPECT_NEAR(one.circle->centre_px.x(), truth.centre_px.x(), 1.0);
}

TEST(ImageCircle, CircleCutBySensorTopAndBottomAndGreyAnd16Bit) {
  // Radius larger than half the height: rows at the top and bottom are lit to
  // the image border (no rim there); the side arcs still give the circle.
  const ImageCircle truth{Vec2(319.5, 255.5), 280.0};
  const cv::Mat bgr = lens_frame({640, 512}, truth, 3);
  cv::Mat grey, grey16;
  cv::Mat channels[3];
  cv::split(bgr, channels);
  grey = channels[1];
  grey.convertTo(grey16, CV_16U, 257.0);
  for (const cv::Mat& f : {bgr, grey, grey16}) {
    const ImageCircleMeasurement m = measure_image_circle({f}, "cut circle");
    ASSERT_TRUE(m.circle) << m.why;
    EXPECT_NEAR(m.circle->radius_px, truth.radius_px, 0.15);
    EXPECT_NEAR(m.circle->centre_px.x(), truth.centre_px.x(), 0.15);
    EXPECT_NEAR(m.circle->centre_px.y(), truth.centre_px.y(), 0.15);
  }
}

TEST(ImageCircle, HotPixelsInTheBorderAreNotTheRim) {
  const ImageCircle truth{Vec2(300.0, 260.0), 200.0};
  cv::Mat f = lens_frame({640, 512}, truth, 4);
  std::mt19937 rng(5);
  for (int k = 0; k < 400; ++k) {  // isolated bright pixels outside the circle
    const int x = static_cast<int>(rng() % 640), y = static_cast<int>(rng() % 512);
    if (!truth.contains(Vec2(x, y))) f.at<cv::Vec3b>(y, x) = cv::Vec3b(255, 255, 255);
  }
  const ImageCircleMeasurement m = measure_image_circle({f}, "hot pixels");
  ASSERT_TRUE(m.circle) << m.why;
  EXPECT_NEAR(m.circle->radius_px, truth.radius_px, 0.1);
}

TEST(ImageCircle, NoBlackBorderMeansNoCircle) {
  cv::Mat lit(256, 320, CV_8UC3, cv::Scalar(90, 120, 90));
  const ImageCircleMeasurement m = measure_image_circle({lit}, "lit frame");
  EXPECT_FALSE(m.circle);
  EXPECT_THAT(m.why, ::testing::HasSubstr("no black border"));
  EXPECT_FALSE(measure_image_circle({}, "none").circle);
  // A lit square is not a circle.
  cv::Mat square(256, 320, CV_8UC3, cv::Scalar(0, 0, 0));
  square(cv::Rect(60, 28, 200, 200)).setTo(cv::Scalar(100, 140, 100));
  const ImageCircleMeasurement sq = measure_image_circle({square}, "square");
  EXPECT_FALSE(sq.circle);
  EXPECT_THAT(sq.why, ::testing::HasSubstr("not a circle"));
}

TEST(ImageCircle, FramesOfAnotherSizeAreAnInputError) {
  ImageCircleMeter meter;
  meter.add(cv::Mat(256, 320, CV_8UC3, cv::Scalar(0, 0, 0)), "a.png");
  try {
    meter.add(cv::Mat(240, 320, CV_8UC3, cv::Scalar(0, 0, 0)), "b.png");
    FAIL() << "expected an InputError";
  } catch (const InputError& e) {
    EXPECT_THAT(std::string(e.what()), ::testing::AllOf(::testing::HasSubstr("b.png"), ::testing::HasSubstr("320x256")));
  }
}

TEST(ImageCircle, RimAnglesOfARealLens) {
  // A circle drawn around the 752x480 lens's centre, radius 200 px: its rim is
  // one angle from the axis all round (the affine terms are ~2e-4: < 0.1°).
  const OCamCamera cam = load_ocam_txt(test::data_path("ocam_752x480.txt"));
  const ImageCircle c{Vec2(cam.yc, cam.xc), 200.0};
  const ImageCircleAngles a = image_circle_angles(cam, c);
  EXPECT_EQ(a.beyond_valid_fov, 0);
  EXPECT_LT(rad_to_deg(a.max_rad - a.min_rad), 0.1);
  // The same angle straight from the direct polynomial, half a pixel inside the
  // rim (where the angles are taken): ρ = 199.5 px, z = pol(ρ).
  double z = 0;
  for (size_t i = cam.pol.size(); i-- > 0;) z = z * 199.5 + cam.pol[i];
  const double angle = std::atan2(199.5, -z);
  EXPECT_NEAR(a.min_rad, angle, deg_to_rad(0.1));
}

}  // namespace
}  // namespace egocap
