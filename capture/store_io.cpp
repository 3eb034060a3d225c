#include "capture/store_io.h"

#include <cmath>
#include <map>

#include <fmt/format.h>

#include "capture/rig.h"
#include "core/camera_io.h"
#include "core/error.h"
#include "core/json_io.h"
#include "core/log.h"
#include "core/progress.h"

namespace egocap::capture {
namespace st = storage;
namespace fs = std::filesystem;

st::RigPoseRow rig_pose_row(st::FrameId frame, const FramePose& f) {
  st::RigPoseRow r;
  r.frame = frame;
  r.status = f.status;
  if (f.status != st::RigPoseStatus::kMissing) {
    r.world_from_rig = f.world_from_rig;
    r.rms_px = f.status == st::RigPoseStatus::kInterpolated ? NAN : f.rms_px;
    r.sigma_rotation_rad = f.sigma_rotation_rad;
    r.sigma_translation_m = f.sigma_translation_m;
    if (f.status != st::RigPoseStatus::kInterpolated && !f.covariance.isZero()) r.covariance = f.covariance;
  }
  r.num_views = f.num_views;
  r.num_corners = f.num_corners;
  return r;
}

FramePose frame_pose_from_row(const st::RigPoseRow& r, int frame_index, const Rigid3& rig_from_board) {
  FramePose p;
  p.frame = frame_index;
  p.status = r.world_from_rig ? r.status : st::RigPoseStatus::kMissing;
  if (p.status != st::RigPoseStatus::kMissing) {
    p.world_from_rig = *r.world_from_rig;
    p.world_from_board = p.world_from_rig * rig_from_board;
    p.sigma_rotation_rad = r.sigma_rotation_rad;
    p.sigma_translation_m = r.sigma_translation_m;
    p.rms_px = std::isnan(r.rms_px) ? 0 : r.rms_px;
  }
  p.num_views = r.num_views;
  p.num_corners = r.num_corners;
  return p;
}

namespace {
std::string stored_relative_path(const fs::path& p, const fs::path& root) {
  if (p.empty()) return {};
  if (p.is_relative()) return p.generic_string();
  const fs::path r = p.lexically_relative(root);
  return r.empty() ? p.string() : r.generic_string();
}
}  // namespace

ImageCircleMeasurement measure_fisheye_image_circle(const Session& s, const std::string& camera, int max_frames) {
  std::vector<std::pair<const ViewSource*, int>> views;  // (view, frames)
  int64_t total = 0;
  for (const auto& q : s.sequences) {
    const auto v = q.fisheye_views.find(camera);
    if (v == q.fisheye_views.end() || q.num_frames <= 0) continue;
    views.emplace_back(&v->second, q.num_frames);
    total += q.num_frames;
  }
  ImageCircleMeter meter;
  const int64_t n = std::min<int64_t>(total, std::max(0, max_frames));
  for (int64_t k = 0; k < n; ++k) {
    int64_t at = (2 * k + 1) * total / (2 * n);  // centres of n equal parts of all the frames
    for (const auto& [view, frames] : views) {
      if (at >= frames) {
        at -= frames;
        continue;
      }
      FrameReader reader(*view);
      st::ImageStatus status{};
      std::string message;
      const cv::Mat image = reader.read(static_cast<int>(at), &status, &message);
      if (status == st::ImageStatus::kOk) {
        meter.add(image, reader.path_of(static_cast<int>(at)));
      } else {
        spdlog::info("{}: camera '{}': image circle: skipping a frame: {}", s.name, camera, message);
      }
      break;
    }
  }
  return meter.measure();
}

namespace {

/// The field of view and image circle a fisheye lens gets in the store (see ingest_session).
void settle_lens_extent(const Session& s, const SessionFisheyeCamera& c, OCamCamera& lens) {
  const std::string where = fmt::format("{}: fisheye camera '{}' ({})", s.name, c.name, require_calibration(s, c).string());
  if (c.field_of_view_deg) {
    const double stated_rad = deg_to_rad(*c.field_of_view_deg / 2.0);
    if (stated_rad < lens.max_angle_rad) {
      spdlog::info("{}: the manifest's {:.1f} deg lens bounds the field of view to {:.2f} deg from the axis (the "
                   "file's polynomials are valid to {:.2f} deg)",
                   where, *c.field_of_view_deg, rad_to_deg(stated_rad), rad_to_deg(lens.max_angle_rad));
      lens.max_angle_rad = stated_rad;
    } else if (stated_rad > lens.max_angle_rad + 1e-9) {
      spdlog::warn("{}: the manifest states a {:.1f} deg lens, but the file's polynomials are valid only to {:.2f} deg "
                   "from the axis; labels beyond that get visibility 0",
                   where, *c.field_of_view_deg, rad_to_deg(lens.max_angle_rad));
    }
  }
  if (lens.image_circle) return;  // recorded with the calibration (calibrate fisheye)
  const ImageCircleMeasurement m = measure_fisheye_image_circle(s, c.name);
  if (m.frames > 0 && (m.width != lens.width || m.height != lens.height)) {
    spdlog::warn("{}: its frames are {}x{} but the lens file is for {}x{}: no image circle measured", where, m.width,
                 m.height, lens.width, lens.height);
    return;
  }
  if (!m.circle) {
    spdlog::info("{}: {}; labels are bounded by the field of view only", where, m.brief());
    return;
  }
  lens.image_circle = m.circle;
  const ImageCircleAngles a = image_circle_angles(lens, *m.circle);
  spdlog::info("{}: {}: its rim is {:.1f}..{:.1f} deg from the axis{}; labels outside it get visibility 0", where,
               m.brief(), rad_to_deg(a.min_rad), rad_to_deg(a.max_rad),
               a.beyond_valid_fov > 0 ? fmt::format(" ({} of 360 rim points beyond the valid field of view)",
                                                    a.beyond_valid_fov)
                                      : std::string());
}

}  // namespace

IngestSummary ingest_session(const Session& s, st::Store& store) {
  require_calibrated(s, "ingest");
  IngestSummary out;
  st::Transaction tx(store);
  const st::SessionId sid = store.upsert_session({s.name, s.root.string(), read_json_file(s.root / "session.json")});
  std::map<std::string, st::SubjectId> subjects;
  for (const auto& sub : s.subjects)
    subjects[sub.id] =
        store.upsert_subject({sid, sub.id, sub.split == "validation" ? st::Split::kValidation : st::Split::kTrain});
  std::optional<RigDefinition> rig;
  if (s.rig) rig = load_rig(*s.rig);
  std::map<std::string, st::CameraId> cams;
  for (const auto& c : s.static_cameras) {
    const StaticView v = load_static_view(c.name, require_calibration(s, c));
    cams[c.name] =
        store.upsert_camera({sid, c.name, st::CameraKind::kStatic, camera_model_to_json(v.camera), v.cam_from_world, std::nullopt});
  }
  for (const auto& c : s.fisheye_cameras) {
    CameraCalibration cal = load_camera_file(require_calibration(s, c));
    if (auto* lens = std::get_if<OCamCamera>(&cal.model)) settle_lens_extent(s, c, *lens);
    std::optional<Rigid3> rig_from_camera;
    if (rig && rig->rig_from_camera.count(c.name)) {
      rig_from_camera = rig->rig_from_camera.at(c.name);
    } else if (c.board_from_camera) {
      const auto board_from_camera = rigid_from_json(read_json_file(*c.board_from_camera), c.board_from_camera->string());
      rig_from_camera = (rig ? rig->rig_from_board : Rigid3::identity()) * board_from_camera;
    }
    cams[c.name] = store.upsert_camera(
        {sid, c.name, st::CameraKind::kFisheye, camera_model_to_json(cal.model), std::nullopt, rig_from_camera});
  }
  int sequences_ingested = 0;
  for (const auto& q : s.sequences) {
    // A studio calibration take carries no labels: calibrate studio reads it
    // from the session folder, and the store keeps none (storage/vocabulary.h).
    if (q.kind == st::SequenceKind::kStudioCalibration) continue;
    ++sequences_ingested;
    st::SequenceRow row{sid, std::nullopt, q.name, q.kind, q.frame_rate_hz, q.num_frames};
    if (subjects.count(q.subject)) row.subject = subjects.at(q.subject);
    const st::SequenceId qid = store.upsert_sequence(row);
    std::vector<st::FrameRow> frames;
    for (int i = 0; i < q.num_frames; ++i) frames.push_back({qid, i, q.frame_time_s(i)});
    const std::vector<st::FrameId> fids = store.upsert_frames(frames);
    std::vector<st::FrameImageRow> images;
    std::map<std::string, int> missing_per_cam;
    for (const auto* views : {&q.static_views, &q.fisheye_views})
      for (const auto& [cam, src] : *views) {
        FrameReader reader(src);
        int video_frames = 0;
        for (int i = 0; i < q.num_frames; ++i) {
          const auto status = reader.probe(i);
          if (status != st::ImageStatus::kOk) ++missing_per_cam[cam], ++out.frame_images_missing;
          else ++video_frames;
          images.push_back({fids[static_cast<size_t>(i)], cams.at(cam), stored_relative_path(reader.path_of(i), s.root), status});
        }
        // A missing still is a dropped frame; a video that ends early is a
        // manifest that does not describe the recording (the store keeps nothing).
        if (src.video && video_frames < q.num_frames)
          throw_input_error(src.video->string(),
                            "camera '{}' of sequence '{}': {}, but the manifest says num_frames {} (fix num_frames "
                            "in {}, or the recording)",
                            cam, q.name,
                            video_frames == 0 ? std::string("the video does not open or has no frames")
                                              : fmt::format("the video has {} frames", video_frames),
                            q.num_frames, (s.root / "session.json").string());
      }
    store.upsert_frame_images(images);
    out.frames += q.num_frames;
    for (const auto& [cam, n] : missing_per_cam)
      spdlog::warn("{}: sequence '{}', camera '{}': {} of {} frames missing", s.name, q.name, cam, n, q.num_frames);
  }
  tx.commit();
  out.cameras = static_cast<int>(cams.size());
  out.sequences = sequences_ingested;
  return out;
}

TrackSummary track_sequence_into_store(st::Store& store, const Session& s, st::SessionId sid, const SessionSequence& q,
                                       const TrackOptions& options, const st::ShardSlice* shard) {
  TrackSummary out;
  out.frames = q.num_frames;
  const auto qid = store.find_sequence(sid, q.name);
  if (!qid)
    throw InputError(fmt::format("{}: sequence '{}' not ingested; run egocap ingest first", store.path().string(), q.name));
  const std::string whole_job = fmt::format("track-rig:{}:{}", s.name, q.name);
  const nlohmann::json whole_params = {
      {"session", s.name}, {"sequence", q.name}, {"restart_every_frames", options.restart_every_frames}};
  if (shard && shard->spec.chunk_frames != options.restart_every_frames)
    throw_input_error("--chunk-frames", "track-rig shards in chunks of its restart interval: {} frames, not {}",
                      options.restart_every_frames, shard->spec.chunk_frames);
  // A shard tracks its frames [first, last) under its own job name; one
  // process tracks them all.
  const st::FrameRange range = shard ? shard->range_of(*qid) : st::FrameRange{0, q.num_frames};
  const std::string job_name = shard ? shard->job_name(whole_job) : whole_job;
  const st::JobResume job = store.begin_or_resume_job(
      job_name, shard ? shard->job_params(whole_params, whole_job, range, q.num_frames) : whole_params);
  if (job.status == st::JobStatus::kDone) {
    spdlog::info("track-rig: {} already done", job_name);
    out.already_done = true;
    return out;
  }
  if (shard && range.empty()) {  // nothing of this sequence in the shard: its job is done at once
    store.finish_job(job.id, st::JobStatus::kDone);
    out.frames = 0;
    return out;
  }
  RigTracker tracker(s, q.name, options);
  std::map<std::string, st::CameraId> cams;
  for (const auto& v : tracker.views()) {
    const auto c = store.find_camera(sid, v.name);
    if (!c) throw InputError(fmt::format("{}: camera '{}' not ingested", store.path().string(), v.name));
    cams[v.name] = *c;
  }
  const int first = static_cast<int>(std::max<int64_t>(job.cursor, range.begin));
  const int last = static_cast<int>(range.end);
  if (job.resumed) spdlog::info("track-rig: resuming {} at frame {}", q.name, first);
  // The tracker predicts each frame from the poses before it in its restart
  // chunk: give it the stored poses of those frames, as it held them when the
  // interrupted run stopped (no interpolated rows exist before the job is done).
  if (first > range.begin && first < last) {
    std::map<int64_t, int> index_of_frame;
    for (const auto& f : store.frames(*qid)) index_of_frame[f.id.value] = static_cast<int>(f.row.index);
    for (const auto& r : store.rig_poses(*qid)) {  // in frame order
      const auto it = index_of_frame.find(r.frame.value);
      if (it == index_of_frame.end() || it->second >= first || it->second < tracker.chunk_start(first) ||
          !r.world_from_rig)
        continue;
      if (st::is_solved(r.status))
        tracker.remember_solved_pose(it->second, *r.world_from_rig, r.num_views);
    }
  }
  Progress progress("track-rig " + q.name, last - range.begin, "frames");
  progress.advance(first - range.begin);
  const int batch = 10;
  for (int start = first; start < last; start += batch) {
    std::vector<st::RigPoseRow> rows;
    std::vector<st::FrameImageRow> bad_images;
    const int end = std::min(last, start + batch);
    for (int i = start; i < end; ++i) {
      const TrackedFrame t = tracker.track(i);
      const auto fid = store.find_frame(*qid, i);
      if (!fid) throw InputError(fmt::format("{}: frame {} of '{}' not ingested", store.path().string(), i, q.name));
      rows.push_back(rig_pose_row(*fid, t.pose));
      for (const auto& [cam, status] : t.image_status)
        if (status == st::ImageStatus::kUnreadable) {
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
  if (shard) {  // the run on the merged store bridges and judges the whole sequence
    store.finish_job(job.id, st::JobStatus::kDone);
    out.frames = last - static_cast<int>(range.begin);
    return out;
  }
  // Bridge short gaps over the whole sequence (also across resumed runs).
  const auto frames = store.frames(*qid);
  std::vector<FramePose> poses;
  std::vector<st::FrameId> fids;
  const Rigid3 rig_from_board = tracker.board_from_rig().inverse();
  for (const auto& f : frames) {
    const auto r = store.rig_pose(f.id);
    FramePose p;
    p.frame = static_cast<int>(f.row.index);
    if (r) {
      p = frame_pose_from_row(*r, static_cast<int>(f.row.index), rig_from_board);
      if (p.status == st::RigPoseStatus::kInterpolated) p.status = st::RigPoseStatus::kMissing;  // re-bridged below
    }
    if (st::is_solved(p.status)) {
      ++out.solved;
      out.single_view += p.status == st::RigPoseStatus::kSingleView;
    }
    poses.push_back(p);
    fids.push_back(f.id);
  }
  if (out.solved == 0) {
    const std::string msg = fmt::format(
        "sequence '{}': the board was not found in any view of any of its {} frames; check that the board file ({}) "
        "matches the printed board (type, family, sizes) and that the static views see it",
        q.name, q.num_frames, s.board.string());
    store.finish_job(job.id, st::JobStatus::kFailed, msg);
    throw JobError(msg);
  }
  bridge_gaps(poses, options.pose.max_gap_frames, tracker.board_from_rig());
  std::vector<st::RigPoseRow> interp;
  for (size_t k = 0; k < poses.size(); ++k)
    if (poses[k].status == st::RigPoseStatus::kInterpolated) interp.push_back(rig_pose_row(fids[k], poses[k]));
  st::Transaction tx(store);
  if (!interp.empty()) store.upsert_rig_poses(interp);
  store.finish_job(job.id, st::JobStatus::kDone);
  tx.commit();
  out.interpolated = static_cast<int>(interp.size());
  out.missing = q.num_frames - out.solved - out.interpolated;
  spdlog::info("track-rig '{}': {} frames, {} solved ({} single-view, weak), {} interpolated, {} missing", q.name,
               q.num_frames, out.solved, out.single_view, out.interpolated, out.missing);
  return out;
}

std::vector<TrackSummary> track_rig(st::Store& store, const TrackRigSelection& selection, const TrackOptions& options) {
  const std::vector<st::Stored<st::SessionId, st::SessionRow>> sessions = store.sessions();
  if (sessions.empty()) throw InputError(store.path().string() + ": no sessions; run egocap ingest first");
  std::vector<TrackSummary> out;
  for (const auto& ses : sessions) {
    if (!selection.session.empty() && ses.row.name != selection.session) continue;
    const Session s = session_from_json(ses.row.manifest, ses.row.root_path, ses.row.root_path + "/session.json");
    for (const auto& q : s.sequences) {
      if (q.kind != st::SequenceKind::kCapture && q.kind != st::SequenceKind::kHandEye) continue;
      if (!selection.sequence.empty() && q.name != selection.sequence) continue;
      if (q.static_views.empty()) continue;
      out.push_back(track_sequence_into_store(store, s, ses.id, q, options, selection.shard));
    }
  }
  if (out.empty())
    throw InputError(fmt::format("{}: no sequence matches (session '{}', sequence '{}')", store.path().string(),
                                 selection.session, selection.sequence));
  return out;
}

}  // namespace egocap::capture
