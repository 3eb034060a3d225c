// egocap annotate --db FILE [options]        mocap -> 2D fisheye labels (annotate/pipeline.h)
// egocap register-mocap --db FILE [options]  the mocap's clock and world from the rig (annotate/register_mocap.h)

#include <iostream>

#include "annotate/labels.h"
#include "annotate/pipeline.h"
#include "annotate/register_mocap.h"
#include "augment/matte.h"
#include "cli/checks.h"
#include "cli/registry.h"
#include "cli/shard_options.h"
#include "core/error.h"
#include "core/json_io.h"
#include "storage/store.h"

namespace {

void register_annotate(CLI::App& root) {
  static std::string db_path;
  static egocap::annotate::AnnotateOptions opt;
  static std::string session, sequence;
  static bool no_occlusion = false, no_mirror = false, no_girth_fit = false;
  static double girth = 0;
  CLI::App* a = root.add_subcommand("annotate",
                                    "Project the external mocap into every fisheye camera: 2D labels with COCO "
                                    "visibility, mirrored right->left records (resumable)");
  a->add_option("--db", db_path, "the label store (after ingest and track-rig)")->required();
  a->add_option("--mapping", opt.mapping,
                "mocap names -> labels: built-in (captury, cmu, vicon, egocap) or a .json file")
      ->capture_default_str();
  a->add_option("--units", opt.units, "mocap units: auto, m, cm, mm, in, cmu or metres per unit")->capture_default_str();
  CLI::Option* axes_flag = a->add_option("--axes", opt.axes,
                "studio axes as signed mocap axes: y_up (= x-zy: a Y-up mocap into the Z-up studio), z_up (= xyz: the "
                "mocap's world is already the studio's), zxy, ...")
      ->capture_default_str();
  CLI::Option* offset_flag =
      a->add_option("--mocap-offset", opt.mocap_offset_s, "seconds: mocap time = video time + offset")
          ->capture_default_str();
  static std::string registration = "auto";
  a->add_option("--mocap-registration", registration,
                "auto: a sequence's stored registration (egocap register-mocap) places its mocap, else --axes and "
                "--mocap-offset do; require: refuse a sequence without one; none: --axes and --mocap-offset only")
      ->check(CLI::IsMember({"auto", "require", "none"}))
      ->capture_default_str();
  a->add_option("--max-head-to-rig", opt.max_head_to_rig_m,
                "metres: refuse when the mocap's head is farther than this from the rig's fisheye cameras in any "
                "frame (0 = no check)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  a->add_flag("--allow-partial-mocap", opt.allow_partial_mocap,
              "frames outside the mocap get visibility 0 instead of an error");
  a->add_flag("--no-occlusion", no_occlusion, "skip the body occlusion test (visibility 2 inside the image)");
  a->add_option("--girth", girth,
                "the subject's build for the occlusion body (1 = the body model's proportions); default: fitted to "
                "the fisheye silhouettes")
      ->check(egocap::cli::positive_number());
  a->add_flag("--no-girth-fit", no_girth_fit, "use the model's proportions instead of fitting the girth");
  a->add_option("--girth-fit-frames", opt.girth_fit_frames, "frames per sequence the girth is fitted on")
      ->capture_default_str()
      ->check(egocap::cli::positive_integer());
  a->add_flag("--no-mirror", no_mirror, "do not store mirrored right->left records");
  a->add_option("--mirror-from", opt.mirror_from, "camera whose labels are mirrored (default: name with 'right')");
  a->add_option("--mirror-to", opt.mirror_to, "camera they are mirrored onto (default: name with 'left')");
  a->add_option("--rig", opt.rig_file, "rig definition JSON giving rig_from_camera where the store has none");
  a->add_option("--session", session, "only this session");
  a->add_option("--sequence", sequence, "only this sequence");
  a->add_option("--batch-frames", opt.batch_frames, "frames per transaction")->capture_default_str()->check(
      egocap::cli::positive_integer());
  static egocap::cli::ShardArgs shard;
  egocap::cli::add_shard_options(a, shard, "shards are cut in chunks of this many frames");
  a->callback([axes_flag, offset_flag] {
    opt.mocap_registration = registration == "require" ? egocap::annotate::MocapRegistrationUse::kRequire
                             : registration == "none"  ? egocap::annotate::MocapRegistrationUse::kIgnore
                                                       : egocap::annotate::MocapRegistrationUse::kAuto;
    opt.placement_given = axes_flag->count() > 0 || offset_flag->count() > 0;
    opt.occlusion = !no_occlusion;
    opt.mirror = !no_mirror;
    if (girth > 0) opt.girth_scale = girth;
    opt.fit_girth = !no_girth_fit;
    // The silhouettes come from augment's green-screen keyer, set for a
    // silhouette's soft edge (silhouette_key_options).
    opt.silhouette_alpha = [](const cv::Mat& bgr8) {
      egocap::augment::Matte matte;
      egocap::augment::compute_matte(bgr8, egocap::augment::silhouette_key_options(bgr8.size()), matte, "girth fit");
      return matte.alpha.clone();
    };
    if (!session.empty()) opt.session = session;
    if (!sequence.empty()) opt.sequence = sequence;
    opt.quiet = egocap::cli::quiet();
    egocap::cli::run_maybe_sharded(
        "annotate", db_path, shard, [&](const std::filesystem::path& db, const egocap::storage::ShardSlice* slice) {
          opt.shard = slice;
          egocap::storage::OpenOptions o;
          o.create_if_missing = false;
          auto store = egocap::storage::Store::open(db, o);
          const auto summary = egocap::annotate::run_annotate(store, opt);
          std::cout << summary.brief() << "\n";
        });
  });
}

void register_register_mocap(CLI::App& root) {
  static std::string db_path, session, sequence, json_out;
  static egocap::annotate::RegisterMocapOptions opt;
  static std::vector<double> offset_range;
  CLI::App* r = root.add_subcommand(
      "register-mocap",
      "The mocap's clock offset and world (rotation, translation; scale if asked) from the tracked rig and the "
      "mocap's head, stored for annotate (after track-rig)");
  r->add_option("--db", db_path, "the label store (after ingest and track-rig)")->required();
  r->add_option("--mapping", opt.mapping, "mocap names -> labels (the head label): as annotate's --mapping")
      ->capture_default_str();
  r->add_option("--units", opt.units, "mocap units, as annotate's --units (annotate must use the same)")
      ->capture_default_str();
  r->add_option("--offset-range", offset_range,
                "MIN,MAX seconds: search the offset (t_mocap = t_video + offset) only here (default: every offset "
                "that keeps --min-overlap of the frames inside the mocap)")
      ->delimiter(',')
      ->expected(2);
  r->add_option("--min-overlap", opt.registration.min_overlap,
                "fraction of the frames with a rig pose that must fall inside the mocap at an offset")
      ->capture_default_str();
  static std::string axes;
  r->add_option("--axes", axes,
                "the mocap's world is the studio's through these axes (as annotate's --axes: a marker-less system "
                "calibrated with the studio's cameras): estimate only the clock offset (default: the world too)");
  r->add_flag("--estimate-scale", opt.registration.estimate_scale,
              "estimate the mocap's scale too (units unknown); annotate then applies it");
  r->add_option("--huber", opt.registration.huber_m, "metres: robust loss scale on a frame's residual")
      ->capture_default_str();
  r->add_option("--max-rms", opt.registration.max_rms_m,
                "metres: refuse a fit whose RMS is larger (the mocap's head does not follow the rig)")
      ->capture_default_str();
  r->add_option("--session", session, "only this session");
  r->add_option("--sequence", sequence, "only this sequence");
  r->add_option("--json", json_out, "also write every sequence's result to this JSON file");
  r->callback([] {
    if (offset_range.size() == 2) {
      opt.registration.offset_min_s = offset_range[0];
      opt.registration.offset_max_s = offset_range[1];
    }
    if (!axes.empty()) opt.registration.fixed_world_from_mocap = egocap::annotate::world_from_mocap_axes(axes, "--axes");
    if (!session.empty()) opt.session = session;
    if (!sequence.empty()) opt.sequence = sequence;
    egocap::storage::OpenOptions o;
    o.create_if_missing = false;
    auto store = egocap::storage::Store::open(db_path, o);
    const auto summary = egocap::annotate::run_register_mocap(store, opt);
    if (!json_out.empty()) {
      nlohmann::json j = {{"format", "egocap-mocap-registration"}, {"version", 1}, {"settings", opt.to_json()},
                          {"sequences", nlohmann::json::object()}};
      for (const auto& s : summary.sequences) j["sequences"][s.name] = s.result.to_json();
      egocap::write_json_file(json_out, j);
    }
    std::cout << summary.brief() << "\n";
  });
}

}  // namespace

EGOCAP_REGISTER_COMMANDS(60, register_annotate);
EGOCAP_REGISTER_COMMANDS(55, register_register_mocap);
