#include "validate/validate.h"

#include <array>
#include <cmath>
#include <future>
#include <map>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "core/camera_io.h"
#include "core/error.h"
#include "core/frame_source.h"
#include "core/image_circle.h"
#include "core/progress.h"

namespace egocap::validate {
namespace {

/// The image checks of one sequence (validate.h), appended to `report`.
void check_images(const storage::Store& store, storage::SequenceId sequence_id, const std::string& name,
                  const ValidateOptions& o, FaultReport& report, Progress& progress) {
  const storage::SequenceRow sequence = store.get_sequence(sequence_id);
  const std::filesystem::path root = store.get_session(sequence.session).root_path;
  std::optional<storage::Stored<storage::CameraId, storage::CameraRow>> cams[2];  // left, right
  for (const auto& c : store.cameras(sequence.session)) {
    if (c.row.kind != storage::CameraKind::kFisheye) continue;
    if (c.row.name.find("left") != std::string::npos) cams[0] = c;
    if (c.row.name.find("right") != std::string::npos) cams[1] = c;
  }
  if (!cams[0] || !cams[1]) return;
  StoredFrameReader readers[2];  // one per camera: each camera's video stays open, and the two decode side by side
  struct Checked {
    int64_t index;
    OnBody own[2], crossed[2];
    /// Both cameras' labels on the body, as stored and crossed (NaN: none in an image).
    double own_fraction() const { return pooled(own); }
    double crossed_fraction() const { return pooled(crossed); }
    static double pooled(const OnBody (&v)[2]) {
      const int n = v[0].labels + v[1].labels;
      return n > 0 ? static_cast<double>(v[0].on_body + v[1].on_body) / n : NAN;
    }
  };
  std::vector<Checked> checked;
  const auto frames = store.frames(sequence_id);
  // The lens check's image circles: every camera's frames at about kLensFrames
  // places over the sequence, into one lit mask each.
  constexpr int kLensFrames = 24;
  ImageCircleMeter meters[2];
  const int64_t lens_step = std::max<int64_t>(1, static_cast<int64_t>(frames.size()) / (kLensFrames * o.image_stride));
  int64_t seen = 0;
  for (const auto& f : frames) {
    progress.advance(1);
    if (f.row.index % o.image_stride != 0) continue;
    std::string paths[2];
    for (const auto& im : store.frame_images(f.id))
      for (int k = 0; k < 2; ++k)
        if (im.camera.value == cams[k]->id.value && im.status == storage::ImageStatus::kOk) paths[k] = im.image_path;
    std::vector<Vec2> uv[2];
    for (int k = 0; k < 2; ++k)
      for (const auto& l : store.labels_2d(f.id, cams[k]->id))
        if (!l.mirrored_from && l.visibility != Visibility::kNotLabelled && l.label != Label::kHead)
          uv[k].push_back(l.uv_px);
    if (paths[0].empty() || paths[1].empty() || (uv[0].empty() && uv[1].empty())) continue;
    cv::Mat alpha[2];
    const bool for_lens = seen++ % lens_step == 0;
    // One camera's image, keyed (and added to its lens meter): each camera on its own thread.
    const auto read_and_key = [&](int k) {
      const cv::Mat image = readers[k].read(root / paths[k]);
      if (for_lens) meters[k].add(image, paths[k]);
      return o.matte(image);
    };
    try {
      // The two views' decode and key on two threads (the machine's cores).
      auto right = std::async(std::launch::async, [&] { return read_and_key(1); });
      std::optional<InputError> left_error;
      try {
        alpha[0] = read_and_key(0);
      } catch (const InputError& e) {
        left_error = e;
      }
      alpha[1] = right.get();
      if (left_error) throw *left_error;
    } catch (const InputError& e) {
      spdlog::warn("validate: {}: frame {}: {}; its images are not checked", name, f.row.index, e.what());
      continue;
    }
    const int radius = std::max(2, alpha[0].rows / 300);
    Checked c{f.row.index, {}, {}};
    for (int k = 0; k < 2; ++k) {
      c.own[k] = labels_on_body(alpha[k], uv[k], radius);
      if (alpha[1 - k].size() == alpha[k].size()) c.crossed[k] = labels_on_body(alpha[1 - k], uv[k], radius);
    }
    checked.push_back(c);
  }
  // The exchange test over the sequence, then the verdicts.
  int crossed_better = 0;
  double own_sum = 0, crossed_sum = 0;
  int scored = 0;
  for (const auto& c : checked) {
    const double own = c.own_fraction(), crossed = c.crossed_fraction();
    if (std::isnan(own) || std::isnan(crossed)) continue;
    own_sum += own, crossed_sum += crossed, ++scored;
    crossed_better += crossed >= own + 0.2 ? 1 : 0;
  }
  const bool exchanged = scored > 0 && 2 * crossed_better > scored;
  // The lens files against the image circles.
  std::array<LensCheck, 2> lens;
  {
    LensEvidence e[2];
    for (int k = 0; k < 2; ++k) {
      e[k].camera = cams[k]->row.name;
      e[k].model = camera_model_from_json(cams[k]->row.model, "camera " + cams[k]->row.name);
      if (meters[k].frames() > 0)
        if (const auto m = meters[k].measure(); m.circle) e[k].circle_centre_px = m.circle->centre_px;
    }
    lens = check_lens_files(e[0], e[1]);
    for (int k = 0; k < 2; ++k)
      if (lens[k].flagged) spdlog::warn("validate: {}: {}", name, lens[k].message);
  }
  for (const auto& c : checked) {
    for (int k = 0; k < 2; ++k) {
      if (c.own[k].labels == 0) continue;
      FrameVerdict v{c.index, "label_on_body", c.own[k].fraction(), false, "", cams[k]->row.name};
      v.flagged = c.own[k].labels >= 4 && c.own[k].fraction() < o.min_on_body;
      v.message = fmt::format("{} of {} labels on the body in {}'s image{}", c.own[k].on_body, c.own[k].labels,
                              cams[k]->row.name,
                              v.flagged ? fmt::format(" (below {:.0f} %): labels where the image shows no body",
                                                      100 * o.min_on_body)
                                        : "");
      report.verdicts.push_back(std::move(v));
    }
    for (int k = 0; k < 2; ++k)
      if (std::isfinite(lens[k].own_px))
        report.verdicts.push_back({c.index, "fisheye_lens", lens[k].own_px, lens[k].flagged, lens[k].message, cams[k]->row.name});
    if (scored == 0) continue;
    FrameVerdict x{c.index, "fisheye_images_exchanged", 0, exchanged, "", ""};
    const double own = c.own_fraction(), crossed = c.crossed_fraction();
    x.value = (std::isnan(crossed) ? 0 : crossed) - (std::isnan(own) ? 0 : own);
    x.message = exchanged ? fmt::format("{}'s labels fit {}'s images better, and the reverse, in {} of {} frames ({:.0f} % "
                                        "of the labels on the body crossed, {:.0f} % as stored): the two cameras' image "
                                        "folders (or their manifest entries) are exchanged?",
                                        cams[0]->row.name, cams[1]->row.name, crossed_better, scored,
                                        100 * crossed_sum / scored, 100 * own_sum / scored)
                          : fmt::format("labels on the body: {:+.0f} points crossed against as stored", 100 * x.value);
    report.verdicts.push_back(std::move(x));
  }
}

}  // namespace

SequenceEvidence read_sequence_evidence(const storage::Store& store, storage::SequenceId sequence_id,
                                        const std::string& name) {
  const storage::SequenceRow sequence = store.get_sequence(sequence_id);
  SequenceEvidence e;
  e.name = name;
  e.frame_rate_hz = sequence.frame_rate_hz;
  std::optional<Vec3> left, right;
  std::vector<storage::CameraId> fisheye_ids;  // e.fisheyes' order
  for (const auto& c : store.cameras(sequence.session)) {
    if (c.row.kind != storage::CameraKind::kFisheye || !c.row.rig_from_camera) continue;
    fisheye_ids.push_back(c.id);
    e.fisheyes.push_back({c.row.name, camera_model_from_json(c.row.model, "camera " + c.row.name), *c.row.rig_from_camera});
    if (c.row.name.find("left") != std::string::npos) left = c.row.rig_from_camera->translation;
    if (c.row.name.find("right") != std::string::npos) right = c.row.rig_from_camera->translation;
  }
  if (!left || !right)
    throw_input_error(name, "validate needs the two fisheye cameras' places on the rig (rig_from_camera of a fisheye "
                      "camera named '...left...' and one named '...right...'); the session has {}{}",
                      left ? "a left one only" : right ? "a right one only" : "neither",
                      " (run egocap calibrate rig, or ingest a session whose fisheye cameras have rig_from_camera)");
  e.left_camera_in_rig = *left;
  e.right_camera_in_rig = *right;
  std::map<int64_t, storage::RigPoseRow> poses;
  for (auto& p : store.rig_poses(sequence_id)) poses.emplace(p.frame.value, p);
  std::map<int64_t, storage::BodyPoseRow> tracked;  // track-body's solved poses, by frame id
  for (auto& p : store.body_poses(sequence_id, "tracker")) tracked.emplace(p.frame.value, p);
  std::map<int64_t, storage::BodyPoseRow> fitted;  // and the body at the annotation's pose
  for (auto& p : store.body_poses(sequence_id, "annotation")) fitted.emplace(p.frame.value, p);
  for (const auto& f : store.frames(sequence_id)) {
    FrameEvidence fe;
    fe.index = f.row.index;
    fe.t_s = f.row.timestamp_s;
    const auto it = poses.find(f.id.value);
    if (it != poses.end() && it->second.world_from_rig &&
        (it->second.status == storage::RigPoseStatus::kOk || it->second.status == storage::RigPoseStatus::kSingleView)) {
      fe.world_from_rig = it->second.world_from_rig;
      fe.weak_rig_pose = it->second.status == storage::RigPoseStatus::kSingleView;
    }
    std::array<Vec3, kNumLabels> labels, tracker;
    std::array<bool, kNumLabels> have{}, have_tracker{};
    for (const auto& j : store.mocap_joints(f.id)) {
      if (j.source.rfind("mocap:", 0) == 0) {
        labels[static_cast<int>(j.label)] = j.position_in_world_m;
        have[static_cast<int>(j.label)] = true;
      } else if (j.source == "tracker") {
        tracker[static_cast<int>(j.label)] = j.position_in_world_m;
        have_tracker[static_cast<int>(j.label)] = true;
      }
    }
    const auto every = [](const std::array<bool, kNumLabels>& a) {
      return std::all_of(a.begin(), a.end(), [](bool b) { return b; });
    };
    if (every(have)) fe.labels_in_world = labels;
    if (every(have_tracker)) fe.tracker_in_world = tracker;
    if (const auto t = tracked.find(f.id.value); t != tracked.end()) {
      tracker::Pose pose;
      pose.theta_rad = t->second.theta_rad;
      fe.tracker_pose = pose;
      fe.rig_from_head = t->second.rig_from_head;
      if (const auto a = fitted.find(f.id.value); a != fitted.end()) {
        tracker::Pose at_labels;
        at_labels.theta_rad = a->second.theta_rad;
        fe.annotation_pose = at_labels;
      }
    }
    bool any_label = false;
    fe.label_visibility.assign(fisheye_ids.size(), {});
    for (size_t c = 0; c < fisheye_ids.size(); ++c) {
      fe.label_visibility[c].fill(Visibility::kNotLabelled);
      for (const auto& r : store.labels_2d(f.id, fisheye_ids[c]))
        if (!r.mirrored_from) {
          fe.label_visibility[c][static_cast<size_t>(r.label)] = r.visibility;
          any_label = true;
        }
    }
    if (!any_label) fe.label_visibility.clear();
    e.frames.push_back(std::move(fe));
  }
  return e;
}

std::string ValidateSummary::brief() const {
  std::string out = fmt::format("{} sequences ({} without mocap labels skipped), {} of {} frames flagged",
                                sequences.size(), sequences_skipped, frames_flagged, frames_scored);
  for (const auto& s : sequences) {
    out += fmt::format("\n  {}: {}", s.name, s.report.brief());
    // Per check, its first flagged frame's reason and how many more.
    std::map<std::string, std::pair<const FrameVerdict*, int>> first;
    for (const auto& v : s.report.verdicts)
      if (v.flagged) {
        auto& [verdict, count] = first[v.check];
        if (!verdict) verdict = &v;
        ++count;
      }
    for (const auto& [check, entry] : first)
      out += fmt::format("\n    {}: frame {}: {}{}", check, entry.first->index, entry.first->message,
                         entry.second > 1 ? fmt::format(" (and {} more frames)", entry.second - 1) : "");
  }
  return out;
}

nlohmann::json ValidateSummary::to_json() const {
  nlohmann::json seqs = nlohmann::json::array();
  for (const auto& s : sequences) {
    const OffsetEstimate& o = s.report.offset;
    nlohmann::json flagged = nlohmann::json::array();
    for (const auto& v : s.report.verdicts)
      if (v.flagged)
        flagged.push_back({{"frame", v.index}, {"check", v.check}, {"camera", v.camera}, {"value", v.value},
                           {"message", v.message}});
    seqs.push_back({{"name", s.name},
                    {"frames_scored", s.report.frames_scored},
                    {"frames_flagged", s.report.frames_flagged},
                    {"offset",
                     {{"estimated", o.estimated},
                      {"offset_s", o.offset_s},
                      {"sigma_s", std::isfinite(o.sigma_s) ? nlohmann::json(o.sigma_s) : nlohmann::json()},
                      {"head_in_rig_m", {o.head_in_rig_m.x(), o.head_in_rig_m.y(), o.head_in_rig_m.z()}},
                      {"rms_m", o.rms_m},
                      {"frames", o.frames},
                      {"flagged", o.flagged},
                      {"reason", o.reason}}},
                    {"flagged", std::move(flagged)}});
  }
  return {{"sequences", std::move(seqs)}, {"sequences_skipped", sequences_skipped}};
}

void add_static_board_views(const storage::Store& store, storage::SequenceId sequence, SequenceEvidence& e,
                            const StaticBoardSource& source, bool quiet) {
  const StaticBoardViews views = source(store, sequence);
  int64_t with_pose = 0;
  for (const auto& f : e.frames) with_pose += f.world_from_rig ? 1 : 0;
  Progress progress("validate " + e.name + ": static views", with_pose, "frames", quiet);
  for (auto& f : e.frames) {
    if (!f.world_from_rig) continue;
    f.static_views = views(f.index, *f.world_from_rig);
    f.static_views_read = true;
    progress.advance(1);
  }
  progress.finish();
}

std::vector<SelectedSequence> select_capture_sequences(const storage::Store& store,
                                                       const std::optional<std::string>& session,
                                                       const std::optional<std::string>& sequence,
                                                       const std::string& where) {
  bool session_found = !session, sequence_found = !sequence;
  std::vector<SelectedSequence> out;
  for (const auto& ses : store.sessions()) {
    if (session && ses.row.name != *session) continue;
    session_found = true;
    for (const auto& seq : store.sequences(ses.id)) {
      if (seq.row.kind != storage::SequenceKind::kCapture) continue;
      if (sequence && seq.row.name != *sequence) continue;
      sequence_found = true;
      out.push_back({seq.id, ses.row.name, seq.row.name});
    }
  }
  if (!session_found) throw_input_error(where, "no session named '{}' in the store", *session);
  if (!sequence_found) throw_input_error(where, "no capture sequence named '{}' in the store", *sequence);
  return out;
}

ValidateSummary run_validate(storage::Store& store, const ValidateOptions& options) {
  options.checks.validate("validate");
  if (options.image_stride < 1) throw_input_error("validate", "image_stride must be >= 1, got {}", options.image_stride);
  if (!(options.min_on_body > 0 && options.min_on_body <= 1))
    throw_input_error("validate", "min_on_body must be in (0, 1], got {}", options.min_on_body);
  ValidateSummary summary;
  const std::vector<SelectedSequence> selected =
      select_capture_sequences(store, options.session, options.sequence, store.path().string());
  Progress progress("validate", static_cast<int64_t>(selected.size()), "sequences", options.quiet);
  for (const auto& sel : selected) {
    const std::string name = sel.name();
    SequenceEvidence evidence = read_sequence_evidence(store, sel.id, name);
    const bool any_labels = std::any_of(evidence.frames.begin(), evidence.frames.end(),
                                        [](const FrameEvidence& f) { return f.labels_in_world.has_value(); });
    if (!any_labels) {
      spdlog::warn("validate: {}: no mocap labels (run egocap annotate first); skipped", name);
      ++summary.sequences_skipped;
      progress.advance(1);
      continue;
    }
    if (options.static_board) add_static_board_views(store, sel.id, evidence, options.static_board, options.quiet);
    SequenceValidation sv{name, check_faults(evidence, options.checks)};
    if (options.matte) {
      Progress images("validate " + name + ": images", static_cast<int64_t>(evidence.frames.size()), "frames",
                      options.quiet);
      check_images(store, sel.id, name, options, sv.report, images);
      images.finish();
      sv.report.tally();
    }
    std::map<int64_t, storage::FrameId> frame_ids;
    for (const auto& f : store.frames(sel.id)) frame_ids.emplace(f.row.index, f.id);
    std::map<std::string, storage::CameraId> camera_ids;
    for (const auto& c : store.cameras(store.get_sequence(sel.id).session)) camera_ids.emplace(c.row.name, c.id);
    std::vector<storage::QcResultRow> rows;
    for (const auto& v : sv.report.verdicts)
      rows.push_back({frame_ids.at(v.index),
                      v.camera.empty() ? std::nullopt : std::optional<storage::CameraId>(camera_ids.at(v.camera)),
                      v.check, v.value, v.flagged, v.message});
    {
      storage::Transaction tx(store);
      for (const char* check : kValidateChecks) store.delete_qc_results(sel.id, check);
      store.upsert_qc_results(rows);
      tx.commit();
    }
    if (sv.report.offset.flagged) spdlog::warn("validate: {}: {}", name, sv.report.offset.reason);
    if (sv.report.frames_flagged > 0)
      spdlog::warn("validate: {}: {} of {} frames flagged ({})", name, sv.report.frames_flagged,
                   sv.report.frames_scored, sv.report.brief());
    summary.frames_scored += sv.report.frames_scored;
    summary.frames_flagged += sv.report.frames_flagged;
    summary.sequences.push_back(std::move(sv));
    progress.advance(1);
  }
  progress.finish();
  return summary;
}

}  // namespace egocap::validate
