// egocap ingest SESSION_DIR --db FILE
// egocap track-rig --db FILE [--session NAME] [--sequence NAME]
// egocap calibrate studio SESSION_DIR [--sequence NAME] [--out DIR] [--update-session]
// egocap calibrate studio --board FILE --out FILE.yml IMAGES...
// egocap calibrate rig SESSION_DIR [--sequence NAME] [--out DIR] [--update-session]
//
// Wiring only: capture/ computes, storage/ stores.

#include <iostream>

#include "capture/calibrate_rig.h"
#include "capture/calibrate_studio.h"
#include "capture/rig.h"
#include "capture/session.h"
#include "capture/store_io.h"
#include "capture/track.h"
#include "cli/registry.h"
#include "cli/shard_options.h"
#include "core/camera_io.h"
#include "core/error.h"
#include "core/json_io.h"
#include "core/log.h"
#include "core/progress.h"
#include "storage/store.h"

namespace {

namespace st = egocap::storage;
namespace fs = std::filesystem;

void run_ingest(const std::string& session_dir, const std::string& db_path) {
  const egocap::capture::Session s = egocap::capture::read_session(session_dir);
  for (const auto& w : egocap::capture::session_warnings(s)) spdlog::warn("ingest: {}: {}", session_dir, w);
  auto store = st::Store::open(db_path);
  const egocap::capture::IngestSummary r = egocap::capture::ingest_session(s, store);
  spdlog::info("ingested session '{}': {} subjects, {} cameras, {} sequences, {} frames ({} frame images missing)",
               s.name, s.subjects.size(), r.cameras, r.sequences, r.frames, r.frame_images_missing);
}

void run_track_rig(const std::string& db_path, const std::string& session_name, const std::string& sequence_name,
                   const egocap::cli::ShardArgs& shard) {
  egocap::capture::TrackOptions options;
  options.restart_every_frames = static_cast<int>(shard.chunk_frames);
  egocap::cli::run_maybe_sharded("track-rig", db_path, shard, [&](const fs::path& db, const st::ShardSlice* slice) {
    st::OpenOptions open_options;
    open_options.create_if_missing = false;
    auto store = st::Store::open(db, open_options);
    egocap::capture::track_rig(store, {session_name, sequence_name, slice}, options);
  });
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
  static egocap::cli::ShardArgs track_shard;
  egocap::cli::add_shard_options(track, track_shard,
                                 "the prediction restarts every this many frames (a full search), and shards are "
                                 "cut at those frames: every run of one store uses one value");
  track->callback([] { run_track_rig(db_path, session_name, sequence_name, track_shard); });

  CLI::App* cal = egocap::cli::subcommand(root, "calibrate", "Calibration of the studio and the head rig");
  // Two forms: the whole ring from a session's studio_calibration take, or
  // (with --board) one camera's intrinsics from its board images.
  static std::vector<std::string> studio_args;
  static std::string studio_sequence, studio_out;
  static bool studio_update = false;
  static double studio_huber = 1.0, studio_outlier = 1.5;
  static int studio_reference = 0, studio_radial = 0;
  CLI::App* studio = cal->add_subcommand(
      "studio", "The static ring's intrinsics and poses from a studio_calibration take (joint bundle adjustment); "
                "with --board, one camera's intrinsics from its images");
  studio->add_option("ARGS", studio_args, "SESSION_DIR (the ring), or with --board: one camera's board images")
      ->required();
  studio->add_option("--board", board_path,
                     "one camera: board file (schemas/board.schema.json, or Kalibr's target .yaml)");
  studio->add_option("--out", out_path,
                     "ring: output folder (default SESSION_DIR/calibration/static/calibrated); one camera: the "
                     "calibration file (.yml/.yaml/.xml/.json)");
  studio->add_flag("--fix-aspect-ratio", fix_aspect, "keep fx = fy");
  studio->add_option("--radial-terms", studio_radial,
                     "radial distortion terms k1..kN, 1-3, the others held at 0 (default: 2 for the ring, "
                     "whose take stays in the volume; 3 for one camera)");
  studio->add_option("--sequence", studio_sequence, "ring: the studio_calibration sequence (default: the first)");
  studio->add_option("--reference-frame", studio_reference,
                     "ring: the frame whose board, flat on the floor at the origin, sets the world")
      ->capture_default_str();
  studio->add_option("--huber-px", studio_huber, "ring: Huber loss scale, pixels")->capture_default_str();
  studio->add_option("--outlier-px", studio_outlier, "ring: views above this RMS (and 3x the median) are dropped")
      ->capture_default_str();
  studio->add_flag("--update-session", studio_update, "ring: rewrite session.json to use the calibrated cameras");
  studio->callback([] {
    if (!board_path.empty()) {
      if (out_path.empty()) throw egocap::InputError("calibrate studio --board: --out FILE is required");
      egocap::capture::IntrinsicsOptions opt;
      opt.fix_aspect_ratio = fix_aspect;
      if (studio_radial != 0) opt.radial_terms = studio_radial;
      std::vector<fs::path> paths(studio_args.begin(), studio_args.end());
      const auto r = egocap::capture::calibrate_intrinsics(egocap::capture::Board::load(board_path), paths, opt);
      for (const auto& p : r.images_skipped) spdlog::warn("{}: board not found, skipped", p.string());
      egocap::CameraCalibration c{fs::path(out_path).stem().string(), r.camera, std::nullopt};
      egocap::save_camera_file(c, out_path);
      std::cout << r.brief() << "\n";
      return;
    }
    if (studio_args.size() != 1)
      throw egocap::InputError(fmt::format(
          "calibrate studio: expected one SESSION_DIR (or --board FILE and images), got {} arguments",
          studio_args.size()));
    const egocap::capture::Session s = egocap::capture::read_session(studio_args[0]);
    egocap::capture::StudioCalibrationOptions opt;
    opt.intrinsics.fix_aspect_ratio = fix_aspect;
    if (studio_radial != 0) opt.intrinsics.radial_terms = studio_radial;
    opt.reference_frame = studio_reference;
    opt.huber_px = studio_huber;
    opt.outlier_view_rms_px = studio_outlier;
    const auto r = egocap::capture::calibrate_studio(s, studio_sequence, opt);
    const fs::path out = out_path.empty() ? s.root / "calibration/static/calibrated" : fs::path(out_path);
    const auto files = egocap::capture::write_studio_calibration(s, r, out, studio_update);
    std::cout << r.brief();
    std::cout << "wrote " << files.cameras.size() << " camera files and " << files.report.string() << "\n";
  });

  static std::string rig_session, rig_sequence, rig_out;
  static bool rig_update = false;
  static double rig_huber = 1.0, rig_outlier = 2.0;
  CLI::App* rigc = cal->add_subcommand(
      "rig", "Board->fisheye transforms from a hand-eye sequence (closed form + joint Ceres refinement)");
  rigc->add_option("SESSION_DIR", rig_session, "session folder (with session.json)")->required();
  rigc->add_option("--sequence", rig_sequence, "hand_eye sequence (default: the session's first)");
  rigc->add_option("--out", rig_out, "output folder (default: SESSION_DIR/calibration/rig/calibrated)");
  rigc->add_flag("--update-session", rig_update,
                 "rewrite session.json to use the result (fisheye board_from_camera and rig)");
  rigc->add_option("--huber-px", rig_huber, "Huber loss scale, pixels")->capture_default_str();
  rigc->add_option("--outlier-px", rig_outlier, "fisheye frames above this RMS (and 3x the median) are dropped")
      ->capture_default_str();
  rigc->callback([] {
    const egocap::capture::Session s = egocap::capture::read_session(rig_session);
    egocap::capture::RigCalibrationOptions opt;
    opt.huber_px = rig_huber;
    opt.outlier_frame_rms_px = rig_outlier;
    const egocap::capture::RigCalibrationResult r = egocap::capture::calibrate_rig(s, rig_sequence, opt);
    const fs::path out = rig_out.empty() ? s.root / "calibration/rig/calibrated" : fs::path(rig_out);
    const auto files = egocap::capture::write_rig_calibration(s, r, out, rig_update);
    std::cout << r.brief();
    std::cout << "wrote " << files.rig.string() << ", " << files.report.string() << "\n";
  });
}

}  // namespace

EGOCAP_REGISTER_COMMANDS(30, register_capture);
