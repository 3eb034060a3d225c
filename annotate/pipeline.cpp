#include "annotate/pipeline.h"

#include <algorithm>
#include <cmath>
#include <map>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "annotate/girth_fit.h"
#include "annotate/labels.h"
#include "annotate/mapping.h"
#include "annotate/mocap.h"
#include "annotate/sequence_mocap.h"
#include "core/camera_io.h"
#include "core/error.h"
#include "core/frame_source.h"
#include "core/json_io.h"
#include "core/progress.h"
#include "core/random.h"
#include "tracker/body_model.h"

namespace egocap::annotate {

nlohmann::json AnnotateOptions::to_json() const {
  return {{"mapping", mapping},
          {"units", units},
          {"axes", axes},
          {"mocap_offset_s", mocap_offset_s},
          {"allow_partial_mocap", allow_partial_mocap},
          {"occlusion", occlusion},
          {"min_transmittance", occlusion_options.min_transmittance},
          {"mirror", mirror},
          {"mirror_from", mirror_from},
          {"mirror_to", mirror_to},
          {"rig_file", rig_file},
          {"girth_scale", girth_scale ? nlohmann::json(*girth_scale) : nlohmann::json(nullptr)},
          {"fit_girth", fit_girth && silhouette_alpha != nullptr},
          {"girth_fit_frames", girth_fit_frames},
          {"max_rig_disagreement_fraction", max_rig_disagreement_fraction}};
}

std::string AnnotateSummary::brief() const {
  std::string text = fmt::format(
      "annotate: {} sequences ({} skipped), {} frames, {} label rows written; originals: {} visible, {} occluded, {} "
      "not labelled; {} frames without rig pose",
      sequences, sequences_skipped, frames, labels_written, visible, occluded, not_labelled, frames_without_rig_pose);
  if (frames_rig_pose_rejected > 0)
    text += fmt::format(" ({} of them: the rig pose disagrees with the mocap's head)", frames_rig_pose_rejected);
  for (const auto& g : girths) text += fmt::format("; {} girth {:.3f} ({})", g.sequence, g.scale, g.how);
  return text;
}

namespace {

/// Where a sequence's mocap clock and world come from: its stored registration
/// (egocap register-mocap) or the options' --mocap-offset and --axes.
struct MocapPlacement {
  bool registered = false;
  double offset_s = 0;
  Rigid3 world_from_mocap;
  double scale = 1;

  /// The job's parameters: the options, plus the registration when one is used
  /// (a new registration is a new job, which overwrites the labels).
  nlohmann::json job_params(const AnnotateOptions& o) const {
    nlohmann::json j = o.to_json();
    if (registered)
      j["mocap_registration"] = {
          {"offset_s", offset_s}, {"world_from_mocap", rigid_to_json(world_from_mocap)}, {"scale", scale}};
    return j;
  }
  /// What placed the mocap, for messages that ask the user to check it.
  std::string describe(const AnnotateOptions& o) const {
    if (registered)
      return fmt::format("the stored mocap registration (offset {:.4f} s, scale {:.5f}: egocap register-mocap) and "
                         "--units (now '{}')",
                         offset_s, scale, o.units);
    return fmt::format("--axes (now '{}'), --units (now '{}') and --mocap-offset (now {} s)", o.axes, o.units,
                       o.mocap_offset_s);
  }
};

MocapPlacement mocap_placement(const storage::Store& store, const SequenceMocap& w, const AnnotateOptions& o,
                               const std::string& where) {
  MocapPlacement p;
  std::optional<storage::MocapRegistrationRow> reg;
  if (o.mocap_registration != MocapRegistrationUse::kIgnore) reg = store.mocap_registration(w.sequence.id);
  if (!reg) {
    if (o.mocap_registration == MocapRegistrationUse::kRequire)
      throw_input_error(where,
                        "no mocap registration is stored for this sequence: run `egocap register-mocap --db {}` "
                        "first, or pass --mocap-registration none with --axes and --mocap-offset",
                        store.path().string());
    p.offset_s = o.mocap_offset_s;
    p.world_from_mocap = world_from_mocap_axes(o.axes, "--axes");
    return p;
  }
  if (o.mocap_registration == MocapRegistrationUse::kAuto && o.placement_given)
    throw_input_error(where,
                      "a mocap registration is stored for this sequence (offset {:.4f} s, by egocap register-mocap) "
                      "and --axes or --mocap-offset were given too: drop them to use the registration, or pass "
                      "--mocap-registration none to place the mocap by them instead",
                      reg->offset_s);
  if (reg->mocap_source != w.mocap_file_in_manifest)
    throw_input_error(where,
                      "the stored mocap registration was made from '{}', but the sequence's mocap is now '{}': run "
                      "egocap register-mocap again",
                      reg->mocap_source, w.mocap_file_in_manifest);
  const auto units_it = reg->settings.find("units");  // a store another tool wrote may hold anything there
  const std::string reg_units =
      units_it != reg->settings.end() && units_it->is_string() ? units_it->get<std::string>() : std::string("?");
  if (reg_units != o.units)
    throw_input_error(where,
                      "the stored mocap registration read the mocap with --units '{}', annotate reads it with '{}': "
                      "give annotate the same units (the registration's scale and translation are in those units' "
                      "metres), or run egocap register-mocap again",
                      reg_units, o.units);
  p.registered = true;
  p.offset_s = reg->offset_s;
  p.world_from_mocap = reg->world_from_mocap;
  p.scale = reg->scale;
  return p;
}


/// Fisheye views for the girth fit: up to `n` frames spread over the sequence
/// with an ok rig pose and mocap, every camera whose image reads. What reading
/// each image found is appended to `checks` (for the store: a file that does
/// not decode is then skipped by every stage).
std::vector<SilhouetteView> silhouette_views(const storage::Store& store, const std::filesystem::path& root,
                                             const std::vector<storage::Stored<storage::FrameId, storage::FrameRow>>& frames,
                                             const std::vector<std::optional<Labels3d>>& labels3d,
                                             const std::vector<TorsoJoints>& torso,
                                             const std::map<int64_t, storage::RigPoseRow>& poses,
                                             const std::vector<std::pair<storage::CameraId, RigCamera>>& cams,
                                             const AnnotateOptions& options,
                                             std::vector<storage::ImageCheckRow>& checks) {
  std::vector<size_t> usable;
  for (size_t i = 0; i < frames.size(); ++i) {
    const auto p = poses.find(frames[i].id.value);
    if (labels3d[i] && p != poses.end() && p->second.world_from_rig && p->second.status == storage::RigPoseStatus::kOk)
      usable.push_back(i);
  }
  std::vector<SilhouetteView> views;
  const size_t n = std::min(usable.size(), static_cast<size_t>(std::max(0, options.girth_fit_frames)));
  for (size_t k = 0; k < n; ++k) {
    const size_t i = usable[(2 * k + 1) * usable.size() / (2 * n)];  // centres of n equal parts
    const auto images = store.frame_images(frames[i].id);
    const Rigid3& world_from_rig = *poses.at(frames[i].id.value).world_from_rig;
    for (const auto& [cam_id, cam] : cams) {
      for (const auto& im : images) {
        if (im.camera.value != cam_id.value || im.status != storage::ImageStatus::kOk || im.image_path.empty()) continue;
        const std::filesystem::path path = root / im.image_path;
        cv::Mat bgr;
        try {
          bgr = read_frame(path);  // a still, or "<video>#<frame>"
          checks.push_back({im.frame, im.camera, storage::ImageStatus::kOk, bgr.cols, bgr.rows, {}});
        } catch (const Error& e) {
          spdlog::warn("annotate: girth fit skips {}: {}", path.string(), e.what());
          checks.push_back({im.frame, im.camera,
                            frame_file_exists(path) ? storage::ImageStatus::kUnreadable
                                                    : storage::ImageStatus::kMissing,
                            0, 0, fmt::format("annotate: {}", e.what())});
          continue;
        }
        SilhouetteView v;
        v.camera = cam.model;
        v.cam_from_world = (world_from_rig * cam.rig_from_camera).inverse();
        v.labels_in_world = *labels3d[i];
        v.torso_in_world = torso[i];
        v.alpha = options.silhouette_alpha(bgr);
        if (v.alpha.size() != bgr.size() || v.alpha.type() != CV_32F) continue;
        views.push_back(std::move(v));
      }
    }
  }
  return views;
}

/// The 24 rotations an axes spec can name, as specs ("xyz", "x-zy", ...).
std::vector<std::string> all_axes_specs() {
  std::vector<std::string> out;
  const std::string axes = "xyz";
  std::string perm = axes;
  do {
    for (int signs = 0; signs < 8; ++signs) {
      std::string spec;
      for (int k = 0; k < 3; ++k) spec += std::string(signs & (1 << k) ? "-" : "") + perm[k];
      Mat3 r = Mat3::Zero();
      for (int k = 0; k < 3; ++k) r(k, perm[k] - 'x') = signs & (1 << k) ? -1 : 1;
      if (r.determinant() > 0) out.push_back(spec);
    }
  } while (std::next_permutation(perm.begin(), perm.end()));
  return out;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

/// The mocap's head must stay near the rig's fisheye cameras (the rig is worn
/// on the head) in every frame with a rig pose: otherwise the mocap is not in
/// the studio's frame, and every label would be off while still "visible".
/// InputError naming the worst frame, the distances, and the options that
/// place the mocap (with the axes spec that would fit best, when one does).
/// Returns the frames (positions in `frames`) beyond the limit when they are
/// few enough to be glitches (AnnotateOptions::max_rig_disagreement_fraction).
std::vector<size_t> check_mocap_near_rig(const std::vector<std::optional<Labels3d>>& labels3d,
                          const std::vector<storage::Stored<storage::FrameId, storage::FrameRow>>& frames,
                          const std::map<int64_t, storage::RigPoseRow>& poses,
                          const std::vector<std::pair<storage::CameraId, RigCamera>>& cams,
                          const MocapPlacement& placement, const AnnotateOptions& options, const std::string& where) {
  if (!(options.max_head_to_rig_m > 0)) return {};
  const Rigid3& world_from_mocap = placement.world_from_mocap;
  Vec3 rig_from_centre = Vec3::Zero();  // the cameras' mean centre, rig frame
  for (const auto& c : cams) rig_from_centre += c.second.rig_from_camera.translation / static_cast<double>(cams.size());
  struct Sample {
    size_t frame;
    Vec3 head_in_mocap, centre_in_world;
  };
  std::vector<Sample> samples;
  for (size_t i = 0; i < frames.size(); ++i) {
    const auto p = poses.find(frames[i].id.value);
    if (!labels3d[i] || p == poses.end() || !p->second.world_from_rig ||
        p->second.status == storage::RigPoseStatus::kMissing)
      continue;
    samples.push_back({i, (1.0 / placement.scale) * (world_from_mocap.inverse() * (*labels3d[i])[static_cast<int>(Label::kHead)]),
                       *p->second.world_from_rig * rig_from_centre});
  }
  if (samples.empty()) return {};
  const auto distances = [&](const Rigid3& w_from_m, double scale) {
    std::vector<double> d;
    for (const auto& s : samples) d.push_back((w_from_m * (scale * s.head_in_mocap) - s.centre_in_world).norm());
    return d;
  };
  const std::vector<double> d = distances(world_from_mocap, placement.scale);
  size_t worst = 0;
  int beyond = 0;
  for (size_t k = 0; k < d.size(); ++k) {
    if (d[k] > d[worst]) worst = k;
    beyond += d[k] > options.max_head_to_rig_m;
  }
  if (beyond == 0) return {};
  const int tolerated = std::max(
      1, static_cast<int>(std::floor(options.max_rig_disagreement_fraction * static_cast<double>(samples.size()))));
  const double median_m = median(d);
  if (options.max_rig_disagreement_fraction > 0 && beyond <= tolerated && median_m <= options.max_head_to_rig_m) {
    std::vector<size_t> glitches;
    std::string listed;
    for (size_t k = 0; k < d.size(); ++k)
      if (d[k] > options.max_head_to_rig_m) {
        glitches.push_back(samples[k].frame);
        if (glitches.size() <= 10)
          listed += fmt::format("{}{} ({:.2f} m)", glitches.size() > 1 ? ", " : "", frames[samples[k].frame].row.index, d[k]);
      }
    spdlog::warn("annotate: {}: the mocap's head is beyond {:.2f} m of the tracked rig's fisheye cameras in {} of {} "
                 "frames with a rig pose (median {:.2f} m): frame {}{}; their rig pose or mocap is wrong there, so "
                 "they are left unlabelled",
                 where, options.max_head_to_rig_m, beyond, samples.size(), median_m, listed,
                 glitches.size() > 10 ? ", ..." : "");
    return glitches;
  }
  if (placement.registered)
    throw_input_error(where,
                      "the mocap's head is {:.2f} m from the tracked rig's fisheye cameras at frame {} ({} of {} frames "
                      "with a rig pose beyond {:.2f} m, median {:.2f} m) with {}: rerun egocap register-mocap "
                      "(the rig poses or the mocap changed since?), or pass --mocap-registration none with --axes and "
                      "--mocap-offset",
                      d[worst], frames[samples[worst].frame].row.index, beyond, samples.size(), options.max_head_to_rig_m,
                      median(d), placement.describe(options));
  // Which axes specs would keep the head near the rig in every frame (a hint,
  // not a fix: a subject who stays near the studio's origin fits several that
  // differ by a turn about the vertical), best median first.
  std::vector<std::pair<double, std::string>> fits;
  for (const auto& spec : all_axes_specs()) {
    const std::vector<double> e = distances(world_from_mocap_axes(spec, "axes"), 1.0);
    if (*std::max_element(e.begin(), e.end()) <= options.max_head_to_rig_m) fits.push_back({median(e), spec});
  }
  std::sort(fits.begin(), fits.end());
  std::string hint;
  for (size_t k = 0; k < fits.size() && k < 4; ++k)
    hint += fmt::format("{}{} (median {:.2f} m)", k ? ", " : "; within the limit in every frame with ",
                        fits[k].second, fits[k].first);
  throw_input_error(where,
                    "the mocap's head is {:.2f} m from the tracked rig's fisheye cameras at frame {} ({} of {} frames "
                    "with a rig pose beyond {:.2f} m, median {:.2f} m): the mocap is not in the studio's frame; check "
                    "--axes (now '{}'; y_up reads a Y-up mocap into the Z-up studio, z_up a mocap whose world is "
                    "already the studio's{}), --units (now '{}') and --mocap-offset (now {} s)",
                    d[worst], frames[samples[worst].frame].row.index, beyond, samples.size(), options.max_head_to_rig_m,
                    median(d), options.axes, hint, options.units, options.mocap_offset_s);
}

/// How many of the labels of frames with a rig pose change visibility between
/// two girths (the cost of a girth decision), and of how many.
std::pair<int64_t, int64_t> visibility_changes(const tracker::BodyModel& body_model,
                                               const std::vector<std::optional<Labels3d>>& labels3d,
                                               const std::vector<TorsoJoints>& torso,
                                               const std::vector<storage::Stored<storage::FrameId, storage::FrameRow>>& frames,
                                               const std::map<int64_t, storage::RigPoseRow>& poses,
                                               const std::vector<std::pair<storage::CameraId, RigCamera>>& cams,
                                               const JointGirths& a, const JointGirths& b,
                                               const OcclusionOptions& occlusion) {
  int64_t changed = 0, total = 0;
  for (size_t i = 0; i < frames.size(); ++i) {
    const auto p = poses.find(frames[i].id.value);
    if (!labels3d[i] || p == poses.end() || !p->second.world_from_rig ||
        p->second.status == storage::RigPoseStatus::kMissing)
      continue;
    const OcclusionBody body_a(body_model, *labels3d[i], a, torso[i]), body_b(body_model, *labels3d[i], b, torso[i]);
    for (const auto& c : cams) {
      const Labels2d la = project_labels(*labels3d[i], *p->second.world_from_rig, c.second, &body_a, occlusion);
      const Labels2d lb = project_labels(*labels3d[i], *p->second.world_from_rig, c.second, &body_b, occlusion);
      for (int l = 0; l < kNumLabels; ++l) {
        changed += la[l].visibility != lb[l].visibility;
        ++total;
      }
    }
  }
  return {changed, total};
}

}  // namespace

AnnotateSummary run_annotate(storage::Store& store, const AnnotateOptions& options) {
  AnnotateSummary summary;
  const MocapMapping mapping = load_mapping(options.mapping);
  (void)world_from_mocap_axes(options.axes, "--axes");  // a bad spec is an error before any work
  std::map<std::string, Rigid3> rig_file_cams;
  if (!options.rig_file.empty()) {
    const nlohmann::json rj = read_json_file(options.rig_file);
    if (!rj.contains("cameras") || !rj.at("cameras").is_array())
      throw_input_error(options.rig_file, "field /cameras: expected an array of {{name, rig_from_camera}}");
    for (const auto& c : rj.at("cameras"))
      rig_file_cams[c.at("name").get<std::string>()] =
          rigid_from_json(c.at("rig_from_camera"), options.rig_file + ": camera " + c.at("name").get<std::string>());
  }
  const tracker::BodyModel body_model;  // sizes of the occlusion body (scaled to the mocap)
  if (options.girth_scale && !(*options.girth_scale > 0.0))
    throw_input_error("--girth", "expected a positive girth scale, got {}", *options.girth_scale);

  // Collect work.
  const std::vector<SequenceMocap> work =
      sequences_with_mocap(store, options.session, options.sequence, "annotate", &summary.sequences_skipped);
  int64_t total_frames = 0;
  for (const auto& w : work) total_frames += w.sequence.row.num_frames;
  Progress progress("annotate", total_frames, "frames", options.quiet);

  for (const auto& w : work) {
    const std::string where = fmt::format("{}: sequence '{}'", store.path().string(), w.sequence.row.name);
    // The options are part of the job's name: re-running with other options (a corrected
    // offset) is a new job that overwrites the labels; the same options resume.
    // Where the mocap's clock and world come from: the stored registration
    // (egocap register-mocap) or the options' offset and axes.
    const MocapPlacement placement = mocap_placement(store, w, options, where);
    const nlohmann::json params = placement.job_params(options);
    // FNV-1a, not std::hash: the name must be the same from every compiler and standard
    // library, or a store resumed by another build would not find its job.
    const std::string whole_job =
        fmt::format("annotate:{}/{}@{:016x}", w.session_name, w.sequence.row.name, fnv1a64(params.dump()));
    const storage::FrameRange range =
        options.shard ? options.shard->range_of(w.sequence.id) : storage::FrameRange{0, w.sequence.row.num_frames};
    const std::string job_name = options.shard ? options.shard->job_name(whole_job) : whole_job;
    const storage::JobResume job = store.begin_or_resume_job(
        job_name,
        options.shard ? options.shard->job_params(params, whole_job, range, w.sequence.row.num_frames) : params);
    if (job.status == storage::JobStatus::kDone) {
      ++summary.sequences_skipped;
      progress.advance(w.sequence.row.num_frames);
      continue;
    }
    if (options.shard && range.empty()) {  // none of this sequence's frames in the shard
      store.finish_job(job.id, storage::JobStatus::kDone);
      progress.advance(w.sequence.row.num_frames);
      continue;
    }
    try {
      // Cameras.
      std::vector<std::pair<storage::CameraId, RigCamera>> cams;
      for (const auto& c : store.cameras(w.session)) {
        if (c.row.kind != storage::CameraKind::kFisheye) continue;
        std::optional<Rigid3> rig_from_camera = c.row.rig_from_camera;
        if (!rig_from_camera && rig_file_cams.count(c.row.name)) rig_from_camera = rig_file_cams.at(c.row.name);
        if (!rig_from_camera)
          throw_input_error(where, "fisheye camera '{}' has no rig_from_camera (run hand-eye calibration, or give a rig file)",
                            c.row.name);
        cams.push_back({c.id, RigCamera{c.row.name, camera_model_from_json(c.row.model, where + ": camera " + c.row.name),
                                        *rig_from_camera}});
      }
      if (cams.empty()) throw_input_error(where, "the session has no fisheye cameras");
      for (size_t a = 0; a < cams.size(); ++a)
        for (size_t b = a + 1; b < cams.size(); ++b)
          if (camera_model_to_json(cams[a].second.model) == camera_model_to_json(cams[b].second.model))
            spdlog::warn("annotate: {}: fisheye cameras '{}' and '{}' have the same lens model (one calibration file "
                         "for both?); two lenses are never calibrated identically",
                         where, cams[a].second.name, cams[b].second.name);
      int from = -1, to = -1;
      if (options.mirror) {
        for (size_t i = 0; i < cams.size(); ++i) {
          const std::string& n = cams[i].second.name;
          if (options.mirror_from.empty() ? n.find("right") != std::string::npos : n == options.mirror_from)
            from = static_cast<int>(i);
          if (options.mirror_to.empty() ? n.find("left") != std::string::npos : n == options.mirror_to)
            to = static_cast<int>(i);
        }
        if ((from < 0 || to < 0) && (!options.mirror_from.empty() || !options.mirror_to.empty()))
          throw_input_error(where, "mirroring: camera '{}' or '{}' not found", options.mirror_from, options.mirror_to);
      }
      // Mocap.
      MocapReadOptions mo;
      mo.format = w.mocap_format;
      mo.units = options.units;
      const MocapClip clip = load_mocap(w.mocap_file, mo);
      const ResolvedMapping resolved = resolve_mapping(mapping, clip);
      for (const auto& c : coincident_labels(resolved, clip)) {
        const LabelSource& a = mapping.labels[static_cast<int>(c.a)];
        const LabelSource& b = mapping.labels[static_cast<int>(c.b)];
        spdlog::warn("annotate: {}: mapping '{}' puts labels '{}' ('{}') and '{}' ('{}') on one point ({:.2g} mm apart "
                     "at most over {} frames of {}): one of them names the wrong point (a joint with OFFSET 0 0 0?)",
                     where, mapping.name, label_name(c.a), a.a, label_name(c.b), b.a, 1e3 * c.max_distance_m,
                     c.frames, clip.source());
      }
      const auto frames = store.frames(w.sequence.id);
      std::vector<double> times;
      for (const auto& f : frames) times.push_back(f.row.timestamp_s);
      SyncOptions so;
      so.mocap_offset_s = placement.offset_s;
      so.allow_partial = options.allow_partial_mocap;
      so.world_from_mocap = placement.world_from_mocap;
      so.mocap_scale = placement.scale;
      for (const auto& skipped : resolved.skipped_body_joints)
        spdlog::info("annotate: {}: mapping {}: {}; the occlusion body places it from the labels", where, mapping.name,
                     skipped);
      std::vector<TorsoJoints> torso;
      const auto labels3d = sync_labels(clip, resolved, times, so, where, &torso);
      // Rig poses by frame id.
      std::map<int64_t, storage::RigPoseRow> poses;
      for (auto& p : store.rig_poses(w.sequence.id)) poses.emplace(p.frame.value, p);
      const std::string source = "mocap:" + w.mocap_file.filename().string();
      for (const size_t i : check_mocap_near_rig(labels3d, frames, poses, cams, placement, options, where)) {
        poses.erase(frames[i].id.value);  // for the girth fit and the labels alike: no rig pose
        ++summary.frames_rig_pose_rejected;
      }
      // The subject's build for the occlusion body.
      AnnotateSummary::Girth girth{w.session_name + "/" + w.sequence.row.name, 1.0, uniform_girth(1.0), "default", std::nullopt};
      if (options.girth_scale) {
        girth.scale = *options.girth_scale;
        girth.joints = uniform_girth(girth.scale);
        girth.how = "given";
      } else if (options.occlusion && options.fit_girth && options.silhouette_alpha) {
        std::vector<storage::ImageCheckRow> checks;
        const auto views = silhouette_views(store, store.get_session(w.session).root_path, frames, labels3d, torso, poses,
                                           cams, options, checks);
        store.record_image_checks(checks);
        if (views.empty()) {
          spdlog::warn("annotate: {}: no fisheye image to fit the subject's girth to; the model's proportions are used",
                       girth.sequence);
        } else {
          const GirthFitResult fit = fit_girth_scale(body_model, views);
          girth.soft_iou = fit.soft_iou;
          const std::string figures =
              fmt::format("{} fisheye silhouettes: girth {:.3f}, chest {:.3f}, area ratio {:.3f}, soft IoU {:.3f}{}{}",
                          fit.views, fit.girth_scale, fit.joint_girths[static_cast<int>(Joint::kSpineUpper)],
                          fit.area_ratio, fit.soft_iou, fit.segment_sweeps > 0 ? "; segments: " : "",
                          fit.segments_brief());
          if (fit.verdict == GirthFitVerdict::kMismatch)
            throw_input_error(where,
                              "girth fit to {}: {}; the mocap does not match the fisheye images: check {}, and "
                              "that the frames show the subject on green screen (--no-girth-fit skips the fit)",
                              figures, fit.reason, placement.describe(options));
          if (fit.verdict == GirthFitVerdict::kNotEvidence) {
            const auto [changed, total] = visibility_changes(body_model, labels3d, torso, frames, poses, cams,
                                                             girth.joints, fit.joint_girths, options.occlusion_options);
            girth.how = fmt::format("default: the fit to {} was rejected ({}); it would have changed the visibility "
                                    "of {} of {} labels",
                                    figures, fit.reason, changed, total);
            spdlog::warn("annotate: {}: girth fit rejected, not evidence of the subject's build ({}); the model's "
                         "proportions (girth 1) are used instead of the fitted {:.3f} (chest {:.3f}), which would have "
                         "changed the visibility of {} of {} labels; give --girth to set the build",
                         girth.sequence, fit.reason, fit.girth_scale,
                         fit.joint_girths[static_cast<int>(Joint::kSpineUpper)], changed, total);
          } else {
            girth.scale = fit.girth_scale;
            girth.joints = fit.joint_girths;
            girth.how = "fitted to " + figures;
          }
        }
      }
      if (options.occlusion) spdlog::info("annotate: {}: girth scale {:.3f} ({})", girth.sequence, girth.scale, girth.how);
      summary.girths.push_back(girth);

      size_t start = 0, stop = frames.size();
      while (start < frames.size() && (frames[start].row.index < job.cursor || frames[start].row.index < range.begin))
        ++start;
      while (stop > start && frames[stop - 1].row.index >= range.end) --stop;
      progress.advance(static_cast<int64_t>(frames.size() - (stop - start)));
      std::vector<storage::Label2dRow> rows;
      std::vector<storage::MocapJointRow> joints;
      for (size_t b = start; b < stop; b += options.batch_frames) {
        const size_t e = std::min(stop, b + options.batch_frames);
        rows.clear();
        joints.clear();
        for (size_t i = b; i < e; ++i) {
          const storage::FrameId fid = frames[i].id;
          const auto pit = poses.find(fid.value);
          const storage::RigPoseRow* pose =
              pit != poses.end() && pit->second.world_from_rig && pit->second.status != storage::RigPoseStatus::kMissing
                  ? &pit->second
                  : nullptr;
          uint32_t flags = 0;
          if (pose && pose->status == storage::RigPoseStatus::kSingleView) flags |= storage::label_flags::kWeakRigPose;
          if (pose && pose->status == storage::RigPoseStatus::kInterpolated)
            flags |= storage::label_flags::kInterpolatedRigPose;
          if (!pose) ++summary.frames_without_rig_pose;
          std::optional<OcclusionBody> body;
          if (labels3d[i]) {
            for (int l = 0; l < kNumLabels; ++l)
              joints.push_back({fid, static_cast<Label>(l), (*labels3d[i])[l], source});
            if (options.occlusion && pose) body.emplace(body_model, *labels3d[i], girth.joints, torso[i]);
          }
          std::vector<Labels2d> per_cam(cams.size());
          for (size_t c = 0; c < cams.size(); ++c) {
            per_cam[c] = pose && labels3d[i] ? project_labels(*labels3d[i], *pose->world_from_rig, cams[c].second,
                                                              body ? &*body : nullptr, options.occlusion_options)
                                             : unlabelled();
            for (int l = 0; l < kNumLabels; ++l) {
              const Label2d& x = per_cam[c][l];
              rows.push_back({fid, cams[c].first, std::nullopt, static_cast<Label>(l), x.uv_px, x.visibility, flags});
              if (x.visibility == Visibility::kVisible) ++summary.visible;
              else if (x.visibility == Visibility::kOccluded) ++summary.occluded;
              else ++summary.not_labelled;
            }
          }
          if (from >= 0 && to >= 0 && from != to) {
            const Labels2d m = mirror_labels(per_cam[from], image_width(cams[from].second.model));
            for (int l = 0; l < kNumLabels; ++l)
              rows.push_back({fid, cams[to].first, cams[from].first, static_cast<Label>(l), m[l].uv_px,
                              m[l].visibility, flags | storage::label_flags::kMirrored});
          }
        }
        storage::Transaction tx = store.transaction();
        store.upsert_mocap_joints(joints);
        store.upsert_labels_2d(rows);
        store.advance_job_cursor(job.id, frames[e - 1].row.index + 1);
        tx.commit();
        summary.labels_written += static_cast<int64_t>(rows.size());
        summary.frames += static_cast<int64_t>(e - b);
        progress.advance(static_cast<int64_t>(e - b));
      }
      store.finish_job(job.id, storage::JobStatus::kDone);
      ++summary.sequences;
    } catch (const Error& e) {
      try {
        store.finish_job(job.id, storage::JobStatus::kFailed, e.what());
      } catch (const Error&) {
        // The store itself failed (a full disk): the job stays 'running', which
        // resumes the same way; the first error is the one to report.
      }
      if (dynamic_cast<const JobError*>(&e))
        throw JobError(fmt::format("{}; the committed batches are kept and the job resumes from the first frame "
                                   "not done: run the same command again",
                                   e.what()));
      throw;
    }
  }
  progress.finish();
  return summary;
}

}  // namespace egocap::annotate
