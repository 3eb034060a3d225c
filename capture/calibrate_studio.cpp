#include "capture/calibrate_studio.h"

#include <opencv2/calib3d.hpp>

#include "core/camera_io.h"
#include "core/error.h"
#include "core/frame_source.h"

namespace egocap::capture {

void IntrinsicsOptions::validate(const std::string& where) const {
  if (radial_terms < 1 || radial_terms > 3) throw_input_error(where, "radial_terms: expected 1..3, got {}", radial_terms);
  if (min_corners < 4) throw_input_error(where, "min_corners: expected >= 4, got {}", min_corners);
  detector.validate(where + ": detector");
}

nlohmann::json IntrinsicsResult::to_json() const {
  nlohmann::json used = nlohmann::json::array(), skipped = nlohmann::json::array();
  for (const auto& p : images_used) used.push_back(p.string());
  for (const auto& p : images_skipped) skipped.push_back(p.string());
  return {{"camera", camera_model_to_json(CameraModel(camera))},
          {"rms_px", rms_px},
          {"images_used", used},
          {"images_skipped", skipped}};
}

std::string IntrinsicsResult::brief() const {
  return fmt::format("rms_px {:.4f} images {} fx {:.3f} fy {:.3f} cx {:.3f} cy {:.3f}", rms_px, images_used.size(),
                     camera.fx, camera.fy, camera.cx, camera.cy);
}

IntrinsicsResult calibrate_intrinsics(const Board& board, const std::vector<std::filesystem::path>& images,
                                      const IntrinsicsOptions& options) {
  options.validate();
  IntrinsicsResult out;
  BoardDetector det(board, options.detector);
  std::vector<std::vector<cv::Point3f>> obj;
  std::vector<std::vector<cv::Point2f>> img;
  cv::Size size;
  for (const auto& p : images) {
    cv::Mat m;
    try {
      m = read_frame(p);  // a still, or "<video>#<frame>"
    } catch (const InputError&) {
      out.images_skipped.push_back(p);
      continue;
    }
    if (size.width == 0) size = m.size();
    if (m.size() != size)
      throw_input_error(p.string(), "image is {}x{}, the first image was {}x{}: one camera's images must share a size",
                        m.cols, m.rows, size.width, size.height);
    const BoardDetection d = det.detect(m);
    if (static_cast<int>(d.corners.size()) < options.min_corners) {
      out.images_skipped.push_back(p);
      continue;
    }
    std::vector<cv::Point3f> o;
    std::vector<cv::Point2f> i;
    for (const auto& c : d.corners) {
      const Vec3 x = *board.corner_point(c.corner_id);
      o.emplace_back(static_cast<float>(x.x()), static_cast<float>(x.y()), static_cast<float>(x.z()));
      i.emplace_back(static_cast<float>(c.uv_px.x()), static_cast<float>(c.uv_px.y()));
    }
    obj.push_back(o);
    img.push_back(i);
    out.images_used.push_back(p);
  }
  if (obj.size() < 3)
    throw InputError(fmt::format("calibrate studio: the board was found in only {} of {} images (need at least 3)",
                                 obj.size(), images.size()));
  int flags = 0;
  cv::Mat K = cv::Mat::eye(3, 3, CV_64F), dist;
  if (options.fix_aspect_ratio) flags |= cv::CALIB_FIX_ASPECT_RATIO;
  if (options.zero_tangential) flags |= cv::CALIB_ZERO_TANGENT_DIST;
  if (options.radial_terms < 3) flags |= cv::CALIB_FIX_K3;
  if (options.radial_terms < 2) flags |= cv::CALIB_FIX_K2;
  std::vector<cv::Mat> rvecs, tvecs;
  out.rms_px = cv::calibrateCamera(obj, img, size, K, dist, rvecs, tvecs, flags,
                                   cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-12));
  PinholeCamera& c = out.camera;
  c.width = size.width, c.height = size.height;
  c.fx = K.at<double>(0, 0), c.fy = K.at<double>(1, 1), c.cx = K.at<double>(0, 2), c.cy = K.at<double>(1, 2);
  for (int k = 0; k < std::min<int>(8, static_cast<int>(dist.total())); ++k)
    c.distortion[static_cast<size_t>(k)] = dist.at<double>(k);
  for (size_t k = 0; k < rvecs.size(); ++k)
    out.cam_from_board.push_back(Rigid3::from_rotation_vector(
        Vec3(rvecs[k].at<double>(0), rvecs[k].at<double>(1), rvecs[k].at<double>(2)),
        Vec3(tvecs[k].at<double>(0), tvecs[k].at<double>(1), tvecs[k].at<double>(2))));
  return out;
}

}  // namespace egocap::capture
