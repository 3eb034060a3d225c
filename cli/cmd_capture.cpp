// egocap ingest SESSION_DIR --db FILE
// egocap track-rig --db FILE [--session NAME] [--sequence NAME]
// egocap calibrate studio --board FILE --out FILE.yml IMAGES...
//
// Wiring only: capture/ computes, storage/ stores.

#include <iostream>

#include "capture/calibrate_studio.h"
#include "capture/rig.h"
#include "capture/session.h"
#include "capture/track.h"
#include "cli/registry.h"
#include "core/camera_io.h"
#include "core/error.h"
#include "core/json_io.h"
#include "core/log.h"
#include "core/progress.h"
#include "storage/store.h"

namespace {

namespace st = egocap::storage;
namespace fs = std::filesystem;

st::SequenceKind to_store(egocap::SequenceKind k) {
  switch (k) {
    case egocap::SequenceKind::capture: return st::SequenceKind::kCapture;
    case egocap::SequenceKind::fisheye_calibration: return st::SequenceKind::kFisheyeCalibration;
    case egocap::SequenceKind::hand_eye: return st::SequenceKind::kHandEye;
  }
  return st::SequenceKind::kCapture;
}
st::ImageStatus to_store(egocap::FrameImageStatus s) {
  switch (s) {
    case egocap::FrameImageStatus::ok: return st::ImageStatus::kOk;
    case egocap::FrameImageStatus::missing: return st::ImageStatus::kMissing;
    case egocap::FrameImageStatus::unreadable: return st::ImageStatus::kUnreadable;
  }
  return st::ImageStatus::kMissing;
}
st::RigPoseStatus to_store(egocap::RigPoseStatus s) {
  switch (s) {
    case egocap::RigPoseStatus::ok: return st::RigPoseStatus::kOk;
    case egocap::RigPoseStatus::single_view: return st::RigPoseStatus::kSingleView;
    case egocap::RigPoseStatus::interpolated: return st::RigPoseStatus::kInterpolated;
    case egocap::RigPoseStatus::missing: return st::RigPoseStatus::kMissing;
  }
  return st::RigPoseStatus::kMissing;
}

std::string rel(const fs::path& p, const fs::path& root) {
  if (p.empty()) return {};
  if (p.is_relative()) return p.generic_string();
  const fs::path r = p.lexically_relative(root);
  return r.empty() ? p.string() : r.generic_string();
}

st::RigPoseRow pose_row(st::FrameId frame, const egocap::FramePose& f) {
  st::RigPoseRow r;
  r.frame = frame;
  r.status = to_store(f.status);
  if (f.status != egocap::RigPoseStatus::missing) {
    r.world_from_rig = f.world_from_rig;
    r.rms_px = f.status == egocap::RigPoseStatus::interpolated ? NAN : f.rms_px;
    r.sigma_rotation_rad = f.sigma_rotation_rad;
    r.sigma_translation_m = f.sigma_translation_m;
    if (f.status != egocap::RigPoseStatus::interpolated && !f.covariance.isZero()) r.covariance = f.covariance;
  }
  r.num_views = f.num_views;
  r.num_corners = f.num_corners;
  return r;
}

// ---------------------------------------------------------------------------
void run_ingest(const std::string& session_dir, const std::string& db_path) {
  const egocap::Session s = egocap::read_session(session_dir);
  auto store = st::Store::open(db_path);
  st::Transaction tx(store);
  const st::SessionId sid =
      store.upsert_session({s.name, s.root.string(), egocap::read_json_file(s.root / "session.json")});
  std::map<std::string, st::SubjectId> subjects;
  for (const auto& sub : s.subjects)
    subjects[sub.id] = store.upsert_subject(
        {sid, sub.id, sub.split == "validation" ? st::Split::kValidation : st::Split::kTrain});
  std::optional<egocap::RigDefinition> rig;
  if (s.rig) rig = egocap::load_rig(*s.rig);
  std::map<std::string, st::CameraId> cams;
  for (const auto& c : s.static_cameras) {
    const egocap::StaticView v = egocap::load_static_view(c.name, c.calibration);
    cams[c.name] = store.upsert_camera(
        {sid, c.name, st::CameraKind::kStatic, egocap::camera_model_to_json(v.camera), v.cam_from_world, std::nullopt});
  }
  for (const auto& c : s.fisheye_cameras) {
    const egocap::CameraCalibration cal = egocap::load_camera_file(c.calibration);
    std::optional<egocap::Rigid3> rig_from_camera;
    if (rig && rig->rig_from_camera.count(c.name)) rig_from_camera = rig->rig_from_camera.at(c.name);
    else if (c.board_from_camera) {
      const auto board_from_camera =
          egocap::rigid_from_json(egocap::read_json_file(*c.board_from_camera), c.board_from_camera->string());
      rig_from_camera = (rig ? rig->rig_from_board : egocap::Rigid3::identity()) * board_from_camera;
    }
    cams[c.name] = store.upsert_camera(
        {sid, c.name, st::CameraKind::kFisheye, egocap::camera_model_to_json(cal.model), std::nullopt, rig_from_camera});
  }
  int64_t n_frames = 0, n_missing = 0;
  for (const auto& q : s.sequences) {
    st::SequenceRow row{sid, std::nullopt, q.name, to_store(q.kind), q.frame_rate_hz, q.num_frames};
    if (subjects.count(q.subject)) row.subject = subjects.at(q.subject);
    const st::SequenceId qid = store.upsert_sequence(row);
    std::vector<st::FrameRow> frames;
    for (int i = 0; i < q.num_frames; ++i) frames.push_back({qid, i, q.frame_time_s(i)});
    const std::vector<st::FrameId> fids = store.upsert_frames(frames);
    std::vector<st::FrameImageRow> images;
    std::map<std::string, int> missing_per_cam;
    for (const auto* views : {&q.static_views, &q.fisheye_views})
      for (const auto& [cam, src] : *views) {
        egocap::FrameReader reader(src);
        for (int i = 0; i < q.num_frames; ++i) {
          const auto status = reader.probe(i);
          if (status != egocap::FrameImageStatus::ok) ++missing_per_cam[cam], ++n_missing;
          images.push_back({fids[static_cast<size_t>(i)], cams.at(cam), rel(reader.path_of(i), s.root), to_store(status)});
        }
      }
    store.upsert_frame_images(images);
    n_frames += q.num_frames;
    for (const auto& [cam, n] : missing_per_cam)
      spdlog::warn("{}: sequence '{}', camera '{}': {} of {} frames missing", s.name, q.name, cam, n, q.num_frames);
  }
  tx.commit();
  spdlog::info("ingested session '{}': {} subjects, {} cameras, {} sequences, {} frames ({} frame images missing)",
               s.name, s.subjects.size(), cams.size(), s.sequences.size(), n_frames, n_missing);
}

// ---------------------------------------------------------------------------
void track_sequence(st::Store& store, const egocap::Session& s, st::SessionId sid, const egocap::SessionSequence& q) {
  const auto qid = store.find_sequence(sid, q.name);
  if (!qid) throw egocap::InputError(fmt::format("{}: sequence '{}' not ingested; run egocap ingest first", store.path().string(), q.name));
  egocap::RigTracker tracker(s, q.name);
  std::map<std::string, st::CameraId> cams;
  for (const auto& v : tracker.views()) {
    const auto c = store.find_camera(sid, v.name);
    if (!c) throw egocap::InputError(fmt::format("{}: camera '{}' not ingested", store.path().string(), v.name));
    cams[v.name] = *c;
  }
  const std::string job_name = fmt::format("track-rig:{}:{}", s.name, q.name);
  const st::JobResume job = store.begin_or_resume_job(job_name, {{"session", s.name}, {"sequence", q.name}});
  if (job.status == st::JobStatus::kDone) {
    spdlog::info("track-rig: {} already done", q.name);
    return;
  }
  if (job.resumed) spdlog::info("track-rig: resuming {} at frame {}", q.name, job.cursor);
  egocap::Progress progress("track-rig " + q.name, q.num_frames, "frames", egocap::cli::quiet());
  progress.advance(job.cursor);
  const int batch = 10;
  for (int start = static_cast<int>(job.cursor); start < q.num_frames; start += batch) {
    std::vector<st::RigPoseRow> rows;
    std::vector<st::FrameImageRow> bad_images;
    const int end = std::min(q.num_frames, start + batch);
    for (int i = start; i < end; ++i) {
      const egocap::TrackedFrame t = tracker.track(i);
      const auto fid = store.find_frame(*qid, i);
      if (!fid) throw egocap::InputError(fmt::format("{}: frame {} of '{}' not ingested", store.path().string(), i, q.name));
      rows.push_back(pose_row(*fid, t.pose));
      for (const auto& [cam, status] : t.image_status)
        if (status == egocap::FrameImageStatus::unreadable) {
          spdlog::warn("{}: {}", q.name, t.image_message.at(cam));
          bad_images.push_back({*fid, cams.at(cam), "", st::ImageStatus::kUnreadable});
        }
      progress.advance();
    }
    st::Transaction tx(store);
    store.upsert_rig_poses(rows);
    for (auto& b : bad_images) {  // keep the recorded path
      for (const auto& r : store.frame_images(b.frame))
        if (r.camera == b.camera) b.image_path = r.image_path;
    }
    if (!bad_images.empty()) store.upsert_frame_images(bad_images);
    store.advance_job_cursor(job.id, end);
    tx.commit();
  }
  progress.finish();
  // Bridge short gaps over the whole sequence (also across resumed runs).
  const auto frames = store.frames(*qid);
  std::vector<egocap::FramePose> poses;
  std::vector<st::FrameId> fids;
  int solved = 0, single = 0;
  const egocap::Rigid3 rig_from_board = tracker.board_from_rig().inverse();
  for (const auto& f : frames) {
    const auto r = store.rig_pose(f.id);
    egocap::FramePose p;
    p.frame = static_cast<int>(f.row.index);
    if (r && r->world_from_rig && r->status != st::RigPoseStatus::kMissing && r->status != st::RigPoseStatus::kInterpolated) {
      p.status = r->status == st::RigPoseStatus::kSingleView ? egocap::RigPoseStatus::single_view : egocap::RigPoseStatus::ok;
      p.world_from_rig = *r->world_from_rig;
      p.world_from_board = p.world_from_rig * rig_from_board;
      p.sigma_rotation_rad = r->sigma_rotation_rad;
      p.sigma_translation_m = r->sigma_translation_m;
      ++solved;
      single += p.status == egocap::RigPoseStatus::single_view;
    }
    poses.push_back(p);
    fids.push_back(f.id);
  }
  if (solved == 0) {
    const std::string msg = fmt::format(
        "sequence '{}': the board was not found in any view of any of its {} frames; check that the board file ({}) "
        "matches the printed board (type, family, sizes) and that the static views see it",
        q.name, q.num_frames, s.board.string());
    store.finish_job(job.id, st::JobStatus::kFailed, msg);
    throw egocap::JobError(msg);
  }
  egocap::bridge_gaps(poses, egocap::RigPoseOptions{}.max_gap_frames, tracker.board_from_rig());
  std::vector<st::RigPoseRow> interp;
  for (size_t k = 0; k < poses.size(); ++k)
    if (poses[k].status == egocap::RigPoseStatus::interpolated) interp.push_back(pose_row(fids[k], poses[k]));
  st::Transaction tx(store);
  if (!interp.empty()) store.upsert_rig_poses(interp);
  store.finish_job(job.id, st::JobStatus::kDone);
  tx.commit();
  spdlog::info("track-rig '{}': {} frames, {} solved ({} single-view, weak), {} interpolated, {} missing", q.name,
               q.num_frames, solved, single, interp.size(), q.num_frames - solved - static_cast<int>(interp.size()));
}

void run_track_rig(const std::string& db_path, const std::string& session_name, const std::string& sequence_name) {
  st::OpenOptions open_options;
  open_options.create_if_missing = false;
  auto store = st::Store::open(db_path, open_options);
  std::vector<st::Stored<st::SessionId, st::SessionRow>> sessions = store.sessions();
  if (sessions.empty()) throw egocap::InputError(db_path + ": no sessions; run egocap ingest first");
  bool any = false;
  for (const auto& ses : sessions) {
    if (!session_name.empty() && ses.row.name != session_name) continue;
    const egocap::Session s = egocap::session_from_json(ses.row.manifest, ses.row.root_path, ses.row.root_path + "/session.json");
    for (const auto& q : s.sequences) {
      if (q.kind != egocap::SequenceKind::capture && q.kind != egocap::SequenceKind::hand_eye) continue;
      if (!sequence_name.empty() && q.name != sequence_name) continue;
      if (q.static_views.empty()) continue;
      track_sequence(store, s, ses.id, q);
      any = true;
    }
  }
  if (!any)
    throw egocap::InputError(fmt::format("{}: no sequence matches (session '{}', sequence '{}')", db_path, session_name,
                                         sequence_name));
}

// ---------------------------------------------------------------------------
void register_capture(CLI::App& root) {
  static std::string session_dir, db_path, session_name, sequence_name, board_path, out_path;
  static std::vector<std::string> images;
  static bool fix_aspect = false;

  CLI::App* ingest = root.add_subcommand("ingest", "Record a session (manifest, cameras, sequences, frames) in the store");
  ingest->add_option("SESSION_DIR", session_dir, "session folder (with session.json)")->required();
  ingest->add_option("--db", db_path, "the label store file (created if missing)")->required();
  ingest->callback([] { run_ingest(session_dir, db_path); });

  CLI::App* track = root.add_subcommand("track-rig", "Solve the rig's pose per frame from the static cameras (resumable)");
  track->add_option("--db", db_path, "the label store file")->required();
  track->add_option("--session", session_name, "only this session");
  track->add_option("--sequence", sequence_name, "only this sequence");
  track->callback([] { run_track_rig(db_path, session_name, sequence_name); });

  CLI::App* cal = egocap::cli::subcommand(root, "calibrate", "Calibration of the studio and the head rig");
  CLI::App* studio = cal->add_subcommand("studio", "Intrinsics of a static camera from board images (OpenCV model)");
  studio->add_option("--board", board_path, "board file (schemas/board.schema.json)")->required();
  studio->add_option("--out", out_path, "output calibration (.yml/.yaml/.xml/.json)")->required();
  studio->add_flag("--fix-aspect-ratio", fix_aspect, "keep fx = fy");
  studio->add_option("IMAGES", images, "board images of one camera")->required();
  studio->callback([] {
    egocap::IntrinsicsOptions opt;
    opt.fix_aspect_ratio = fix_aspect;
    std::vector<fs::path> paths(images.begin(), images.end());
    const auto r = egocap::calibrate_intrinsics(egocap::Board::load(board_path), paths, opt);
    for (const auto& p : r.images_skipped) spdlog::warn("{}: board not found, skipped", p.string());
    egocap::CameraCalibration c{fs::path(out_path).stem().string(), r.camera, std::nullopt};
    egocap::save_camera_file(c, out_path);
    std::cout << fmt::format("rms_px {:.4f} images {} fx {:.3f} fy {:.3f} cx {:.3f} cy {:.3f}\n", r.rms_px,
                             r.images_used.size(), r.camera.fx, r.camera.fy, r.camera.cx, r.camera.cy);
  });
}

}  // namespace

EGOCAP_REGISTER_COMMANDS(30, register_capture);
