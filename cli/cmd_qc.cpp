// egocap qc report --db FILE --out DIR [--truth SESSION_DIR]   the QC report (viewer/qc_report.h)
// egocap qc inject --db FILE --out FILE --fault SPEC...          known faults in a copy (validate/fault_injection.h)
// egocap qc roc --db FILE [--db FILE...]                          validate's checks against injected faults (validate/roc.h)
// egocap qc session SESSION_DIR                                   the studio floor's pre-flight (capture/session_preflight.h)

#include <algorithm>
#include <iostream>

#include <fmt/format.h>

#include "capture/session_preflight.h"
#include "cli/registry.h"
#include "cli/static_board.h"
#include "core/error.h"
#include "core/json_io.h"
#include "storage/store.h"
#include "validate/fault_injection.h"
#include "validate/roc.h"
#include "validate/validate.h"
#include "viewer/qc_report.h"

namespace {

/// The `qc` group every qc command registers under.
CLI::App* qc_group(CLI::App& root) {
  return egocap::cli::subcommand(root, "qc", "Quality-check reports of a label store, and faults to test them with");
}

void register_qc(CLI::App& root) {
  CLI::App* qc = qc_group(root);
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

void register_qc_inject(CLI::App& root) {
  CLI::App* qc = qc_group(root);
  static std::string db_path, out_path, faults_json, session, sequence;
  static std::vector<std::string> faults;
  static egocap::validate::InjectOptions opt;
  CLI::App* c = qc->add_subcommand(
      "inject",
      "Copy a label store with known faults put in at known frames (for testing validate on your own sessions): "
      "rig poses, mocap labels and their fisheye labels changed as the stage before would have written them");
  c->add_option("--db", db_path, "the label store (after annotate); it is not changed")->required();
  c->add_option("--out", out_path, "the faulty copy (replaced if present)")->required();
  c->add_option("--fault", faults,
                "KIND[=SIZE][xCOUNT]: clock_offset=FRAMES, rig_translation=MM, rig_rotation=DEG, label_moved=CM, "
                "label_zeroed, label_frozen, left_right_swap, label_hidden, label_shown; e.g. --fault "
                "rig_translation=8x20 (repeatable)")
      ->required();
  c->add_option("--seed", opt.seed, "draws the fault frames, directions and labels")->capture_default_str();
  c->add_option("--faults-json", faults_json, "where to write what was injected (default: OUT.faults.json)");
  c->add_option("--session", session, "only this session");
  c->add_option("--sequence", sequence, "only this sequence");
  c->callback([] {
    opt.faults.clear();
    for (const auto& f : faults) opt.faults.push_back(egocap::validate::FaultSpec::parse(f, "--fault"));
    if (!session.empty()) opt.session = session;
    if (!sequence.empty()) opt.sequence = sequence;
    const auto summary = egocap::validate::inject_store(db_path, out_path, opt);
    const std::string json_path = faults_json.empty() ? out_path + ".faults.json" : faults_json;
    egocap::write_json_file(json_path, summary.to_json(db_path));
    std::cout << "qc inject: " << summary.brief() << "; " << out_path << ", faults in " << json_path << "\n";
  });
}

void register_qc_roc(CLI::App& root) {
  CLI::App* qc = qc_group(root);
  static std::vector<std::string> dbs, faults;
  static std::string json_path;
  static int count = 0;
  static egocap::validate::RocOptions opt;
  CLI::App* c = qc->add_subcommand(
      "roc",
      "How well validate's named checks separate injected faults from clean frames on your annotated sequences: "
      "detection and false alarms per fault kind and size, over a sweep of each check's thresholds (nothing is written "
      "to the stores)");
  c->add_option("--db", dbs, "annotated label stores (repeatable); every capture sequence with labels is used")
      ->required();
  c->add_option("--fault", faults, "the cases, KIND[=SIZE][xCOUNT] as qc inject's (default: issue 19's 20 cases)");
  c->add_option("--count", count, "faults per case (overrides xCOUNT; clock offsets are one per sequence)");
  c->add_option("--seed", opt.seed, "draws the fault frames")->capture_default_str();
  c->add_option("--json", json_path, "also write every point as JSON here");
  static bool no_static_images = false;
  c->add_flag("--no-static-images", no_static_images,
              "do not read the static cameras' board corners (once per frame), so rig_glitch does not test each pose "
              "against the images (validate --no-static-images)");
  c->callback([] {
    opt.quiet = egocap::cli::quiet();
    opt.cases.clear();
    for (const auto& f : faults) opt.cases.push_back(egocap::validate::FaultSpec::parse(f, "--fault"));
    if (opt.cases.empty()) opt.cases = egocap::validate::default_roc_cases();
    if (count < 0) throw egocap::InputError("--count must be >= 1");
    if (count > 0)
      for (auto& s : opt.cases) s.count = count;
    std::vector<egocap::validate::SequenceEvidence> sequences;
    for (const auto& db : dbs) {
      egocap::storage::OpenOptions o;
      o.create_if_missing = false;
      o.read_only = true;
      const auto store = egocap::storage::Store::open(db, o);
      for (const auto& sel : egocap::validate::select_capture_sequences(store, std::nullopt, std::nullopt, db)) {
        auto e = egocap::validate::read_sequence_evidence(store, sel.id, db + ":" + sel.name());
        if (std::none_of(e.frames.begin(), e.frames.end(), [](const auto& f) { return f.labels_in_world.has_value(); }))
          continue;
        if (!no_static_images)
          egocap::validate::add_static_board_views(store, sel.id, e, egocap::cli::static_board_source(), opt.quiet);
        sequences.push_back(std::move(e));
      }
    }
    if (sequences.empty()) throw egocap::InputError("qc roc: no capture sequence with labels in the stores (run annotate)");
    const auto result = egocap::validate::measure_roc(sequences, opt);
    if (!json_path.empty()) egocap::write_json_file(json_path, result.to_json());
    std::cout << result.table();
  });
}

/// A pre-flight that found problems: exit 3, as validate --fail-on-fault.
class PreflightFailed : public egocap::Error {
 public:
  using Error::Error;
  int exit_code() const override { return 3; }
};

void register_qc_session(CLI::App& root) {
  CLI::App* qc = qc_group(root);
  static std::string session, json_path;
  static egocap::capture::PreflightOptions opt;
  CLI::App* c = qc->add_subcommand(
      "session",
      "Pre-flight a recording session before ingest: every frame present, every calibration file readable and of its "
      "frames' size, the rig's board seen by >= 2 static cameras in what fraction of frames, each lens's calibration "
      "coverage of its field of view; exit 3 when a problem is found");
  c->add_option("session", session, "the session folder (or its session.json)")->required();
  c->add_option("--json", json_path, "also write the figures and problems as JSON here");
  c->add_option("--board-stride", opt.board_stride, "check the board in every N-th capture frame")->capture_default_str();
  c->add_option("--lens-frames", opt.max_lens_frames, "fisheye calibration frames checked per lens")->capture_default_str();
  c->add_option("--min-two-view", opt.min_two_view_fraction,
                "the fraction of sampled frames whose board >= 2 static cameras must see")
      ->capture_default_str();
  c->add_option("--min-lens-coverage", opt.min_lens_coverage, "the fraction of a lens's field of view the calibration "
                "board must reach (6 rings x 12 sectors)")
      ->capture_default_str();
  c->callback([] {
    opt.quiet = egocap::cli::quiet();
    const auto report = egocap::capture::preflight_session(session, opt);
    if (!json_path.empty()) egocap::write_json_file(json_path, report.to_json());
    std::cout << report.text();
    if (!report.ok())
      throw PreflightFailed(fmt::format("qc session: {} problem(s) in {}", report.problems.size(), session));
  });
}

}  // namespace

EGOCAP_REGISTER_COMMANDS(67, register_qc);
EGOCAP_REGISTER_COMMANDS(70, register_qc_session);
EGOCAP_REGISTER_COMMANDS(69, register_qc_roc);
EGOCAP_REGISTER_COMMANDS(68, register_qc_inject);
