// egocap validate --db FILE [options]     named faults of the stored labels (validate/validate.h)

#include <iostream>

#include <fmt/format.h>

#include "augment/matte.h"
#include "cli/registry.h"
#include "cli/static_board.h"
#include "core/error.h"
#include "core/json_io.h"
#include "storage/store.h"
#include "validate/validate.h"

namespace {

/// --fail-on-fault with flagged frames: exit 3, which no other failure uses.
class FaultsFound : public egocap::Error {
 public:
  using Error::Error;
  int exit_code() const override { return 3; }
};

void register_validate(CLI::App& root) {
  static std::string db_path, session, sequence, json_path;
  static bool fail_on_fault = false;
  static egocap::validate::ValidateOptions opt;
  CLI::App* a = root.add_subcommand(
      "validate",
      "Check the stored labels for named faults (mocap clock offset, rig-pose glitches, left/right swaps, mocap "
      "dropouts and spikes); verdicts into the store's qc_results (after annotate)");
  a->add_option("--db", db_path, "the label store (after track-rig and annotate)")->required();
  a->add_option("--session", session, "only this session");
  a->add_option("--sequence", sequence, "only this sequence");
  a->add_option("--json", json_path, "also write the verdicts (flagged frames, clock estimate) as JSON here");
  a->add_flag("--fail-on-fault", fail_on_fault, "exit 3 when any frame is flagged (for pipelines)");
  a->add_option("--offset-flag-frames", opt.checks.offset_flag_frames,
                "a mocap clock lag of at least this many frames is a fault")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  a->add_option("--glitch-mm", opt.checks.glitch_min_mm, "a rig pose this far from its neighbours' motion is a glitch")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  a->add_option("--glitch-deg", opt.checks.glitch_min_deg, "the same in rotation, degrees")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  static bool no_static_images = false;
  a->add_flag("--no-static-images", no_static_images,
              "skip the check of every rig pose against the static cameras' images (the board detected again near the "
              "pose and its reprojection RMS over the corners: about track-rig's cost per frame)");
  static bool no_images = false;
  a->add_flag("--no-images", no_images, "skip the checks that read the fisheye images (labels on the body, images exchanged)");
  a->add_option("--image-stride", opt.image_stride, "check the images of every N-th frame")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  a->callback([] {
    // The image checks' matte: augment's keyer with the silhouette band
    // (annotate's girth fit uses the same).
    if (!no_images)
      opt.matte = [](const cv::Mat& bgr8) {
        egocap::augment::Matte matte;
        egocap::augment::compute_matte(bgr8, egocap::augment::silhouette_key_options(bgr8.size()), matte, "validate");
        return matte.alpha.clone();
      };
    if (!no_static_images) opt.static_board = egocap::cli::static_board_source();
    if (!session.empty()) opt.session = session;
    if (!sequence.empty()) opt.sequence = sequence;
    opt.quiet = egocap::cli::quiet();
    egocap::storage::OpenOptions o;
    o.create_if_missing = false;
    auto store = egocap::storage::Store::open(db_path, o);
    const auto summary = egocap::validate::run_validate(store, opt);
    if (!json_path.empty()) egocap::write_json_file(json_path, summary.to_json());
    std::cout << "validate: " << summary.brief() << "\n";
    if (fail_on_fault && summary.frames_flagged > 0)
      throw FaultsFound(fmt::format("validate: {} of {} frames flagged (--fail-on-fault)", summary.frames_flagged,
                                    summary.frames_scored));
  });
}

}  // namespace

EGOCAP_REGISTER_COMMANDS(66, register_validate);
