// egocap session init DIR [--name NAME] [--subject ID] [--split train|validation]
//                         [--frame-rate HZ] [--fisheye-fov DEG] [--force] [--dry-run]
//
// Wiring only: capture/session_init.h reads the folder, capture/session.h writes the manifest.

#include <iostream>

#include "capture/session.h"
#include "capture/session_init.h"
#include "cli/registry.h"
#include "core/error.h"

namespace {

namespace fs = std::filesystem;

struct InitArgs {
  std::string dir;
  egocap::capture::SessionInitOptions options;
  double frame_rate_hz = 0, fisheye_fov_deg = 0;
  bool force = false, dry_run = false;
};

void run_init(InitArgs args) {
  if (args.frame_rate_hz != 0) args.options.frame_rate_hz = args.frame_rate_hz;
  if (args.fisheye_fov_deg != 0) args.options.fisheye_field_of_view_deg = args.fisheye_fov_deg;
  const fs::path manifest = fs::path(args.dir) / "session.json";
  std::error_code ec;
  if (!args.dry_run && !args.force && fs::exists(manifest, ec))
    egocap::throw_input_error(manifest.string(), "a manifest is already there (--force replaces it)");
  egocap::capture::SessionInit init = egocap::capture::init_session(args.dir, args.options);
  init.session.created_by = "egocap session init " EGOCAP_VERSION;
  for (const auto& line : init.found) std::cout << "found: " << line << "\n";
  for (const auto& line : init.missing) std::cout << "missing: " << line << "\n";
  if (args.dry_run) {
    std::cout << egocap::capture::session_to_json(init.session, init.session.root).dump(2) << "\n";
    return;
  }
  const fs::path written = egocap::capture::write_session(init.session, init.session.root);
  std::cout << "wrote " << written.string() << ": " << init.session.sequences.size() << " takes, "
            << init.session.static_cameras.size() << " static and " << init.session.fisheye_cameras.size()
            << " fisheye cameras; "
            << (init.missing.empty() ? std::string("ready to ingest")
                                     : std::to_string(init.missing.size()) + " thing(s) missing (above)")
            << "\n";
}

void register_session(CLI::App& root) {
  static InitArgs args;
  CLI::App* session = egocap::cli::subcommand(root, "session", "Session manifests (session.json)");
  CLI::App* init = session->add_subcommand(
      "init", "Write DIR/session.json from a folder of recordings laid out as capture/session_init.h says "
              "(boards/, sequences/<take>/static|fisheye/<camera>.mp4, mocap.bvh), and say what is missing");
  init->add_option("DIR", args.dir, "the session folder")->required();
  init->add_option("--name", args.options.name, "session name (default: the folder's name)");
  init->add_option("--subject", args.options.subject, "the wearer's id, every take's subject")
      ->capture_default_str();
  init->add_option("--split", args.options.split, "the subject's split: train or validation")->capture_default_str();
  init->add_option("--frame-rate", args.frame_rate_hz,
                   "frames per second of takes recorded as stills (videos state their own)");
  init->add_option("--fisheye-fov", args.fisheye_fov_deg,
                   "the head-mounted lenses' full field of view in degrees, as their maker states it");
  init->add_flag("--force", args.force, "replace an existing session.json");
  init->add_flag("--dry-run", args.dry_run, "print the manifest instead of writing it");
  init->callback([] { run_init(args); });
}

}  // namespace

EGOCAP_REGISTER_COMMANDS(25, register_session);
