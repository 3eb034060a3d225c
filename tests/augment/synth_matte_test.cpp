// The keyer on the studio's own frames: `egocap synth` (run through the CLI,
// EGOCAP_CLI) renders fisheye views of the Gaussian-body actor in front of the
// green screen and writes the true coverage α (truth/<seq>/alpha_<fisheye>/).
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include <unistd.h>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "augment/backgrounds.h"
#include "augment/matte.h"
#include "core/image_io.h"
#include "tests/test_paths.h"

namespace egocap::augment {
namespace {

namespace fs = std::filesystem;

bool key_coloured(const cv::Vec3b& p, int T = 12) { return p[1] > std::max(p[0], p[2]) + T; }

TEST(SynthMatte, MatchesTheStudioTruthAlpha) {
  ASSERT_TRUE(fs::exists(EGOCAP_CLI)) << EGOCAP_CLI << ": every test target depends on egocap";
  const fs::path dir = fs::path(EGOCAP_TEST_TMP) / fmt::format("augment_synth_{}", ::getpid());
  fs::remove_all(dir);
  // 640×512 directly: the keyer works at the 640×512 output size anyway; two
  // frames, both fisheye views (4 images), no calibration sequences.
  const std::string cmd = fmt::format(
      "'{}' -q synth --out '{}' --frames 2 --calib-frames 0 --cameras 2 --resolution 640x512 --threads 2 --seed 3 "
      ">/dev/null",
      EGOCAP_CLI, dir.string());
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  const cv::Mat canvas = render_procedural_background(BackgroundKind::kConcrete, 5, 832);
  const cv::Mat bg = canvas(cv::Rect(0, 0, 640, 512)).clone();
  double worst_iou = 1, worst_mae = 0;
  for (const char* cam : {"fisheye_left", "fisheye_right"})
    for (int frame = 0; frame < 2; ++frame) {
      const cv::Mat img =
          read_image(dir / "sequences/walk/fisheye" / cam / fmt::format("{:06d}.png", frame));
      const cv::Mat truth8 = read_image(dir / "truth/walk" / (std::string("alpha_") + cam) / fmt::format("{:06d}.png", frame));
      ASSERT_EQ(img.type(), CV_8UC3);
      ASSERT_EQ(truth8.type(), CV_8U);
      Matte m;
      KeyOptions o;  // defaults, circle detected
      compute_matte(img, o, m);
      // Where the keyer can be judged: the studio's green screen covers the
      // walls and the floor but not the grey ceiling, which the fisheye sees
      // near the rim. Off-screen = truth α < 0.5 and not key-coloured, grown
      // by 2 px to drop the screen's anti-aliased top edge (a keyer without a
      // garbage matte takes any non-screen colour for foreground).
      cv::Mat off0(img.size(), CV_8U);
      for (int y = 0; y < img.rows; ++y)
        for (int x = 0; x < img.cols; ++x)
          off0.at<uchar>(y, x) = truth8.at<uchar>(y, x) < 128 && !key_coloured(img.at<cv::Vec3b>(y, x)) ? 255 : 0;
      cv::Mat off;
      cv::dilate(off0, off, cv::getStructuringElement(cv::MORPH_RECT, {5, 5}));
      int64_t inter = 0, uni = 0, n = 0, n_off = 0, n_edge = 0;
      double err = 0, err_edge = 0, sum_edge = 0;
      for (int y = 0; y < img.rows; ++y)
        for (int x = 0; x < img.cols; ++x) {
          if (!m.circle_mask.at<uchar>(y, x)) continue;
          const float t = truth8.at<uchar>(y, x) / 255.f;
          if (off.at<uchar>(y, x) && t < 0.5f) {
            ++n_off;
            continue;
          }
          const float a = m.alpha.at<float>(y, x);
          inter += a >= 0.5f && t >= 0.5f;
          uni += a >= 0.5f || t >= 0.5f;
          err += std::abs(a - t);
          ++n;
          if (t > 0.02f && t < 0.98f) err_edge += std::abs(a - t), sum_edge += a - t, ++n_edge;
        }
      const double iou = double(inter) / double(uni), mae = err / double(n);
      const double mae_edge = err_edge / double(std::max<int64_t>(n_edge, 1));
      std::printf("synth %s frame %d: matte IoU %.4f, mean |alpha error| %.4f over %lld on-screen pixels (%lld off-screen), "
                  "%.4f (bias %+.4f) over %lld soft-edge pixels\n",
                  cam, frame, iou, mae, static_cast<long long>(n), static_cast<long long>(n_off), mae_edge,
                  sum_edge / double(std::max<int64_t>(n_edge, 1)), static_cast<long long>(n_edge));
      worst_iou = std::min(worst_iou, iou);
      worst_mae = std::max(worst_mae, mae);
      // The bar. Measured 0.9951–0.9959 here (0.9944–0.9959 before the
      // band's plane fit; seed 3; synth output is
      // deterministic; rig of commit 0e7ea43, head 6 % of the circle). With the
      // earlier boom (head 12 %, very close and blurry) it was 0.9807–0.9850:
      // the body is a sum of Gaussians whose coverage falls off over ~20 px
      // there, and a sub-pixel shift of the 0.5 contour costs ~1 % IoU.
      EXPECT_GE(iou, 0.98) << cam << " " << frame;
      // α is soft only within 6 px of the contour (edge_band_px); the truth's
      // falloff is wider (~35 px from α 0.04 to 0.98), so the error
      // concentrates on the soft edge: measured 0.0130–0.0136 overall and
      // 0.1109–0.1118 on the soft edge with the band's plane fit (matte.h);
      // the colour-difference unmixing before it gave 0.0142–0.0149 and
      // 0.1226–0.1236 (same frames; synth is deterministic), so these bounds
      // fail on a return to it. Most of the rest is the band's truncation:
      // 6 px inside the contour the truth is still ~0.8 where α is 1.
      EXPECT_LT(mae, 0.0142) << cam << " " << frame;
      EXPECT_LT(mae_edge, 0.117) << cam << " " << frame;

      // The silhouette keyer (annotate's girth fit, silhouette_key_options):
      // a band of 2 % of the image height (10 px here) covers more of the
      // falloff, so the soft edge's error and the silhouette's area come
      // nearer the truth. Same pixels as above.
      Matte ms;
      compute_matte(img, silhouette_key_options(img.size()), ms);
      double err_edge_s = 0, area_key = 0, area_key_s = 0, area_truth = 0;
      for (int y = 0; y < img.rows; ++y)
        for (int x = 0; x < img.cols; ++x) {
          if (!m.circle_mask.at<uchar>(y, x)) continue;
          const float t = truth8.at<uchar>(y, x) / 255.f;
          if (off.at<uchar>(y, x) && t < 0.5f) continue;
          const float a = m.alpha.at<float>(y, x), as = ms.alpha.at<float>(y, x);
          area_key += a, area_key_s += as, area_truth += t;
          if (t > 0.02f && t < 0.98f) err_edge_s += std::abs(as - t);
        }
      const double mae_edge_s = err_edge_s / double(std::max<int64_t>(n_edge, 1));
      std::printf("  silhouette keyer: %.4f over the soft edge; area keyed/true %.4f (compositing keyer %.4f)\n",
                  mae_edge_s, area_key_s / area_truth, area_key / area_truth);
      // Measured 0.1025-0.1066 on the soft edge (the compositing keyer
      // 0.1108-0.1118) and an area of 1.008-1.014 (1.027-1.029).
      EXPECT_LT(mae_edge_s, 0.108) << cam << " " << frame;
      EXPECT_LT(mae_edge_s, mae_edge) << cam << " " << frame;
      EXPECT_NEAR(area_key_s / area_truth, 1.0, 0.02) << cam << " " << frame;

      // No key-coloured pixel left where the composite shows foreground.
      cv::Mat premult;
      extract_foreground(img, m, o, premult);
      int left = 0, n_fg = 0;
      for (int y = 0; y < img.rows; ++y)
        for (int x = 0; x < img.cols; ++x) {
          const float a = m.alpha.at<float>(y, x);
          if (!(a > 0.f) && truth8.at<uchar>(y, x) < 3) continue;
          ++n_fg;
          const cv::Vec3f F = premult.at<cv::Vec3f>(y, x);
          cv::Vec3b c;
          for (int k = 0; k < 3; ++k) c[k] = cv::saturate_cast<uchar>(F[k] + (1 - a) * bg.at<cv::Vec3b>(y, x)[k]);
          left += key_coloured(c);
        }
      EXPECT_EQ(left, 0) << cam << " " << frame << ": key-coloured pixels in the composited foreground of " << n_fg;
    }
  std::printf("synth frames: worst IoU %.4f, worst mean |alpha error| %.4f\n", worst_iou, worst_mae);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace egocap::augment
