// egocap calibrate fisheye --images DIR|VIDEO --board BOARD.json --out calib_results.txt
//                          [--json MODEL.json] [--report REPORT.json]
//                          [--update-session SESSION_DIR --camera NAME]
// Detects the board in every image (or video frame), calibrates the OCamCalib
// model (capture/fisheye_images.h) and writes OCamCalib's calib_results.txt,
// with the lens's image circle seen in the images as an egocap comment line
// after the last block (where OCamCalib's C reader stops reading), also in
// --json (image_circle) and --report (image_circle, with the rim's angles).

#include <filesystem>
#include <iostream>
#include <optional>

#include "capture/fisheye_images.h"
#include "capture/session.h"
#include "cli/checks.h"
#include "cli/registry.h"
#include "core/camera_io.h"
#include "core/error.h"
#include "core/json_io.h"
#include "core/log.h"

namespace {

struct FisheyeArgs {
  std::string images, board, out, json, report, update_session, camera;
  int pol_degree = 4;
  int threads = 2;
  int video_stride = 1;
};

void register_fisheye(CLI::App& root) {
  CLI::App* calibrate = egocap::cli::subcommand(root, "calibrate", "Calibrate cameras (fisheye intrinsics, studio, rig)");
  static FisheyeArgs args;  // CLI11 binds options to storage that outlives parse()
  CLI::App* cmd = calibrate->add_subcommand(
      "fisheye", "Calibrate a fisheye camera (OCamCalib model) from images of a checkerboard");
  cmd->add_option("--images", args.images, "Folder of images (.png/.jpg/...) or a video file")->required();
  cmd->add_option("--board", args.board, "Board file (schemas/board.schema.json, or Kalibr's target .yaml)")->required();
  cmd->add_option("--out", args.out, "OCamCalib calib_results.txt to write")->required();
  cmd->add_option("--json", args.json, "Also write the model as workbench JSON (camera-model schema)");
  cmd->add_option("--report", args.report, "Write the calibration report (per-image RMS, rejections) as JSON");
  cmd->add_option("--pol-degree", args.pol_degree, "Degree N of the direct polynomial (toolbox default 4)")
      ->check(egocap::cli::integer_in(2, 8));
  cmd->add_option("--threads", args.threads, "Threads for detection and the solver")
      ->check(egocap::cli::integer_in(1, 64));
  cmd->add_option("--video-stride", args.video_stride, "Use every n-th video frame")
      ->check(egocap::cli::integer_in(1, 100000));
  cmd->add_option("--update-session", args.update_session,
                  "SESSION_DIR: rewrite its session.json so that fisheye camera --camera uses the written --out");
  cmd->add_option("--camera", args.camera, "with --update-session: the session's fisheye camera calibrated");
  cmd->callback([] {
    // The session first: a wrong camera name fails before the calibration's work.
    std::optional<egocap::capture::Session> session;
    if (!args.update_session.empty() || !args.camera.empty()) {
      if (args.update_session.empty() || args.camera.empty())
        throw egocap::InputError("calibrate fisheye: --update-session SESSION_DIR and --camera NAME go together");
      session = egocap::capture::read_session(args.update_session);
      if (!session->find_fisheye_camera(args.camera))
        throw egocap::InputError(fmt::format("{}: --camera: no fisheye camera '{}' in the session",
                                             args.update_session, args.camera));
    }
    const egocap::capture::Board board = egocap::capture::Board::load(args.board);
    const auto frames = egocap::capture::read_calibration_frames(args.images, args.video_stride);
    if (!egocap::cli::quiet()) spdlog::info("detecting the board in {} images from {}", frames.size(), args.images);
    egocap::capture::OCamCalibrationOptions opt;
    opt.pol_degree = args.pol_degree;
    opt.num_threads = args.threads;
    egocap::capture::FisheyeDetectionOptions det;
    det.num_threads = args.threads;
    const egocap::capture::FisheyeCalibrationResult run = egocap::capture::calibrate_fisheye_frames(frames, board, opt, det);
    const auto& rep = run.result;
    for (const auto& ir : rep.images)
      if (!ir.used) spdlog::warn("{}: not used: {} ({})", ir.image_name, ir.rejection, ir.detail);
    egocap::save_ocam_txt(run.result.camera, args.out);
    if (!args.json.empty()) {
      egocap::CameraCalibration cal;
      cal.name = "fisheye";
      cal.model = run.result.camera;
      egocap::save_camera_file(cal, args.json);
    }
    if (!args.report.empty()) {
      nlohmann::json j = run.to_json();
      j["images_source"] = args.images;
      j["board"] = args.board;
      egocap::write_json_file(args.report, j);
    }
    if (!egocap::cli::quiet()) {
      spdlog::info("{}", rep.brief());
      if (run.image_circle_angles)
        spdlog::info("calibration images: {}; its rim is {:.1f}..{:.1f} deg from the axis (recorded in {})",
                     run.image_circle.brief(), egocap::rad_to_deg(run.image_circle_angles->min_rad),
                     egocap::rad_to_deg(run.image_circle_angles->max_rad), args.out);
      else
        spdlog::info("calibration images: {}", run.image_circle.brief());
    }
    if (session) {
      for (auto& fc : session->fisheye_cameras)
        if (fc.name == args.camera) fc.calibration = std::filesystem::absolute(args.out);
      egocap::capture::write_session(*session, session->root);
    }
    std::cout << run.brief() << " -> " << args.out << "\n";
  });
}

}  // namespace

EGOCAP_REGISTER_COMMANDS(40, register_fisheye);
