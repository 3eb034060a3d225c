// egocap camera project|unproject --model FILE  (stdin -> stdout)

#include <iostream>

#include "cli/registry.h"
#include "core/camera_io.h"
#include "core/log.h"
#include "core/point_stream.h"

namespace {

void register_camera(CLI::App& root) {
  CLI::App* camera = egocap::cli::subcommand(root, "camera", "Camera models: project points, unproject pixels");
  camera->require_subcommand(1);

  static std::string model_path;  // CLI11 binds options to storage that outlives parse()
  auto add = [&](const char* name, const char* help, bool forward) {
    CLI::App* cmd = camera->add_subcommand(name, help);
    cmd->add_option("--model", model_path,
                    "OCamCalib calib_results.txt, workbench JSON, or OpenCV pinhole YAML/XML/JSON")
        ->required();
    cmd->callback([forward] {
      const egocap::CameraCalibration cal = egocap::load_camera_file(model_path);
      const auto stats = forward ? egocap::project_point_stream(cal.model, std::cin, std::cout)
                                 : egocap::unproject_pixel_stream(cal.model, std::cin, std::cout);
      std::cout.flush();
      if (stats.invalid > 0)
        spdlog::warn("{} of {} {} (printed as nan)", stats.invalid, stats.points,
                     forward ? "points are not projectable: behind the lens, beyond its valid field of view, or the "
                               "camera centre (0, 0, 0)"
                             : "pixels are outside the model's valid field of view");
    });
  };
  add("project", "Read 'X Y Z' lines (metres, camera frame: x right, y down, z forward), print 'u v' pixels",
      true);
  add("unproject", "Read 'u v' pixel lines, print unit rays 'X Y Z' in the camera frame", false);
}

}  // namespace

EGOCAP_REGISTER_COMMANDS(10, register_camera);
