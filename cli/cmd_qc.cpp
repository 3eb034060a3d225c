// egocap qc report --db FILE --out DIR [--truth SESSION_DIR]   the QC report (viewer/qc_report.h)

#include <iostream>

#include "cli/registry.h"
#include "storage/store.h"
#include "viewer/qc_report.h"

namespace {

void register_qc(CLI::App& root) {
  CLI::App* qc = egocap::cli::subcommand(root, "qc", "Quality-check reports of a label store");
  qc->require_subcommand(1);
  static std::string db_path, out_dir, truth, session, sequence;
  static egocap::viewer::QcReportOptions opt;
  CLI::App* r = qc->add_subcommand(
      "report",
      "A self-contained HTML report (report.html) of the store's rig poses, validate's verdicts, the tracker's "
      "agreement and the worst frames with their labels drawn; with --truth, PCK/AUC against a synth session's truth");
  r->add_option("--db", db_path, "the label store (after annotate; validate and track-body add to the report)")->required();
  r->add_option("--out", out_dir, "folder for report.html (and report.json with --json)")->required();
  r->add_option("--truth", truth, "a synth session folder: compare the labels with its truth/ (PCK, AUC)")
      ->check(CLI::ExistingDirectory);
  r->add_option("--session", session, "only this session");
  r->add_option("--sequence", sequence, "only this sequence");
  r->add_flag("--json", opt.write_json, "also write report.json (the same figures, for machines)");
  r->add_option("--worst", opt.worst_frames, "frames shown with their fisheye images, per sequence")->capture_default_str();
  r->add_option("--thumbnail-width", opt.thumbnail_width_px, "width of each fisheye view in the page, pixels")
      ->capture_default_str();
  r->add_option("--pck-threshold", opt.pck_threshold_px, "PCK threshold, pixels")->capture_default_str();
  r->callback([] {
    opt.out_dir = out_dir;
    if (!truth.empty()) opt.truth_session = truth;
    if (!session.empty()) opt.session = session;
    if (!sequence.empty()) opt.sequence = sequence;
    opt.quiet = egocap::cli::quiet();
    egocap::storage::OpenOptions o;
    o.create_if_missing = false;
    o.read_only = true;
    const auto store = egocap::storage::Store::open(db_path, o);
    const auto report = egocap::viewer::write_qc_report(store, opt);
    std::cout << "qc report: " << report.brief() << "\n";
  });
}

}  // namespace

EGOCAP_REGISTER_COMMANDS(67, register_qc);
