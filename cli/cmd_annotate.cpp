// egocap annotate --db FILE [options]       mocap -> 2D fisheye labels (annotate/pipeline.h)
// egocap export coco --db FILE --out DIR    COCO keypoints JSON per split (annotate/coco_export.h)

#include <iostream>

#include "annotate/coco_export.h"
#include "annotate/pipeline.h"
#include "cli/registry.h"
#include "core/error.h"
#include "storage/store.h"

namespace {

void register_annotate(CLI::App& root) {
  static std::string db_path;
  static egocap::annotate::AnnotateOptions opt;
  static std::string session, sequence;
  static bool no_occlusion = false, no_mirror = false;
  CLI::App* a = root.add_subcommand("annotate",
                                    "Project the external mocap into every fisheye camera: 2D labels with COCO "
                                    "visibility, mirrored right->left records (resumable)");
  a->add_option("--db", db_path, "the label store (after ingest and track-rig)")->required();
  a->add_option("--mapping", opt.mapping,
                "mocap names -> labels: built-in (captury, cmu, vicon, egocap) or a .json file")
      ->capture_default_str();
  a->add_option("--units", opt.units, "mocap units: auto, m, cm, mm, in, cmu or metres per unit")->capture_default_str();
  a->add_option("--axes", opt.axes,
                "studio axes as signed mocap axes: y_up (= x-zy), z_up (= xyz), zxy, ...")
      ->capture_default_str();
  a->add_option("--mocap-offset", opt.mocap_offset_s, "seconds: mocap time = video time + offset")->capture_default_str();
  a->add_flag("--allow-partial-mocap", opt.allow_partial_mocap,
              "frames outside the mocap get visibility 0 instead of an error");
  a->add_flag("--no-occlusion", no_occlusion, "skip the body occlusion test (visibility 2 inside the image)");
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

void register_export(CLI::App& root) {
  static std::string db_path, out_dir, images = "link", session;
  static bool no_mirrored = false;
  static bool augmented = false;
  CLI::App* ex = egocap::cli::subcommand(root, "export", "Write datasets in other tools' formats");
  CLI::App* c = ex->add_subcommand("coco", "COCO keypoints JSON, one file per split (train/validation by subject)");
  c->add_option("--db", db_path, "the label store")->required();
  c->add_option("--out", out_dir, "output folder")->required();
  c->add_option("--images", images, "link (relative paths), copy, or none")
      ->check(CLI::IsMember({"link", "copy", "none"}))
      ->capture_default_str();
  c->add_option("--session", session, "only this session");
  c->add_flag("--no-mirrored", no_mirrored, "leave out the mirrored records");
  c->add_flag("--augmented", augmented,
              "also write <split>_augmented.json: the augmented samples (egocap augment), keypoints transformed");
  c->callback([] {
    egocap::annotate::CocoExportOptions o;
    o.out_dir = out_dir;
    o.images = images == "copy"   ? egocap::annotate::CocoImageMode::kCopy
               : images == "none" ? egocap::annotate::CocoImageMode::kNone
                                  : egocap::annotate::CocoImageMode::kLink;
    o.include_mirrored = !no_mirrored;
    if (!session.empty()) o.session = session;
    o.quiet = egocap::cli::quiet();
    egocap::storage::OpenOptions so;
    so.read_only = true;
    const auto store = egocap::storage::Store::open(db_path, so);
    const auto summary = egocap::annotate::export_coco(store, o);
    std::cout << summary.brief() << "\n";
    for (const auto& f : summary.files) std::cout << f.string() << "\n";
    if (augmented) {
      const auto aug = egocap::annotate::export_coco_augmented(store, o);
      std::cout << "augmented samples: " << aug.brief() << "\n";
      for (const auto& f : aug.files) std::cout << f.string() << "\n";
    }
  });
}

}  // namespace

EGOCAP_REGISTER_COMMANDS(60, register_annotate);
EGOCAP_REGISTER_COMMANDS(90, register_export);
