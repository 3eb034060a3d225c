// egocap augment --db FILE --out DIR --per-frame K [--backgrounds DIR] [--seed S] [--format png|jpg]
// egocap augment --rerender SAMPLE_ID --db FILE --out FILE
// Parsing and wiring only; the work is augment::run_batch / augment::rerender_sample.

#include <iostream>
#include <optional>
#include <string>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "augment/batch.h"
#include "cli/checks.h"
#include "cli/registry.h"
#include "cli/shard_options.h"
#include "core/error.h"

namespace {

void register_augment(CLI::App& root) {
  CLI::App* cmd = root.add_subcommand(
      "augment",
      "Render augmented training samples (chroma key, random floors, intrinsic recolouring, gamma, scale, "
      "mirror; 640x512) from the labelled fisheye images in the store; or re-render one stored sample");
  struct Args {
    std::string db, out, backgrounds, format = "png", camera, sequence, session;
    int per_frame = 4, threads = 0;
    uint64_t seed = 1;
    int64_t rerender = -1, max_images = -1;
    bool truth_masks = false;
  };
  static Args a;  // CLI11 binds options to storage that outlives parse()
  cmd->add_option("--db", a.db, "the label store (SQLite)")->required();
  cmd->add_option("--out", a.out, "output folder (batch) or image file (--rerender)")->required();
  cmd->add_option("--per-frame", a.per_frame, "samples per labelled image")->check(egocap::cli::integer_in(1, 10000));
  cmd->add_option("--backgrounds", a.backgrounds, "folder of floor images (default: the procedural set)");
  cmd->add_option("--seed", a.seed, "job seed; every random choice comes from (seed, sample)");
  cmd->add_option("--format", a.format, "png (Sub filter, libdeflate level 1) or jpg (quality 95)")->check(CLI::IsMember({"png", "jpg"}));
  cmd->add_option("--threads", a.threads, "worker threads (0 = all cores)")->check(egocap::cli::integer_in(0, 1024));
  cmd->add_option("--camera", a.camera, "only labels for this camera");
  cmd->add_option("--sequence", a.sequence, "only this sequence");
  cmd->add_option("--session", a.session, "only this session");
  cmd->add_option("--max-images", a.max_images, "stop after this many images (the job stays resumable)");
  cmd->add_flag("--truth-masks", a.truth_masks,
                "recolour by a synth session's garment masks (truth/) instead of the garments keyed from the image: "
                "for comparisons with the truth only");
  cmd->add_option("--rerender", a.rerender, "re-render the sample with this id into --out (bit for bit)");
  static egocap::cli::ShardArgs shard;
  egocap::cli::add_shard_options(cmd, shard, "shards are cut in chunks of this many frames");
  cmd->callback([] {
    if (a.rerender >= 0) {
      egocap::augment::rerender_sample(a.db, egocap::storage::SampleId{a.rerender}, a.out);
      spdlog::info("augment: sample {} re-rendered into {}", a.rerender, a.out);
      return;
    }
    egocap::augment::tune_allocator_for_batch();
    egocap::augment::BatchOptions o;
    o.db = a.db;
    o.out_dir = a.out;
    o.per_frame = a.per_frame;
    if (!a.backgrounds.empty()) o.backgrounds = a.backgrounds;
    o.seed = a.seed;
    o.format = a.format;
    o.threads = a.threads;
    o.max_images = a.max_images;
    o.use_truth_masks = a.truth_masks;
    if (!a.camera.empty()) o.query.camera = a.camera;
    if (!a.sequence.empty()) o.query.sequence = a.sequence;
    if (!a.session.empty()) o.query.session = a.session;
    o.quiet = egocap::cli::quiet();
    egocap::cli::run_maybe_sharded(
        "augment", a.db, shard, [&](const std::filesystem::path& db, const egocap::storage::ShardSlice* slice) {
          o.db = db;
          o.shard = slice;
          const auto s = egocap::augment::run_batch(o);
          if (s.images_total == 0 && !slice)
            spdlog::warn("augment: the store has no labelled fisheye images (run `egocap annotate` first)");
          spdlog::info("augment: {}{}", s.brief(), s.finished ? "" : " (not finished: run again to resume)");
          if (!s.finished && slice)
            throw egocap::JobError(fmt::format("augment: shard {} stopped before its end (--max-images?); run it "
                                               "again to resume", slice->spec.text()));
        });
  });
}

}  // namespace

EGOCAP_REGISTER_COMMANDS(60, register_augment);
