// egocap db info|migrate --db FILE
// egocap db merge --out FILE SHARD...      shard stores into one (storage/shard.h)
// egocap slurm plan --db FILE --stages ... --shards N --out DIR   sbatch scripts (storage/slurm_plan.h)
// egocap export coco --db FILE --out DIR    COCO keypoints JSON per split (storage/coco_export.h)

#include <iostream>

#include "cli/registry.h"
#include "augment/batch.h"
#include "augment/matte.h"
#include "core/error.h"
#include "core/log.h"
#include "storage/coco_export.h"
#include "storage/shard.h"
#include "storage/slurm_plan.h"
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

void register_shards(CLI::App& root) {
  CLI::App* db = egocap::cli::subcommand(root, "db", "The label store (SQLite): schema version, row counts, migrations");
  static std::string out, input;
  static std::vector<std::string> shards;
  CLI::App* merge = db->add_subcommand(
      "merge", "Merge the shard stores of one stage (--shard runs) into the store one process would have written");
  merge->add_option("--out", out, "the merged store (replaced when the merge succeeds)")->required();
  merge->add_option("SHARD", shards, "every shard store of the stage, in any order")->required();
  merge->add_option("--input", input, "the store the shards were copied from, if it moved since");
  merge->callback([] {
    std::vector<std::filesystem::path> paths(shards.begin(), shards.end());
    const auto summary = egocap::storage::merge_shard_stores(
        out, paths, input.empty() ? std::nullopt : std::optional<std::filesystem::path>(input));
    std::cout << egocap::storage::format_merge_summary(summary);
  });

  CLI::App* slurm = egocap::cli::subcommand(root, "slurm", "Dataset builds on a Slurm cluster");
  slurm->require_subcommand(1);
  static egocap::storage::SlurmPlanOptions o;
  static std::string stages = "track-rig,annotate,augment", db_path, out_dir, egocap_exe;
  static std::vector<std::string> stage_args;
  CLI::App* plan = slurm->add_subcommand(
      "plan", "Write sbatch scripts (job arrays of shards, merges, afterok dependencies) and submit.sh; submits nothing");
  plan->add_option("--db", db_path, "the store the first stage reads (after ingest, calibration, register-mocap)")
      ->required();
  plan->add_option("--stages", stages, "comma-separated, in order")->capture_default_str();
  plan->add_option("--shards", o.shards, "shards per stage (array tasks)")->required();
  plan->add_option("--out", out_dir, "the plan's folder: scripts, shard stores, logs, merged stores")->required();
  plan->add_option("--chunk-frames", o.chunk_frames, "every stage's --chunk-frames")->capture_default_str();
  plan->add_option("--args", stage_args,
                   "STAGE=OPTIONS: a stage's own options as shell words, e.g. 'augment=--out /data/samples --seed 7'");
  plan->add_option("--partition", o.partition, "sbatch --partition");
  plan->add_option("--time", o.time_limit, "sbatch --time of every job");
  plan->add_option("--mem", o.mem, "sbatch --mem of every job");
  plan->add_option("--cpus-per-task", o.cpus_per_task, "sbatch --cpus-per-task")->capture_default_str();
  plan->add_option("--egocap", egocap_exe, "the egocap executable the nodes run (default: this one)");
  plan->callback([] {
    o.db = db_path;
    o.out = out_dir;
    o.stages.clear();
    for (size_t a = 0; a <= stages.size();) {
      const size_t b = std::min(stages.find(',', a), stages.size());
      if (b > a) o.stages.push_back(stages.substr(a, b - a));
      a = b + 1;
    }
    for (const auto& sa : stage_args) {
      const size_t eq = sa.find('=');
      if (eq == std::string::npos || eq == 0)
        throw egocap::InputError("--args: expected STAGE=OPTIONS, got '" + sa + "'");
      o.stage_args[sa.substr(0, eq)] = sa.substr(eq + 1);
    }
    o.egocap = egocap_exe.empty() ? std::filesystem::read_symlink("/proc/self/exe") : std::filesystem::path(egocap_exe);
    const auto p = egocap::storage::write_slurm_plan(o);
    std::cout << "wrote " << p.scripts.size() << " sbatch scripts and " << p.submit.string() << "\n"
              << "submit with: " << p.submit.string() << "  (again after a failure: it submits what is missing)\n"
              << "the build's store: " << p.final_db.string() << "\n";
  });
}

void register_export(CLI::App& root) {
  static std::string db_path, out_dir, images = "link", session, encode;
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
  c->add_option("--encode", encode,
                "file type of the images the export writes itself (video frames, mirrored views): png or jpg "
                "(quality 95); default: png for video frames, a mirrored still's own")
      ->check(CLI::IsMember({"png", "jpg"}));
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
    o.encoded_format = encode;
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
EGOCAP_REGISTER_COMMANDS(85, register_shards);
EGOCAP_REGISTER_COMMANDS(90, register_export);
