#include "storage/export_records.h"

#include <cmath>
#include <limits>

#include <fmt/format.h>
#include <opencv2/core.hpp>

#include "core/camera_io.h"
#include "core/error.h"
#include "core/frame_source.h"
#include "core/image_io.h"
#include "core/log.h"

namespace egocap::storage {

CameraModel mirror_camera_model(const CameraModel& model) {
  return std::visit(
      [](const auto& m) -> CameraModel {
        using T = std::decay_t<decltype(m)>;
        T out = m;
        const double last_col = m.width - 1.0;
        if constexpr (std::is_same_v<T, OCamCamera>) {
          // OCamCalib's frame: x_oc = Y (rows), y_oc = X (columns). X -> -X is
          // y_oc -> -y_oc; row = c x + d y + xc keeps its value when d -> -d, and
          // col = e x + y + yc becomes W - 1 - col when e -> -e, yc -> W - 1 - yc.
          out.yc = last_col - m.yc;
          out.d = -m.d;
          out.e = -m.e;
          if (m.image_circle) out.image_circle->centre_px.x() = last_col - m.image_circle->centre_px.x();
        } else {
          // x -> -x: x' = x radial + 2 p1 x y + p2 (r2 + 2x²) changes sign when p2 -> -p2.
          out.cx = last_col - m.cx;
          out.distortion[3] = -m.distortion[3];
        }
        return out;
      },
      model);
}

nlohmann::json ExportCamera::to_json() const {
  return {{"id", index + 1},
          {"name", name},
          {"camera", camera},
          {"image_camera", image_camera},
          {"mirrored", mirrored},
          {"model", model_json},
          {"rig_from_camera", rig_from_camera ? rigid_to_json(*rig_from_camera) : nlohmann::json(nullptr)}};
}

ExportRecordReader::ExportRecordReader(const Store& store, const Label2dQuery& query)
    : store_(store), query_(query), reader_(store.read_labels_2d(query)) {
  for (const auto& s : store.sessions()) roots_[s.row.name] = s.row.root_path;
}

const ExportCamera& ExportRecordReader::camera_for(CameraId camera, CameraId image_camera) {
  const auto key = std::pair{camera.value, image_camera.value};
  if (const auto it = by_key_.find(key); it != by_key_.end()) return *it->second;
  const CameraRow cam = store_.get_camera(camera);
  const CameraRow img = camera == image_camera ? cam : store_.get_camera(image_camera);
  auto c = std::make_unique<ExportCamera>();
  c->index = static_cast<int>(cameras_.size());
  c->camera = cam.name;
  c->image_camera = img.name;
  c->mirrored = camera != image_camera;
  const std::string where = fmt::format("{}: cameras row '{}' field model", store_.path().string(), img.name);
  c->name = c->mirrored ? fmt::format("{}_mirrored_from_{}", cam.name, img.name) : cam.name;
  // The mirrored view stands in for `camera` on the rig (see the header).
  c->rig_from_camera = cam.rig_from_camera;
  try {
    const CameraModel image_model = camera_model_from_json(img.model, where);
    c->model = c->mirrored ? mirror_camera_model(image_model) : image_model;
    c->model_json = camera_model_to_json(*c->model);
  } catch (const InputError& e) {
    spdlog::warn("export: {}; its records are exported without camera model and 3D joints", e.what());
    c->model_json = img.model;
  }
  by_key_[key] = c.get();
  cameras_.push_back(std::move(c));
  return *cameras_.back();
}

bool ExportRecordReader::next(ExportRecord& out) {
  for (;;) {
    if (!reader_.next_image(out.image)) return false;
    const Label2dRecord& r = out.image.first;
    if (r.image_status != ImageStatus::kOk) {
      ++skipped_;
      continue;
    }
    break;
  }
  const Label2dRecord& r = out.image.first;
  out.mirrored = (r.flags & label_flags::kMirrored) != 0 || r.camera != r.image_camera;
  out.camera = &camera_for(r.camera, r.image_camera);
  const auto root = roots_.find(r.session);
  out.session_root = root == roots_.end() ? std::string() : root->second;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  out.uv_px.fill(Vec2(nan, nan));
  out.visibility.fill(0);
  for (const auto& l : out.image.labels) {
    const int k = static_cast<int>(l.label);
    if (k < 0 || k >= kNumLabels) continue;
    out.visibility[k] = static_cast<int>(l.visibility);
    out.uv_px[k] = out.visibility[k] > 0 ? l.uv_px : Vec2(nan, nan);
  }
  if (r.frame.value != frame_) {
    frame_ = r.frame.value;
    pose_ = store_.rig_pose(r.frame);
    joints_ = store_.mocap_joints(r.frame);  // ordered by source, label
  }
  out.world_from_rig.reset();
  out.rig_pose_status = pose_ ? to_string(pose_->status) : "none";
  if (pose_ && pose_->status != RigPoseStatus::kMissing) out.world_from_rig = pose_->world_from_rig;
  out.has_joints = false;
  out.joints_source.clear();
  // The image camera's pose on the rig: the joints are seen through its lens.
  const ExportCamera& image_cam = camera_for(r.image_camera, r.image_camera);
  if (!joints_.empty() && out.world_from_rig && image_cam.rig_from_camera && out.camera->model) {
    std::array<std::optional<Vec3>, kNumLabels> world;
    // annotate's joints (source "mocap:<file>"), the ones the 2D labels were projected
    // from; other sources (the tracker's "tracker") only when there are none.
    out.joints_source = joints_.front().source;
    for (const auto& j : joints_)
      if (j.source.rfind("mocap:", 0) == 0) {
        out.joints_source = j.source;
        break;
      }
    for (const auto& j : joints_) {
      const int k = static_cast<int>(j.label);
      if (j.source == out.joints_source && k >= 0 && k < kNumLabels) world[k] = j.position_in_world_m;
    }
    bool all = true;
    for (const auto& w : world) all = all && w.has_value();
    if (all) {
      const Rigid3 cam_from_world = (*out.world_from_rig * *image_cam.rig_from_camera).inverse();
      for (int l = 0; l < kNumLabels; ++l) {
        if (out.mirrored) {
          const Vec3 x = cam_from_world * *world[kLabelFlip[l]];
          out.joints_in_camera_m[l] = Vec3(-x.x(), x.y(), x.z());
        } else {
          out.joints_in_camera_m[l] = cam_from_world * *world[l];
        }
      }
      if (out.camera->rig_from_camera) {
        for (int l = 0; l < kNumLabels; ++l) out.joints_in_head_m[l] = *out.camera->rig_from_camera * out.joints_in_camera_m[l];
        out.has_joints = true;
      }
    }
  }
  return true;
}

cv::Mat body_mask(const ExportRecord& record, const ImageMatte& matte) {
  return body_mask(read_frame(record.image_file()), record.mirrored, matte, record.image_file().string());
}

cv::Mat body_mask(const cv::Mat& bgr, bool mirrored, const ImageMatte& matte, const std::string& where) {
  cv::Mat bgr8 = bgr;
  if (bgr.channels() == 1) cv::merge(std::vector<cv::Mat>{bgr, bgr, bgr}, bgr8);
  if (bgr8.channels() == 4) {
    cv::Mat three(bgr8.size(), CV_MAKETYPE(bgr8.depth(), 3));
    const int from_to[] = {0, 0, 1, 1, 2, 2};
    cv::mixChannels(&bgr8, 1, &three, 1, from_to, 3);
    bgr8 = three;
  }
  if (bgr8.depth() != CV_8U) throw_input_error(where, "body mask: expected an 8-bit image, got depth {}", bgr8.depth());
  const cv::Mat alpha = matte(bgr8);
  if (alpha.size() != bgr8.size() || alpha.type() != CV_32F)
    throw JobError(fmt::format("{}: the matte returned {}x{} type {} for a {}x{} image", where, alpha.cols, alpha.rows,
                               alpha.type(), bgr8.cols, bgr8.rows));
  cv::Mat mask;
  cv::compare(alpha, 0.5, mask, cv::CMP_GE);  // 255 / 0
  mask /= 255;
  if (mirrored) {
    cv::Mat flipped;
    cv::flip(mask, flipped, 1);
    return flipped;
  }
  return mask;
}

std::string short_split_name(Split split) { return split == Split::kTrain ? "train" : "val"; }

}  // namespace egocap::storage
