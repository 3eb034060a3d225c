#include "annotate/labels.h"

#include <algorithm>
#include <string>

#include "core/error.h"

namespace egocap::annotate {

Labels2d unlabelled() { return Labels2d{}; }

Labels2d project_labels(const Labels3d& labels_in_world, const Rigid3& world_from_rig, const RigCamera& camera,
                        const OcclusionBody* body, const OcclusionOptions& occlusion) {
  const Rigid3 world_from_cam = world_from_rig * camera.rig_from_camera;
  const Rigid3 cam_from_world = world_from_cam.inverse();
  const Vec3 centre = world_from_cam.translation;
  Labels2d out;
  for (int l = 0; l < kNumLabels; ++l) {
    const auto uv = project(camera.model, cam_from_world * labels_in_world[l]);
    if (!uv || !in_image(camera.model, *uv) || !in_image_circle(camera.model, *uv)) continue;
    out[l].uv_px = *uv;
    out[l].visibility = body && body->occluded(centre, l, occlusion) ? Visibility::kOccluded : Visibility::kVisible;
  }
  return out;
}

Labels2d mirror_labels(const Labels2d& labels, int width_px) {
  Labels2d out;
  for (int l = 0; l < kNumLabels; ++l) {
    Label2d m = labels[l];
    m.uv_px.x() = (width_px - 1) - m.uv_px.x();
    out[kLabelFlip[l]] = m;
  }
  return out;
}

Rigid3 world_from_mocap_axes(const std::string& spec_in, const std::string& where) {
  std::string spec = spec_in;
  if (spec == "z_up") spec = "xyz";
  if (spec == "y_up") spec = "x-zy";
  Mat3 r = Mat3::Zero();
  int row = 0;
  double sign = 1;
  for (char c : spec) {
    if (c == '-' || c == '+') {
      sign = c == '-' ? -1 : 1;
      continue;
    }
    const int axis = std::tolower(static_cast<unsigned char>(c)) - 'x';
    if (axis < 0 || axis > 2 || row > 2)
      throw_input_error(where, "mocap axes '{}': expected three signed axes like 'xyz', 'x-zy', 'zxy', or z_up / y_up",
                        spec_in);
    r(row, axis) = sign;
    sign = 1;
    ++row;
  }
  if (row != 3 || std::abs(r.determinant() - 1) > 1e-9)
    throw_input_error(where, "mocap axes '{}' do not form a rotation (need each of x, y, z once, determinant +1)",
                      spec_in);
  return Rigid3(r, Vec3::Zero());
}

TorsoJoints torso_joints(const std::array<std::optional<Vec3>, kMappingBodyJoints.size()>& points) {
  TorsoJoints t;
  for (size_t k = 0; k < kMappingBodyJoints.size(); ++k) {
    switch (kMappingBodyJoints[k]) {
      case Joint::kSpineUpper: t.spine_upper = points[k]; break;
      case Joint::kSpineLower: t.spine_lower = points[k]; break;
      case Joint::kPelvis: t.pelvis = points[k]; break;
      default: break;
    }
  }
  return t;
}

double mocap_end_tolerance_s(const MocapClip& clip) {
  return std::max(1e-9, kMocapEndToleranceFrames * clip.sample_interval_s());
}

std::vector<std::optional<Labels3d>> sync_labels(const MocapClip& clip, const ResolvedMapping& mapping,
                                                 const std::vector<double>& video_times_s, const SyncOptions& options,
                                                 const std::string& where, std::vector<TorsoJoints>* torso) {
  std::vector<std::optional<Labels3d>> out(video_times_s.size());
  if (torso) torso->assign(video_times_s.size(), TorsoJoints{});
  const double eps = mocap_end_tolerance_s(clip);
  int first_bad = -1, last_bad = -1, bad = 0;
  for (size_t i = 0; i < video_times_s.size(); ++i) {
    const double t = video_times_s[i] + options.mocap_offset_s;
    if (t < clip.start_s() - eps || t > clip.end_s() + eps) {
      if (first_bad < 0) first_bad = static_cast<int>(i);
      last_bad = static_cast<int>(i);
      ++bad;
      continue;
    }
    const auto pose = clip.sample(std::clamp(t, clip.start_s(), clip.end_s()));
    Labels3d p = label_points(mapping, pose);
    for (auto& x : p) x = options.world_from_mocap * (options.mocap_scale * x);
    out[i] = p;
    if (torso) {
      auto joints = body_joint_points(mapping, pose);
      for (auto& x : joints)
        if (x) x = options.world_from_mocap * (options.mocap_scale * *x);
      (*torso)[i] = torso_joints(joints);
    }
  }
  if (bad > 0 && !options.allow_partial) {
    // How far the worst frame lies outside, so that times which print alike do not look equal.
    const double t_first = video_times_s[first_bad] + options.mocap_offset_s;
    const double t_last = video_times_s[last_bad] + options.mocap_offset_s;
    const double beyond_s = std::max({clip.start_s() - t_first, t_last - clip.end_s(), 0.0});
    const double interval_s = clip.sample_interval_s();
    // Either no offset fits the video into the mocap, or some offset would.
    const auto [first_video, last_video] = std::minmax_element(video_times_s.begin(), video_times_s.end());
    const std::string cause =
        *last_video - *first_video > clip.end_s() - clip.start_s() + eps
            ? fmt::format("the mocap ({:.6f} s) is shorter than the video ({:.6f} s)", clip.end_s() - clip.start_s(),
                          *last_video - *first_video)
            : fmt::format("the offset is out of range (this mocap covers every video frame for offsets from {:.6f} "
                          "to {:.6f} s)",
                          clip.start_s() - *first_video, clip.end_s() - *last_video);
    throw_input_error(where,
                      "mocap {} covers mocap time [{:.9f}, {:.9f}] s but {} of {} video frames fall outside it "
                      "(frames {}..{}, at mocap time {:.9f}..{:.9f} s with offset {:.6f} s; up to {:.3g} s = {:.3g} "
                      "mocap frames outside, {:.3g} s tolerated): {}; fix the offset or allow partial mocap (those "
                      "frames then get visibility 0)",
                      clip.source(), clip.start_s(), clip.end_s(), bad, video_times_s.size(), first_bad, last_bad,
                      t_first, t_last, options.mocap_offset_s, beyond_s, interval_s > 0 ? beyond_s / interval_s : 0.0,
                      eps, cause);
  }
  return out;
}

}  // namespace egocap::annotate
