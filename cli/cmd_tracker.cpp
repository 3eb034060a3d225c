// egocap track-body --db FILE [options]     the bundled tracker over the fisheye frames (validate/track_body.h)

#include <iostream>

#include "augment/matte.h"
#include "cli/checks.h"
#include "cli/registry.h"
#include "cli/shard_options.h"
#include "storage/store.h"
#include "validate/track_body.h"

namespace {

void register_track_body(CLI::App& root) {
  static std::string db_path, session, sequence, detections, init = "previous", colour_term = "composite",
                     solver = "adam";
  static double jitter_deg = 0.0;
  static egocap::validate::TrackBodyOptions opt;
  CLI::App* a = root.add_subcommand("track-body",
                                    "Re-estimate the body pose of every frame from the two fisheye views with the "
                                    "bundled EgoCap tracker (after annotate; resumable)");
  a->add_option("--db", db_path, "the label store (after ingest, track-rig and annotate)")->required();
  a->add_option("--session", session, "only this session");
  a->add_option("--sequence", sequence, "only this sequence");
  a->add_option("--detections", detections, "2D joint detections, .json or .csv (tracker/detections.h)")
      ->check(CLI::ExistingFile);
  a->add_flag("--stochastic", opt.tracker.stochastic,
              "sample 5 % of the pixels and drop half the Gaussians from the gradient per iteration");
  a->add_option("--init", init, "start each frame from the previous frame's result or from the mocap's pose")
      ->check(CLI::IsMember({"previous", "mocap"}))
      ->capture_default_str();
  a->add_option("--init-jitter-deg", jitter_deg,
                "move each start taken from the mocap by a uniform draw in +-this many degrees per pose parameter "
                "(a check of the tracker's basin)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 45.0));
  a->add_option("--init-jitter-seed", opt.init_jitter_seed, "the draws of --init-jitter-deg")->capture_default_str();
  a->add_option("--colour-term", colour_term,
                "composite (image-formation residual, needs the green screen) or dissimilarity (the paper's)")
      ->check(CLI::IsMember({"composite", "dissimilarity"}))
      ->capture_default_str();
  a->add_option("--solver", solver, "adam or gradient_descent (the paper's, with a line search)")
      ->check(CLI::IsMember({"adam", "gradient_descent"}))
      ->capture_default_str();
  a->add_option("--iterations", opt.tracker.iterations, "per frame")->capture_default_str()->check(
      egocap::cli::positive_integer());
  a->add_option("--resolution", opt.tracker.energy.resolution, "grid cells per side of each view")
      ->capture_default_str()
      ->check(CLI::Range(16, 1024));
  a->add_option("--lambda-pose", opt.tracker.energy.lambda_pose,
                "weight of E_pose's pull towards the rest pose (what decides a limb the views do not show)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  a->add_option("--adam-floor", opt.tracker.adam_floor, "Adam's denominator floor, a fraction of the largest RMS gradient")
      ->capture_default_str();
  static egocap::cli::ShardArgs shard;
  egocap::cli::add_shard_options(a, shard,
                                 "the previous poses are dropped every this many frames (a chunk starts as a "
                                 "sequence does), and shards are cut at those frames");
  a->callback([] {
    if (!session.empty()) opt.session = session;
    if (!sequence.empty()) opt.sequence = sequence;
    if (!detections.empty()) opt.detections = detections;
    opt.init_jitter_rad = egocap::deg_to_rad(jitter_deg);
    opt.init = init == "mocap" ? egocap::validate::BodyInit::kMocap : egocap::validate::BodyInit::kPrevious;
    opt.tracker.solver = solver == "adam" ? egocap::tracker::Solver::kAdam : egocap::tracker::Solver::kGradientDescent;
    if (colour_term == "composite") {
      opt.tracker.energy.colour_term = egocap::tracker::ColourTerm::kComposite;
      opt.tracker.energy.colour_weight = 100.0;  // tests/tracker/energy_test.cpp, SolvePose
      opt.tracker.tolerance = 1e-9;
    }
    // The backdrop: what augment's green-screen keyer calls background.
    opt.backdrop_alpha = [](const cv::Mat& bgr8) {
      egocap::augment::Matte matte;
      egocap::augment::compute_matte(bgr8, egocap::augment::KeyOptions{}, matte, "track-body");
      return matte.alpha.clone();
    };
    opt.quiet = egocap::cli::quiet();
    opt.restart_every_frames = static_cast<int>(shard.chunk_frames);
    egocap::cli::run_maybe_sharded(
        "track-body", db_path, shard, [&](const std::filesystem::path& db, const egocap::storage::ShardSlice* slice) {
          opt.shard = slice;
          egocap::storage::OpenOptions o;
          o.create_if_missing = false;
          auto store = egocap::storage::Store::open(db, o);
          const auto summary = egocap::validate::run_track_body(store, opt);
          std::cout << summary.brief() << "\n";
        });
  });
}

}  // namespace

EGOCAP_REGISTER_COMMANDS(65, register_track_body);
