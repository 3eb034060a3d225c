// egocap db info|migrate --db FILE
// egocap export coco --db FILE --out DIR    COCO keypoints JSON per split (storage/coco_export.h)

#include <iostream>

#include "cli/registry.h"
#include "augment/batch.h"
#include "augment/matte.h"
#include "core/error.h"
#include "core/log.h"
#include "storage/coco_export.h"
#include "storage/store.h"

namespace {

void register_db(CLI::App& root) {
  CLI::App* db = egocap::cli::subcommand(root, "db", "The label store (SQLite): schema version, row counts, migrations");
  db->require_subcommand(1);

  static std::string db_path;  // CLI11 binds options to storage that outlives parse()
  static bool as_json = false;

  CLI::App* info = db->add_subcommand("info", "Print the schema version and the row count of every table");
  info->add_option("--db", db_path, "the label store file")->required();
  info->add_flag("--json", as_json, "print JSON instead of text");
  info->callback([] {
    egocap::storage::OpenOptions opt;
    opt.read_only = true;  // inspecting must not change the file (no migration)
    const auto store = egocap::storage::Store::open(db_path, opt);
    const auto i = store.info();
    if (as_json)
      std::cout << egocap::storage::info_to_json(i).dump(2) << "\n";
    else
      std::cout << egocap::storage::format_info(i);
  });

  CLI::App* migrate = db->add_subcommand("migrate", "Create the store or bring its schema to the latest version");
  migrate->add_option("--db", db_path, "the label store file (created if missing)")->required();
  migrate->callback([] {
    egocap::storage::OpenOptions opt;
    opt.migrate = false;  // open without migrating to report what changes
    opt.read_only = true;
    int before = 0;
    if (std::filesystem::exists(db_path)) before = egocap::storage::Store::open(db_path, opt).schema_version();
    auto store = egocap::storage::Store::open(db_path);  // migrates
    const int after = store.schema_version();
    if (after == before)
      spdlog::info("{}: schema already at version {}", db_path, after);
    else
      spdlog::info("{}: migrated schema version {} -> {}", db_path, before, after);
  });
}

void register_export(CLI::App& root) {
  static std::string db_path, out_dir, images = "link", session;
  static bool no_mirrored = false;
  static bool augmented = false;
  static bool masks = false, mask_png = false;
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
  c->add_flag("--masks", masks,
              "body masks: each annotation's segmentation (COCO RLE) from the green-screen keyer's matte "
              "(with --augmented: each sample's too, moved by its scale and mirror)");
  c->add_flag("--mask-png", mask_png, "with --masks: also write each mask as a PNG under masks/");
  c->callback([] {
    egocap::storage::CocoExportOptions o;
    o.out_dir = out_dir;
    o.images = images == "copy"   ? egocap::storage::CocoImageMode::kCopy
               : images == "none" ? egocap::storage::CocoImageMode::kNone
                                  : egocap::storage::CocoImageMode::kLink;
    o.include_mirrored = !no_mirrored;
    if (!session.empty()) o.session = session;
    o.quiet = egocap::cli::quiet();
    if (mask_png && !masks) throw egocap::InputError("--mask-png: needs --masks");
    if (masks) {
      o.matte = [](const cv::Mat& bgr8) {
        egocap::augment::Matte matte;
        egocap::augment::compute_matte(bgr8, egocap::augment::KeyOptions{}, matte, "export coco --masks");
        return matte.alpha.clone();
      };
      o.mask_png = mask_png;
      o.sample_mask = [](const nlohmann::json& params) {
        return egocap::augment::sample_body_mask(
            egocap::augment::SampleDocument::from_json(params, "export coco --augmented --masks: a sample's parameters"));
      };
    }
    // Not read-only: the export records which images it found not to decode
    // (and the sizes of those it decoded first), for every later stage.
    egocap::storage::OpenOptions so;
    so.create_if_missing = false;
    auto store = egocap::storage::Store::open(db_path, so);
    const auto summary = egocap::storage::export_coco(store, o);
    std::cout << summary.brief() << "\n";
    for (const auto& f : summary.files) std::cout << f.string() << "\n";
    if (augmented) {
      const auto aug = egocap::storage::export_coco_augmented(store, o);
      std::cout << "augmented samples: " << aug.brief() << "\n";
      for (const auto& f : aug.files) std::cout << f.string() << "\n";
    }
  });
}

}  // namespace

EGOCAP_REGISTER_COMMANDS(80, register_db);
EGOCAP_REGISTER_COMMANDS(90, register_export);
