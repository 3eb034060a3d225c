// The exporters' building blocks (issue 26): the mirrored camera model, COCO's
// RLE, the YOLO-pose person line and the shard size parser.

#include <cmath>
#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "core/camera_io.h"
#include "core/error.h"
#include "core/skeleton.h"
#include "exports/shards.h"
#include "exports/yolo_pose.h"
#include "storage/coco_rle.h"
#include "storage/export_records.h"
#include "tests/test_paths.h"

namespace egocap {
namespace {

namespace fs = std::filesystem;

/// Points in front of the camera within `max_angle_rad` of its axis, 0.5..4 m away.
std::vector<Vec3> points_in_view(double max_angle_rad, int n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> angle(0.0, max_angle_rad), phi(-kPi, kPi), range(0.5, 4.0);
  std::vector<Vec3> out;
  for (int i = 0; i < n; ++i) {
    const double a = angle(rng), p = phi(rng), r = range(rng);
    out.emplace_back(r * std::sin(a) * std::cos(p), r * std::sin(a) * std::sin(p), r * std::cos(a));
  }
  return out;
}

TEST(MirrorCameraModel, ProjectsTheMirroredPointOntoTheFlippedPixelForRealOcamFiles) {
  for (const char* file : {"ocam_752x480.txt", "ocam_viso2_640x480.txt", "ocam_kodak_1440.txt"}) {
    const OCamCamera cam = load_ocam_txt(fs::path(EGOCAP_SOURCE_DIR) / "tests/core/data" / file);
    const CameraModel model = cam;
    const CameraModel mirrored = storage::mirror_camera_model(model);
    double max_err = 0;
    int n = 0;
    for (const Vec3& x : points_in_view(0.9 * cam.max_angle_rad, 500, 7)) {
      const auto uv = project(model, x);
      const auto uv_m = project(mirrored, Vec3(-x.x(), x.y(), x.z()));
      ASSERT_EQ(uv.has_value(), uv_m.has_value()) << file;
      if (!uv) continue;
      max_err = std::max(max_err, (*uv_m - Vec2(cam.width - 1 - uv->x(), uv->y())).norm());
      ++n;
      // And back (cam2world): the mirrored model's ray through the flipped pixel is
      // the mirror of the file's ray through the pixel (the two polynomials agree
      // only to their fit, so the rays are compared with each other, not with x).
      const auto ray = unproject(model, *uv), ray_m = unproject(mirrored, *uv_m);
      ASSERT_TRUE(ray && ray_m) << file;
      EXPECT_LT((ray_m->normalized() - Vec3(-ray->x(), ray->y(), ray->z()).normalized()).norm(), 1e-12) << file;
    }
    EXPECT_GT(n, 400) << file;
    EXPECT_LT(max_err, 1e-9) << file;
    // An involution: mirrored twice is the file's model, parameter for parameter.
    EXPECT_EQ(camera_model_to_json(storage::mirror_camera_model(mirrored)), camera_model_to_json(model)) << file;
  }
}

TEST(MirrorCameraModel, PinholeWithTangentialDistortion) {
  PinholeCamera cam;
  cam.width = 640, cam.height = 480, cam.fx = 500, cam.fy = 510, cam.cx = 300.3, cam.cy = 250.1;
  cam.distortion = {-0.2, 0.05, 0.001, -0.002, 0.01, 0, 0, 0};
  const CameraModel mirrored = storage::mirror_camera_model(cam);
  for (const Vec3& x : points_in_view(0.6, 200, 3)) {
    const auto uv = cam.project(x);
    const auto uv_m = project(mirrored, Vec3(-x.x(), x.y(), x.z()));
    ASSERT_TRUE(uv && uv_m);
    EXPECT_LT((*uv_m - Vec2(639 - uv->x(), uv->y())).norm(), 1e-9);
  }
}

TEST(CocoRle, RunsAreColumnMajorFromBackgroundAndTheStringIsCocos) {
  // 3 rows x 2 columns, column-major: 0 1 1 | 1 0 0 -> runs 1, 3, 2.
  cv::Mat m = (cv::Mat_<uint8_t>(3, 2) << 0, 1, 1, 0, 1, 0);
  EXPECT_EQ(storage::rle_runs(m), (std::vector<uint32_t>{1, 3, 2}));
  EXPECT_EQ(storage::rle_area(storage::rle_runs(m)), 3);
  // A mask starting with the object: an empty first run.
  cv::Mat full(2, 2, CV_8U, cv::Scalar(1));
  EXPECT_EQ(storage::rle_runs(full), (std::vector<uint32_t>{0, 4}));
  // The compressed string, worked by hand from the format: runs 0 6 1 3 ->
  // '0' '6' '1', then 3 - 6 = -3 is the 5-bit group 29 with the sign bit: 29 + 48 = 'M'.
  EXPECT_EQ(storage::rle_counts_string({0, 6, 1, 3}), "061M");
  // 1024: groups 0 (continue: 0x20 + 48 = 'P'), 0 ('P'), 1 -> "0PP1".
  EXPECT_EQ(storage::rle_counts_string({0, 1024}), "0PP1");
  EXPECT_EQ(storage::mask_box(m), cv::Rect(0, 0, 2, 3));
  EXPECT_EQ(storage::mask_box(cv::Mat::zeros(4, 4, CV_8U)).area(), 0);
}

TEST(YoloPoseLine, NormalisesByTheImageEdgesAndWritesUnlabelledAsZeros) {
  storage::ExportRecord rec;
  rec.uv_px.fill(Vec2(NAN, NAN));
  rec.visibility.fill(0);
  rec.uv_px[0] = Vec2(-0.5, 0), rec.visibility[0] = 2;  // the left edge of the image
  rec.uv_px[5] = Vec2(639.5, 511.5), rec.visibility[5] = 1;  // the right/bottom edge
  const std::string line = exports::yolo_pose_line(rec, 640, 512, {0, 0, 320, 128});
  std::vector<std::string> tok;
  std::istringstream in(line);
  for (std::string t; in >> t;) tok.push_back(t);
  ASSERT_EQ(tok.size(), 5u + 3 * kNumLabels);
  EXPECT_EQ(tok[0], "0");
  EXPECT_EQ(tok[1], "0.250000");
  EXPECT_EQ(tok[2], "0.125000");
  EXPECT_EQ(tok[3], "0.500000");
  EXPECT_EQ(tok[4], "0.250000");
  EXPECT_EQ(tok[5], "0.000000");
  EXPECT_EQ(tok[6], "0.000977");  // (0 + 0.5) / 512
  EXPECT_EQ(tok[7], "2");
  EXPECT_EQ(tok[5 + 3 * 5], "1.000000");
  EXPECT_EQ(tok[6 + 3 * 5], "1.000000");
  EXPECT_EQ(tok[7 + 3 * 5], "1");
  EXPECT_EQ(tok[5 + 3 * 1] + tok[6 + 3 * 1] + tok[7 + 3 * 1], "000");
  EXPECT_EQ(line.back(), '\n');
}

TEST(ShardSize, ParsesBinaryUnitsAndRefusesTheRest) {
  EXPECT_EQ(exports::parse_byte_size("1G", "--shards"), 1ull << 30);
  EXPECT_EQ(exports::parse_byte_size("500M", "--shards"), 500ull << 20);
  EXPECT_EQ(exports::parse_byte_size("64KiB", "--shards"), 64ull << 10);
  EXPECT_EQ(exports::parse_byte_size("1.5g", "--shards"), 3ull << 29);
  EXPECT_EQ(exports::parse_byte_size("123", "--shards"), 123u);
  for (const char* bad : {"", "abc", "0", "-1", "1X", "G", "1e400", "1e300", "0.5"}) {
    try {
      exports::parse_byte_size(bad, "--shards");
      ADD_FAILURE() << "accepted '" << bad << "'";
    } catch (const InputError& e) {
      EXPECT_THAT(e.what(), ::testing::HasSubstr("--shards")) << bad;
    }
  }
}

}  // namespace
}  // namespace egocap
