// egocap ingest SESSION_DIR --db FILE
// egocap track-rig --db FILE [--session NAME] [--sequence NAME]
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

void run_track_rig(const std::string& db_path, const std::string& session_name, const std::string& sequence_name) {
  st::OpenOptions open_options;
  open_options.create_if_missing = false;
  auto store = st::Store::open(db_path, open_options);
  egocap::capture::track_rig(store, {session_name, sequence_name});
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
  studio->add_option("--board", board_path, "board file (schemas/board.schema.json, or Kalibr's target .yaml)")->required();
  studio->add_option("--out", out_path, "output calibration (.yml/.yaml/.xml/.json)")->required();
  studio->add_flag("--fix-aspect-ratio", fix_aspect, "keep fx = fy");
  studio->add_option("IMAGES", images, "board images of one camera")->required();
  studio->callback([] {
    egocap::capture::IntrinsicsOptions opt;
    opt.fix_aspect_ratio = fix_aspect;
    std::vector<fs::path> paths(images.begin(), images.end());
    const auto r = egocap::capture::calibrate_intrinsics(egocap::capture::Board::load(board_path), paths, opt);
    for (const auto& p : r.images_skipped) spdlog::warn("{}: board not found, skipped", p.string());
    egocap::CameraCalibration c{fs::path(out_path).stem().string(), r.camera, std::nullopt};
    egocap::save_camera_file(c, out_path);
    std::cout << r.brief() << "\n";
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
