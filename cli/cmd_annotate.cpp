// egocap annotate --db FILE [options]       mocap -> 2D fisheye labels (annotate/pipeline.h)

#include <iostream>

#include "annotate/pipeline.h"
#include "augment/matte.h"
#include "cli/registry.h"
#include "core/error.h"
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
  a->add_option("--axes", opt.axes,
                "studio axes as signed mocap axes: y_up (= x-zy: a Y-up mocap into the Z-up studio), z_up (= xyz: the "
                "mocap's world is already the studio's), zxy, ...")
      ->capture_default_str();
  a->add_option("--mocap-offset", opt.mocap_offset_s, "seconds: mocap time = video time + offset")->capture_default_str();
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
      ->check(CLI::PositiveNumber);
  a->add_flag("--no-girth-fit", no_girth_fit, "use the model's proportions instead of fitting the girth");
  a->add_option("--girth-fit-frames", opt.girth_fit_frames, "frames per sequence the girth is fitted on")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  a->add_flag("--no-mirror", no_mirror, "do not store mirrored right->left records");
  a->add_option("--mirror-from", opt.mirror_from, "camera whose labels are mirrored (default: name with 'right')");
  a->add_option("--mirror-to", opt.mirror_to, "camera they are mirrored onto (default: name with 'left')");
  a->add_option("--rig", opt.rig_file, "rig definition JSON giving rig_from_camera where the store has none");
  a->add_option("--session", session, "only this session");
  a->add_option("--sequence", sequence, "only this sequence");
  a->add_option("--batch-frames", opt.batch_frames, "frames per transaction")->capture_default_str()->check(
      CLI::PositiveNumber);
  a->callback([] {
    opt.occlusion = !no_occlusion;
    opt.mirror = !no_mirror;
    if (girth > 0) opt.girth_scale = girth;
    opt.fit_girth = !no_girth_fit;
    // The silhouettes come from augment's green-screen keyer (default key).
    opt.silhouette_alpha = [](const cv::Mat& bgr8) {
      egocap::augment::Matte matte;
      egocap::augment::compute_matte(bgr8, egocap::augment::KeyOptions{}, matte, "girth fit");
      return matte.alpha.clone();
    };
    if (!session.empty()) opt.session = session;
    if (!sequence.empty()) opt.sequence = sequence;
    opt.quiet = egocap::cli::quiet();
    egocap::storage::OpenOptions o;
    o.create_if_missing = false;
    auto store = egocap::storage::Store::open(db_path, o);
    const auto summary = egocap::annotate::run_annotate(store, opt);
    std::cout << summary.brief() << "\n";
  });
}

}  // namespace

EGOCAP_REGISTER_COMMANDS(60, register_annotate);
