// egocap export yolo-pose --db FILE --out DIR     Ultralytics YOLO-pose folders (exports/yolo_pose.h)
// egocap export hdf5 --db FILE --out DIR          one HDF5 file per sequence (exports/hdf5_export.h)
// egocap export shards --db FILE --out DIR --shards SIZE   WebDataset tar shards (exports/shards.h)
// Parsing and wiring only; the body masks come from augment's green-screen keyer.

#include <iostream>

#include "augment/matte.h"
#include "cli/registry.h"
#include "core/log.h"
#include "exports/hdf5_export.h"
#include "exports/shards.h"
#include "exports/yolo_pose.h"
#include "storage/store.h"

namespace {

egocap::storage::ImageMatte keyer(const std::string& who) {
  return [who](const cv::Mat& bgr8) {
    egocap::augment::Matte matte;
    egocap::augment::compute_matte(bgr8, egocap::augment::KeyOptions{}, matte, who);
    return matte.alpha.clone();
  };
}

egocap::storage::Store open_read_only(const std::string& db_path) {
  egocap::storage::OpenOptions so;
  so.read_only = true;  // these exports read the store only
  return egocap::storage::Store::open(db_path, so);
}

void register_exports(CLI::App& root) {
  CLI::App* ex = egocap::cli::subcommand(root, "export", "Write datasets in other tools' formats");
  static std::string db_path, out_dir, session, sequence, shard_size = "1G";
  static bool no_mirrored = false, masks = false;
  static double margin = 0.1;
  static int chunk = 4096;

  CLI::App* y = ex->add_subcommand(
      "yolo-pose", "Ultralytics YOLO-pose: images/{train,val} (linked), labels/{train,val}, data.yaml (kpt_shape [18, 3])");
  y->add_option("--db", db_path, "the label store")->required();
  y->add_option("--out", out_dir, "output folder")->required();
  y->add_option("--session", session, "only this session");
  y->add_flag("--no-mirrored", no_mirrored, "leave out the mirrored records");
  y->add_flag("--masks", masks, "boxes from the body mask (the green-screen keyer's matte) where there is one");
  y->add_option("--box-margin", margin, "without a mask: margin around the keypoints, fraction of the larger side")
      ->capture_default_str();
  y->callback([] {
    egocap::exports::YoloPoseOptions o;
    o.out_dir = out_dir;
    if (!session.empty()) o.session = session;
    o.include_mirrored = !no_mirrored;
    if (masks) o.matte = keyer("export yolo-pose --masks");
    o.box_margin = margin;
    o.quiet = egocap::cli::quiet();
    const auto store = open_read_only(db_path);
    const auto summary = egocap::exports::export_yolo_pose(store, o);
    std::cout << summary.brief() << "\n" << summary.data_yaml.string() << "\n";
  });

  CLI::App* h = ex->add_subcommand("hdf5", "3D training files: one HDF5 file per sequence (2D, visibility, 3D joints, rig poses, cameras)");
  h->add_option("--db", db_path, "the label store")->required();
  h->add_option("--out", out_dir, "output folder")->required();
  h->add_option("--session", session, "only this session");
  h->add_option("--sequence", sequence, "only this sequence");
  h->add_flag("--no-mirrored", no_mirrored, "leave out the mirrored records");
  h->add_option("--chunk", chunk, "records per HDF5 chunk")->check(CLI::Range(1, 1 << 20))->capture_default_str();
  h->callback([] {
    egocap::exports::Hdf5ExportOptions o;
    o.out_dir = out_dir;
    if (!session.empty()) o.session = session;
    if (!sequence.empty()) o.sequence = sequence;
    o.include_mirrored = !no_mirrored;
    o.chunk_records = chunk;
    o.quiet = egocap::cli::quiet();
    const auto store = open_read_only(db_path);
    const auto summary = egocap::exports::export_hdf5(store, o);
    std::cout << summary.brief() << "\n";
    for (const auto& f : summary.files) std::cout << f.string() << "\n";
  });

  CLI::App* s = ex->add_subcommand("shards", "WebDataset-style tar shards (image + JSON per sample), split by subject");
  s->add_option("--db", db_path, "the label store")->required();
  s->add_option("--out", out_dir, "output folder")->required();
  s->add_option("--shards", shard_size, "shard size: 1G, 500M, 64K or bytes")->capture_default_str();
  s->add_option("--session", session, "only this session");
  s->add_flag("--no-mirrored", no_mirrored, "leave out the mirrored records");
  s->add_flag("--masks", masks, "add each sample's body mask (<key>.mask.png) from the green-screen keyer");
  s->callback([] {
    egocap::exports::ShardOptions o;
    o.out_dir = out_dir;
    o.shard_bytes = egocap::exports::parse_byte_size(shard_size, "--shards");
    if (!session.empty()) o.session = session;
    o.include_mirrored = !no_mirrored;
    if (masks) o.matte = keyer("export shards --masks");
    o.quiet = egocap::cli::quiet();
    const auto store = open_read_only(db_path);
    const auto summary = egocap::exports::export_shards(store, o);
    std::cout << summary.brief() << "\n";
    for (const auto& f : summary.files) std::cout << f.string() << "\n";
  });
}

}  // namespace

EGOCAP_REGISTER_COMMANDS(91, register_exports);
