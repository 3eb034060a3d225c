#include "validate/track_body.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>

#include <spdlog/spdlog.h>

#include "core/camera_io.h"
#include "core/error.h"
#include "core/frame_source.h"
#include "core/progress.h"
#include "core/random.h"
#include "tracker/detections.h"
#include "tracker/inverse_kinematics.h"
#include "tracker/render.h"

namespace egocap::validate {
namespace {

using storage::FrameId;
using Labels = std::array<Vec3, kNumLabels>;

struct FisheyeCamera {
  storage::CameraId id;
  std::string name;
  CameraModel model;
  Rigid3 rig_from_camera;
};

const char* to_string(tracker::Solver s) { return s == tracker::Solver::kAdam ? "adam" : "gradient_descent"; }

nlohmann::json settings_json(const TrackBodyOptions& o, bool backdrop) {
  const auto& t = o.tracker;
  return {{"resolution", t.energy.resolution},
          {"iterations", t.iterations},
          {"solver", to_string(t.solver)},
          {"step_rad", t.step_rad},
          {"colour_term", t.energy.colour_term == tracker::ColourTerm::kComposite ? "composite" : "dissimilarity"},
          {"colour_weight", t.energy.colour_weight},
          {"lambda_pose", t.energy.lambda_pose},
          {"lambda_smooth", t.energy.lambda_smooth},
          {"stochastic", t.stochastic},
          {"pixel_fraction", t.pixel_fraction},
          {"gaussian_dropout", t.gaussian_dropout},
          {"init", o.init == BodyInit::kMocap ? "mocap" : "previous"},
          {"init_jitter_rad", o.init_jitter_rad},
          {"init_jitter_seed", o.init_jitter_seed},
          {"detections", o.detections ? o.detections->filename().string() : std::string()},
          {"backdrop", backdrop},
          {"restart_every_frames", o.restart_every_frames}};
}

/// The mocap's pose moved by TrackBodyOptions::init_jitter_rad (see there).
tracker::Pose jittered(tracker::Pose pose, const TrackBodyOptions& o, std::int64_t frame_index) {
  if (o.init_jitter_rad <= 0) return pose;
  Random rng = stream(o.init_jitter_seed, "track-body init jitter", static_cast<std::uint64_t>(frame_index));
  for (double& t : pose.theta_rad) t += rng.uniform(-o.init_jitter_rad, o.init_jitter_rad);
  return tracker::clamp_to_limits(pose);
}

/// Mean of rigid transforms: quaternions sign-aligned to the first and
/// averaged (fine for rotations within tens of degrees of each other).
Rigid3 mean_rigid(const std::vector<Rigid3>& ts) {
  Eigen::Vector4d q = Eigen::Vector4d::Zero();
  Vec3 t = Vec3::Zero();
  const Eigen::Quaterniond& ref = ts.front().rotation;
  for (const Rigid3& r : ts) {
    Eigen::Vector4d c = r.rotation.coeffs();
    if (c.dot(ref.coeffs()) < 0) c = -c;
    q += c;
    t += r.translation;
  }
  Eigen::Quaterniond mean;
  mean.coeffs() = q.normalized();
  return Rigid3(mean, t / static_cast<double>(ts.size()));
}

double median_of(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

}  // namespace

std::string TrackBodySummary::brief() const {
  return fmt::format("track-body: {} sequence(s), {} frame(s) tracked ({} converged, {:.2f} s per frame), {} already "
                     "tracked, {} skipped",
                     sequences, frames_tracked, converged, seconds_per_frame, frames_resumed, frames_skipped);
}

TrackBodySummary run_track_body(storage::Store& store, const TrackBodyOptions& options) {
  {
    // The backdrop's colour is measured below; everything else is checked now.
    tracker::TrackerOptions check = options.tracker;
    if (!check.energy.background_rgb) check.energy.background_rgb = Vec3::Zero();
    check.validate("track-body tracker options");
  }
  TrackBodySummary summary;
  std::optional<tracker::DetectionSet> detections;
  if (options.detections) detections = tracker::read_detections(*options.detections);
  double seconds = 0.0;

  for (const auto& session : store.sessions()) {
    if (options.session && session.row.name != *options.session) continue;
    const std::filesystem::path root = session.row.root_path;
    std::vector<FisheyeCamera> cams;
    for (const auto& c : store.cameras(session.id)) {
      if (c.row.kind != storage::CameraKind::kFisheye) continue;
      if (!c.row.rig_from_camera)
        throw_input_error(session.row.name, "fisheye camera '{}' has no rig_from_camera (run calibrate rig first)",
                          c.row.name);
      cams.push_back({c.id, c.row.name, camera_model_from_json(c.row.model, "camera " + c.row.name),
                      *c.row.rig_from_camera});
    }
    for (const auto& seq : store.sequences(session.id)) {
      if (options.sequence && seq.row.name != *options.sequence) continue;
      if (seq.row.kind != storage::SequenceKind::kCapture) continue;
      const std::string where = fmt::format("session {}, sequence {}", session.row.name, seq.row.name);
      if (cams.empty()) throw_input_error(where, "no fisheye camera in the store (nothing to track from)");
      std::vector<std::string> cam_names;
      for (const auto& c : cams) cam_names.push_back(c.name);
      if (detections) tracker::check_detections(*detections, *options.detections, static_cast<int>(seq.row.num_frames), cam_names);

      const auto frames = store.frames(seq.id);
      std::map<std::int64_t, storage::RigPoseRow> poses;
      for (const auto& p : store.rig_poses(seq.id)) poses[p.frame.value] = p;
      // Mocap labels per frame (world frame; NaN where missing).
      std::vector<std::optional<Labels>> mocap(frames.size());
      std::vector<Labels> mocap_frames;
      for (std::size_t i = 0; i < frames.size(); ++i) {
        Labels l;
        l.fill(Vec3::Constant(std::nan("")));
        bool any = false;
        for (const auto& j : store.mocap_joints(frames[i].id))
          if (j.source.rfind("mocap:", 0) == 0) {
            l[static_cast<std::size_t>(j.label)] = j.position_in_world_m;
            any = true;
          }
        if (any) {
          mocap[i] = l;
          mocap_frames.push_back(l);
        }
      }
      if (mocap_frames.empty())
        throw_input_error(where, "no mocap joints in the store: run annotate first (the tracker's head frame and "
                          "the subject's bone lengths come from the mocap)");
      // Every fisheye image path of every frame, checked before anything is written.
      std::vector<std::vector<std::string>> image_paths(frames.size(), std::vector<std::string>(cams.size()));
      for (std::size_t i = 0; i < frames.size(); ++i)
        for (const auto& im : store.frame_images(frames[i].id))
          for (std::size_t c = 0; c < cams.size(); ++c)
            if (im.camera.value == cams[c].id.value && im.status == storage::ImageStatus::kOk) image_paths[i][c] = im.image_path;

      // The body: bone lengths from the mocap, the mount from per-frame fits.
      tracker::BodyModel body(tracker::shape_from_labels(mocap_frames));
      std::vector<Rigid3> heads;
      std::vector<std::optional<Labels>> rig_labels(frames.size());
      std::vector<std::size_t> usable;
      for (std::size_t i = 0; i < frames.size(); ++i) {
        const auto p = poses.find(frames[i].id.value);
        if (!mocap[i] || p == poses.end() || !p->second.world_from_rig || p->second.status != storage::RigPoseStatus::kOk)
          continue;
        bool images = true;
        for (const auto& path : image_paths[i]) images = images && !path.empty();
        if (!images) continue;
        const Rigid3 rig_from_world = p->second.world_from_rig->inverse();
        Labels x;
        for (int l = 0; l < kNumLabels; ++l)
          x[static_cast<std::size_t>(l)] = rig_from_world * (*mocap[i])[static_cast<std::size_t>(l)];
        rig_labels[i] = x;
        heads.push_back(tracker::fit_pose_to_labels(body, x).frame_from_head);
        usable.push_back(i);
      }
      summary.frames_skipped += static_cast<int>(frames.size() - usable.size());
      if (usable.empty()) {
        int without_images = 0;
        for (const auto& paths : image_paths)
          for (const auto& p : paths) {
            if (p.empty()) {
              ++without_images;
              break;
            }
          }
        throw_input_error(where, "no frame can be tracked: {} of {} frames lack a fisheye image, the others a rig pose "
                          "(track-rig) or mocap (annotate)", without_images, frames.size());
      }
      ++summary.sequences;
      const Rigid3 rig_from_head = mean_rigid(heads);
      const auto mocap_pose = [&](std::size_t i) {
        tracker::LabelFitResult start;
        start.frame_from_head = rig_from_head;
        tracker::LabelFitOptions held;
        held.fix_head = true;
        return tracker::fit_pose_to_labels(body, *rig_labels[i], start, held).pose;
      };
      const auto load_views = [&](std::size_t i) {
        std::vector<tracker::TrackerView> views;
        for (std::size_t c = 0; c < cams.size(); ++c) {
          tracker::TrackerView v;
          v.camera = cams[c].model;
          v.head_from_camera = rig_from_head.inverse() * cams[c].rig_from_camera;
          v.image_bgr8 = read_frame(root / image_paths[i][c]);  // a still, or "<video>#<frame>"
          views.push_back(std::move(v));
        }
        return views;
      };

      // Personalised colours and the backdrop, from the first usable frame.
      tracker::TrackerOptions topt = options.tracker;
      {
        const std::size_t i = usable.front();
        const auto views = load_views(i);
        const tracker::PosedBody posed = body.forward(Rigid3::identity(), mocap_pose(i));
        std::array<std::array<std::vector<double>, 3>, tracker::kNumGarments> samples;
        std::array<std::vector<double>, 3> backdrop;
        for (const auto& v : views) {
          tracker::RenderOptions ro;
          ro.want_colour = false;
          const auto r = tracker::render(posed, v.camera, v.head_from_camera.inverse(), ro);
          cv::Mat alpha_bg;
          if (options.backdrop_alpha) alpha_bg = options.backdrop_alpha(v.image_bgr8);
          for (int y = 0; y < v.image_bgr8.rows; y += 2)
            for (int x = 0; x < v.image_bgr8.cols; x += 2) {
              if (!r.valid.at<std::uint8_t>(y, x)) continue;
              const cv::Vec3b px = v.image_bgr8.at<cv::Vec3b>(y, x);
              const int g = r.garment_id.at<std::uint8_t>(y, x);
              if (g > 0 && r.alpha.at<float>(y, x) >= 0.9f)
                for (int ch = 0; ch < 3; ++ch) samples[static_cast<std::size_t>(g)][static_cast<std::size_t>(ch)].push_back(px[2 - ch] / 255.0);
              if (!alpha_bg.empty() && alpha_bg.at<float>(y, x) < 0.05f && r.alpha.at<float>(y, x) < 0.01f)
                for (int ch = 0; ch < 3; ++ch) backdrop[static_cast<std::size_t>(ch)].push_back(px[2 - ch] / 255.0);
            }
        }
        tracker::Appearance look = body.appearance();
        for (int g = 1; g < tracker::kNumGarments; ++g)
          if (samples[static_cast<std::size_t>(g)][0].size() >= 20)
            for (int ch = 0; ch < 3; ++ch)
              look.colour_rgb[static_cast<std::size_t>(g)][ch] = median_of(samples[static_cast<std::size_t>(g)][static_cast<std::size_t>(ch)]);
        body.set_appearance(look);
        if (backdrop[0].size() >= 100)
          topt.energy.background_rgb = Vec3(median_of(backdrop[0]), median_of(backdrop[1]), median_of(backdrop[2]));
        else if (topt.energy.colour_term == tracker::ColourTerm::kComposite)
          throw_input_error(where, "the composite colour term needs the backdrop's colour, and no backdrop was found "
                            "in frame {}", frames[i].row.index);
      }
      const nlohmann::json settings = settings_json(options, topt.energy.background_rgb.has_value());

      // Resume: what is stored with these settings.
      std::map<std::int64_t, storage::BodyPoseRow> done;
      for (auto& r : store.body_poses(seq.id))
        if (r.settings == settings) done[r.frame.value] = r;
      Progress progress("track-body " + seq.row.name, static_cast<std::int64_t>(usable.size()), "frames", options.quiet);
      std::optional<tracker::Pose> prev1, prev2;
      const storage::FrameRange range =
          options.shard ? options.shard->range_of(seq.id) : storage::FrameRange{0, seq.row.num_frames};
      const int64_t restart = options.restart_every_frames;
      int64_t chunk = -1;
      for (const std::size_t i : usable) {
        const FrameId fid = frames[i].id;
        if (!range.contains(frames[i].row.index)) {  // another shard's
          progress.advance();
          continue;
        }
        if (const int64_t c = restart > 0 ? frames[i].row.index / restart : 0; c != chunk) {
          chunk = c;  // a chunk starts as the sequence does
          prev1.reset();
          prev2.reset();
        }
        if (auto it = done.find(fid.value); it != done.end()) {
          prev2 = prev1;
          tracker::Pose p;
          p.theta_rad = it->second.theta_rad;
          prev1 = p;
          ++summary.frames_resumed;
          progress.advance();
          continue;
        }
        const auto views = load_views(i);
        tracker::PoseEnergy energy(body, views, topt.energy);
        if (detections) energy.set_detections(detections->for_frame(static_cast<int>(frames[i].row.index), cam_names));
        if (prev1) energy.set_previous_poses(prev1, prev2 ? prev2 : prev1);
        const tracker::Pose annotation = mocap_pose(i);
        const tracker::Pose start = options.init == BodyInit::kMocap || !prev1
                                        ? jittered(annotation, options, frames[i].row.index)
                                        : *prev1;
        const tracker::FrameResult r = tracker::solve_pose(energy, start, topt, static_cast<std::uint64_t>(frames[i].row.index));
        // The same energy at the annotation's pose (the mocap's, fitted with the
        // mount held): validate and the QC report set the two side by side.
        const tracker::EnergyTerms at_annotation = energy.evaluate(annotation);
        storage::BodyPoseRow annotation_row;
        annotation_row.frame = fid;
        annotation_row.source = "annotation";
        annotation_row.theta_rad = annotation.theta_rad;
        annotation_row.rig_from_head = rig_from_head;
        annotation_row.energy_colour = at_annotation.colour;
        annotation_row.energy_detection = at_annotation.detection;
        annotation_row.energy_pose = at_annotation.pose;
        annotation_row.energy_smooth = at_annotation.smooth;
        annotation_row.settings = settings;
        storage::BodyPoseRow row;
        row.frame = fid;
        row.theta_rad = r.pose.theta_rad;
        row.rig_from_head = rig_from_head;
        row.energy_colour = r.energy.colour;
        row.energy_detection = r.energy.detection;
        row.energy_pose = r.energy.pose;
        row.energy_smooth = r.energy.smooth;
        row.iterations = r.iterations;
        row.converged = r.converged;
        row.settings = settings;
        const Rigid3 world_from_head = *poses.at(fid.value).world_from_rig * rig_from_head;
        std::vector<storage::MocapJointRow> joints;
        for (int l = 0; l < kNumLabels; ++l)
          joints.push_back({fid, static_cast<Label>(l), world_from_head * r.labels_in_head[static_cast<std::size_t>(l)], "tracker"});
        storage::Transaction tx(store);
        const storage::BodyPoseRow rows[2] = {row, annotation_row};
        store.upsert_body_poses(std::span<const storage::BodyPoseRow>(rows, 2));
        store.upsert_mocap_joints(joints);
        tx.commit();
        prev2 = prev1;
        prev1 = r.pose;
        ++summary.frames_tracked;
        summary.converged += r.converged ? 1 : 0;
        seconds += r.seconds;
        progress.advance();
      }
      progress.finish();
    }
  }
  if (summary.frames_tracked > 0) summary.seconds_per_frame = seconds / summary.frames_tracked;
  return summary;
}

}  // namespace egocap::validate
