#pragma once
// egocap qc report: a label store's quality check as one self-contained HTML
// page a studio lead reads in a minute (issue 19), and the same figures as
// JSON for machines.
//
// What it reads (nothing is recomputed: it reports what the stages stored):
//   - each capture sequence's rig poses (track-rig: status, views, RMS);
//   - the verdicts of `egocap validate` (qc_results): flagged frames and their
//     reasons, the mocap clock estimate, the tracker-agreement distances;
//   - the fisheye labels (annotate) and, where `egocap track-body` ran, the
//     tracker's joints (projected into each fisheye view through the stored
//     rig pose, rig_from_camera and lens);
//   - the fisheye images of the frames it shows (the worst first).
// With a truth session (`--truth SESSION_DIR`, a synth session: the
// comparison the report adds, never an input to a stage), it also reads
// SESSION_DIR/truth/<sequence>/labels2d_<camera>.json and gives the paper's
// Table 1 metrics of the stored labels against it: PCK at 20 px per joint
// group and AUC over 0–20 px (validate/keypoint_metrics.h), per camera and
// pooled, with the PCK curve.
//
// The page: no network resource (styles and the overlay toggle inline, plots
// inline SVG, thumbnails PNG as data: URLs). Per sequence: a verdict (pass,
// review: some frames flagged, not validated: validate has not run), the
// per-check counts, timelines (rig-pose RMS and status, tracker agreement per
// camera, the tracker's colour energy at the annotation's pose and at its own,
// the flags per check), the worst frames with both fisheye views and
// the labels (visible / occluded), the tracker's joints and the skeleton drawn
// on them, and per-label tables (distance to the tracker; with truth, error
// and PCK).
//
// Worst frames: ordered by the number of checks that flag labels as
// misplaced (every check but label_visibility, whose flag doubts one label's
// visible / occluded class near a silhouette's edge), then by the number of
// all flags, by their largest tracker-agreement distance, then by the rig
// pose's RMS — what the store says, so the order is the same with or
// without truth.

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "storage/store.h"
#include "validate/keypoint_metrics.h"

namespace egocap::viewer {

struct QcReportOptions {
  std::filesystem::path out_dir;                        ///< report.html (and report.json with write_json) go here
  std::optional<std::string> session, sequence;         ///< only these (default: every capture sequence)
  std::optional<std::filesystem::path> truth_session;   ///< a synth session folder: PCK/AUC against its truth
  int worst_frames = 6;                                 ///< frames shown with their images, per sequence (0: none)
  int thumbnail_width_px = 320;                         ///< each fisheye view's width in the page
  double pck_threshold_px = 20;
  double auc_max_px = 20;
  bool write_json = false;                              ///< also report.json (QcReport::to_json)
  bool quiet = false;
  void validate() const;                                ///< InputError naming the option out of range
};

/// Per label and fisheye camera: how far the labels are from the tracker's
/// joints and (with truth) from the truth, over the frames where both exist.
struct LabelAgreement {
  std::string camera;
  Label label = Label::kHead;
  int tracker_frames = 0;
  double tracker_mean_px = NAN;                         ///< label ↔ tracker joint, image pixels
  int truth_frames = 0;
  double truth_mean_px = NAN;                           ///< label ↔ truth (labelled in both)
  double truth_pck_percent = NAN;                       ///< within the PCK threshold, of the truth's in-image points
};

struct SequenceQc {
  std::string name;                                     ///< "session/sequence"
  int frames = 0, rig_ok = 0, rig_single_view = 0, rig_interpolated = 0, rig_missing = 0;
  bool validated = false;                               ///< validate's rows are in the store
  int frames_scored = 0;
  std::vector<int64_t> flagged_frames;                  ///< frames some check flags, in order
  std::vector<std::pair<std::string, int>> flags_per_check;  ///< every check validate stored, flagged-frame count
  std::optional<double> clock_offset_s;                 ///< validate's mocap clock estimate (δ), when it made one
  std::string clock_message;
  bool tracked = false;                                 ///< track-body's joints are in the store
  /// track-body's colour energy (tracker/energy.h E_color) at the annotation's
  /// pose and at the tracker's, mean over the frames with both.
  int energy_frames = 0;
  double colour_energy_annotation_mean = 0, colour_energy_tracker_mean = 0;
  std::vector<int64_t> worst_frames;                    ///< shown, worst first
  std::vector<LabelAgreement> labels;                   ///< per camera, per label
  /// Against the truth (with --truth): per fisheye camera, and pooled ("all").
  std::vector<std::pair<std::string, validate::PckTable>> pck;
  int frames_flagged() const { return static_cast<int>(flagged_frames.size()); }
  std::string verdict() const;                          ///< "pass", "review" or "not validated"
};

struct QcReport {
  std::filesystem::path html_path, json_path;
  std::vector<SequenceQc> sequences;
  int sequences_skipped = 0;                            ///< no labels (annotate not run)
  nlohmann::json to_json() const;
  std::string brief() const;
};

/// Reads the store (and the truth, when given), writes out_dir/report.html
/// atomically (and report.json), and returns what it reported. InputError when
/// a named session or sequence does not exist, when the truth session has no
/// truth labels for a reported sequence's camera, or when no sequence has labels.
QcReport write_qc_report(const storage::Store& store, const QcReportOptions& options);

}  // namespace egocap::viewer
