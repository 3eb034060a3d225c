#pragma once
// Test-only renderer: a board's albedo seen through an undistorted pinhole
// camera (the back of the board is a plain plate), supersampled S×S per pixel (OpenCV pixel centres), grey levels
// black = 30, white = 220, background 128, plus Gaussian noise. Independent of
// synth/ so capture's tests do not depend on it.

#include <algorithm>
#include <cmath>
#include <optional>

#include <opencv2/core.hpp>

#include "capture/board.h"
#include "core/camera.h"

namespace egocap::test {

inline cv::Mat render_board(const capture::Board& board, const PinholeCamera& cam, const Rigid3& cam_from_board,
                            int ss = 4, double noise_sigma = 2.0, uint64_t seed = 1) {
  cv::Mat img(cam.height, cam.width, CV_64F, cv::Scalar(128));
  const Rigid3 board_from_cam = cam_from_board.inverse();
  const Mat3 R = board_from_cam.rotation_matrix();
  const Vec3 o = board_from_cam.translation;
  const bool back = o.z() > 0;  // camera behind the board: an opaque plain back plate
  // Bounding box of the board's outline.
  double u0 = 1e9, v0 = 1e9, u1 = -1e9, v1 = -1e9;
  const Vec2 lo = board.min_xy_m(), hi = board.max_xy_m();
  for (const Vec2& c : {lo, Vec2(hi.x(), lo.y()), hi, Vec2(lo.x(), hi.y())}) {
    const auto uv = cam.project(cam_from_board * Vec3(c.x(), c.y(), 0));
    if (!uv) return img;
    u0 = std::min(u0, uv->x()), v0 = std::min(v0, uv->y()), u1 = std::max(u1, uv->x()), v1 = std::max(v1, uv->y());
  }
  const int x0 = std::max(0, static_cast<int>(u0) - 2), x1 = std::min(cam.width - 1, static_cast<int>(u1) + 2);
  const int y0 = std::max(0, static_cast<int>(v0) - 2), y1 = std::min(cam.height - 1, static_cast<int>(v1) + 2);
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x) {
      double sum = 0;
      for (int j = 0; j < ss; ++j)
        for (int i = 0; i < ss; ++i) {
          const double u = x + (i + 0.5) / ss - 0.5, v = y + (j + 0.5) / ss - 0.5;
          const Vec3 d = R * Vec3((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.0);
          double val = 128;
          if (std::abs(d.z()) > 1e-12) {
            const double t = -o.z() / d.z();
            if (t > 0) {
              const Vec3 p = o + t * d;
              const double a = board.albedo(Vec2(p.x(), p.y()));
              if (a >= 0) val = back ? 90 : 30 + 190 * a;
            }
          }
          sum += val;
        }
      img.at<double>(y, x) = sum / (ss * ss);
    }
  cv::Mat noise(img.size(), CV_64F);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::NORMAL, 0, noise_sigma);
  img += noise;
  cv::Mat out;
  img.convertTo(out, CV_8U);
  return out;
}

/// Truth pixel of every corner that projects inside the image.
inline std::vector<std::pair<int, Vec2>> true_corners(const capture::Board& board, const PinholeCamera& cam,
                                                      const Rigid3& cam_from_board) {
  std::vector<std::pair<int, Vec2>> out;
  for (int i = 0; i < board.num_corners(); ++i) {
    const auto uv = cam.project(cam_from_board * board.corner_points()[static_cast<size_t>(i)]);
    if (uv) out.emplace_back(board.corner_ids()[static_cast<size_t>(i)], *uv);
  }
  return out;
}

/// world_from_board placing the board centre at `centre` with its printed side facing `front_dir`.
inline Rigid3 board_pose_facing(const capture::Board& board, const Vec3& centre, const Vec3& front_dir, double roll_rad = 0) {
  const Vec3 z = -front_dir.normalized();
  Vec3 x = Vec3::UnitZ().cross(z);
  if (x.norm() < 1e-6) x = Vec3::UnitX();
  x.normalize();
  Vec3 y = z.cross(x);
  Mat3 R;
  R.col(0) = x, R.col(1) = y, R.col(2) = z;
  R = R * Eigen::AngleAxisd(roll_rad, Vec3::UnitZ()).toRotationMatrix();
  return Rigid3(R, centre - R * board.centre_m());
}

}  // namespace egocap::test
