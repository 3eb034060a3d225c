#include "viewer/qc_report.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <set>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "core/camera_io.h"
#include "core/error.h"
#include "core/frame_source.h"
#include "core/json_io.h"
#include "core/png_codec.h"
#include "core/progress.h"
#include "validate/validate.h"

namespace egocap::viewer {
namespace {

namespace fs = std::filesystem;

// The overlays' colours; tests/viewer/qc_report_browser_check.cjs counts them
// on the page's pixels, so they are picked far from a green screen's and the
// garments' (synth's palettes) colours.
constexpr const char* kVisibleColour = "#00e5ff";
constexpr const char* kOccludedColour = "#ff9100";
constexpr const char* kTrackerColour = "#ff00ff";
constexpr const char* kSkeletonColour = "#ffffff";
constexpr const char* kFlagColour = "#d32f2f";
constexpr std::array<const char*, 3> kCameraColours = {"#1565c0", "#ef6c00", "#2e7d32"};

std::string escape(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  for (const char c : s) switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  return out;
}

std::string base64(const std::vector<uint8_t>& bytes) {
  static constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  for (size_t i = 0; i < bytes.size(); i += 3) {
    const uint32_t n = (uint32_t{bytes[i]} << 16) | (i + 1 < bytes.size() ? uint32_t{bytes[i + 1]} << 8 : 0u) |
                       (i + 2 < bytes.size() ? uint32_t{bytes[i + 2]} : 0u);
    out += kAlphabet[(n >> 18) & 63];
    out += kAlphabet[(n >> 12) & 63];
    out += i + 1 < bytes.size() ? kAlphabet[(n >> 6) & 63] : '=';
    out += i + 2 < bytes.size() ? kAlphabet[n & 63] : '=';
  }
  return out;
}

nlohmann::json finite_or_null(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }
std::string fixed(double v, int digits = 1) { return std::isfinite(v) ? fmt::format("{:.{}f}", v, digits) : "–"; }

/// One label as a camera's image holds it.
struct Point {
  Vec2 uv_px = Vec2::Constant(NAN);
  Visibility visibility = Visibility::kNotLabelled;
  bool labelled() const { return visibility != Visibility::kNotLabelled && uv_px.allFinite(); }
};
using Points = std::array<Point, kNumLabels>;

struct QcValue {
  double value = NAN;
  bool flagged = false;
  std::string message;
};

struct Camera {
  storage::CameraId id;
  std::string name;
  CameraModel model;
  Rigid3 rig_from_camera;
  int width_px = 0, height_px = 0;
};

struct Frame {
  int64_t index = 0;
  storage::FrameId id;
  std::optional<storage::RigPoseRow> rig;
  std::vector<Points> labels;                      ///< per camera (original labels, not mirrored)
  std::vector<std::optional<Points>> tracker;      ///< per camera: the tracker's joints projected
  std::vector<std::optional<Points>> truth;        ///< per camera, with --truth
  std::vector<std::string> image_paths;            ///< per camera, relative to the session root; empty: none
  /// The tracker's colour energy at its pose and at the annotation's (track-body; NaN: not tracked).
  double colour_energy_tracker = NAN, colour_energy_annotation = NAN;
  std::map<std::string, QcValue> checks;           ///< frame checks by name
  std::map<std::pair<std::string, int>, QcValue> view_checks;  ///< (check, camera index)
  /// The flags of every check, or (`placement_only`) of the checks that say
  /// labels are misplaced: every check but label_visibility, which says a
  /// label's class (visible / occluded) is in doubt.
  int flags(bool placement_only = false) const {
    const auto counts = [&](const std::string& check) { return !placement_only || check != "label_visibility"; };
    int n = 0;
    for (const auto& [k, v] : checks) n += v.flagged && counts(k) ? 1 : 0;
    for (const auto& [k, v] : view_checks) n += v.flagged && counts(k.first) ? 1 : 0;
    return n;
  }
  double worst_tracker_px() const {
    double w = -1;
    for (const auto& [k, v] : view_checks)
      if (k.first == "tracker_agreement" && std::isfinite(v.value)) w = std::max(w, v.value);
    return w;
  }
};

struct SequenceData {
  SequenceQc qc;
  fs::path session_root;
  std::vector<Camera> cameras;
  std::vector<Frame> frames;
  std::vector<std::string> check_names;  ///< every check validate stored, sorted
};

/// The truth's 2D labels of one camera (schemas/truth-labels2d.schema.json), by frame.
std::map<int64_t, Points> read_truth_labels(const fs::path& file, const std::string& camera) {
  if (!fs::exists(file))
    throw_input_error(file.string(), "no truth labels for camera '{}' (is --truth a synth session folder?)", camera);
  const nlohmann::json j = read_json_file(file);
  if (j.value("format", "") != "egocap-truth-labels2d")
    throw_input_error(file.string(), "format must be \"egocap-truth-labels2d\", got {}", j.value("format", "nothing"));
  std::map<int64_t, Points> out;
  for (const auto& f : j.at("frames")) {
    const auto& kp = f.at("keypoints");
    if (!kp.is_array() || kp.size() != kNumLabels)
      throw_input_error(file.string(), "frame {}: keypoints must hold {} [u, v, visibility] triples",
                        f.at("frame").get<int64_t>(), kNumLabels);
    Points p;
    for (int l = 0; l < kNumLabels; ++l) {
      const int vis = kp[l].at(2).get<int>();
      if (vis < 0 || vis > 2)
        throw_input_error(file.string(), "frame {}: visibility of {} must be 0, 1 or 2, got {}",
                          f.at("frame").get<int64_t>(), label_name(static_cast<Label>(l)), vis);
      p[l].visibility = static_cast<Visibility>(vis);
      p[l].uv_px = {kp[l].at(0).get<double>(), kp[l].at(1).get<double>()};
    }
    out.emplace(f.at("frame").get<int64_t>(), p);
  }
  return out;
}

SequenceData read_sequence(const storage::Store& store, storage::SequenceId id, const std::string& session_name,
                           const QcReportOptions& o) {
  SequenceData d;
  const storage::SequenceRow seq = store.get_sequence(id);
  d.qc.name = session_name + "/" + seq.name;
  d.session_root = store.get_session(seq.session).root_path;
  for (const auto& c : store.cameras(seq.session)) {
    if (c.row.kind != storage::CameraKind::kFisheye) continue;
    Camera cam{c.id, c.row.name, camera_model_from_json(c.row.model, "camera " + c.row.name),
               c.row.rig_from_camera.value_or(Rigid3{}), 0, 0};
    cam.width_px = image_width(cam.model), cam.height_px = image_height(cam.model);
    d.cameras.push_back(std::move(cam));
  }
  std::sort(d.cameras.begin(), d.cameras.end(), [](const Camera& a, const Camera& b) { return a.name < b.name; });
  const size_t nc = d.cameras.size();

  std::map<int64_t, storage::RigPoseRow> rig;
  std::map<int64_t, size_t> frame_of_id;
  for (const auto& f : store.frames(id)) {
    Frame fr;
    fr.index = f.row.index;
    fr.id = f.id;
    fr.labels.resize(nc);
    fr.tracker.resize(nc);
    fr.truth.resize(nc);
    fr.image_paths.resize(nc);
    fr.rig = store.rig_pose(f.id);
    for (size_t k = 0; k < nc; ++k)
      for (const auto& l : store.labels_2d(f.id, d.cameras[k].id))
        if (!l.mirrored_from) fr.labels[k][static_cast<int>(l.label)] = {l.uv_px, l.visibility};
    for (const auto& im : store.frame_images(f.id))
      for (size_t k = 0; k < nc; ++k)
        if (im.camera.value == d.cameras[k].id.value && im.status == storage::ImageStatus::kOk)
          fr.image_paths[k] = im.image_path;
    frame_of_id.emplace(f.id.value, d.frames.size());
    d.frames.push_back(std::move(fr));
  }
  d.qc.frames = static_cast<int>(d.frames.size());
  for (const auto& f : d.frames) {
    const auto s = f.rig ? f.rig->status : storage::RigPoseStatus::kMissing;
    d.qc.rig_ok += s == storage::RigPoseStatus::kOk;
    d.qc.rig_single_view += s == storage::RigPoseStatus::kSingleView;
    d.qc.rig_interpolated += s == storage::RigPoseStatus::kInterpolated;
    d.qc.rig_missing += s == storage::RigPoseStatus::kMissing;
  }

  // The tracker's joints, projected as validate's tracker_agreement projects them.
  const validate::SequenceEvidence evidence = validate::read_sequence_evidence(store, id, d.qc.name);
  std::map<int64_t, const validate::FrameEvidence*> evidence_of;
  for (const auto& e : evidence.frames) evidence_of.emplace(e.index, &e);
  for (auto& f : d.frames) {
    const auto it = evidence_of.find(f.index);
    if (it == evidence_of.end() || !it->second->tracker_in_world || !f.rig || !f.rig->world_from_rig) continue;
    d.qc.tracked = true;
    for (size_t k = 0; k < nc; ++k) {
      const Rigid3 cam_from_world = (*f.rig->world_from_rig * d.cameras[k].rig_from_camera).inverse();
      Points p;
      for (int l = 0; l < kNumLabels; ++l)
        if (const auto uv = project(d.cameras[k].model, cam_from_world * (*it->second->tracker_in_world)[l])) {
          p[l].uv_px = *uv;
          p[l].visibility = Visibility::kVisible;
        }
      f.tracker[k] = p;
    }
  }

  // The tracker's colour energies.
  for (const char* source : {"tracker", "annotation"})
    for (const auto& p : store.body_poses(id, source)) {
      const auto it = frame_of_id.find(p.frame.value);
      if (it == frame_of_id.end()) continue;
      (std::string(source) == "tracker" ? d.frames[it->second].colour_energy_tracker
                                        : d.frames[it->second].colour_energy_annotation) = p.energy_colour;
    }
  for (const auto& f : d.frames)
    if (std::isfinite(f.colour_energy_tracker) && std::isfinite(f.colour_energy_annotation)) {
      ++d.qc.energy_frames;
      d.qc.colour_energy_tracker_mean += f.colour_energy_tracker;
      d.qc.colour_energy_annotation_mean += f.colour_energy_annotation;
    }
  if (d.qc.energy_frames > 0) {
    d.qc.colour_energy_tracker_mean /= d.qc.energy_frames;
    d.qc.colour_energy_annotation_mean /= d.qc.energy_frames;
  }

  // validate's verdicts.
  std::set<std::string> names;
  std::map<std::string, std::set<int64_t>> flagged_frames;
  for (const auto& r : store.qc_results(id)) {
    const auto it = frame_of_id.find(r.frame.value);
    if (it == frame_of_id.end()) continue;
    Frame& f = d.frames[it->second];
    names.insert(r.check_name);
    QcValue v{r.value, r.flagged, r.message};
    if (r.camera) {
      for (size_t k = 0; k < nc; ++k)
        if (d.cameras[k].id.value == r.camera->value) f.view_checks[{r.check_name, static_cast<int>(k)}] = v;
    } else {
      f.checks[r.check_name] = v;
    }
    if (r.flagged) flagged_frames[r.check_name].insert(f.index);
    if (r.check_name == "mocap_offset") {
      d.qc.clock_offset_s = r.value;
      d.qc.clock_message = r.message;
    }
  }
  d.check_names.assign(names.begin(), names.end());
  d.qc.validated = !names.empty();
  for (const auto& n : d.check_names) d.qc.flags_per_check.emplace_back(n, static_cast<int>(flagged_frames[n].size()));
  for (const auto& f : d.frames) {
    if (f.checks.empty() && f.view_checks.empty()) continue;
    ++d.qc.frames_scored;
    if (f.flags() > 0) d.qc.flagged_frames.push_back(f.index);
  }

  // The truth, when asked for.
  if (o.truth_session) {
    for (size_t k = 0; k < nc; ++k) {
      const auto truth = read_truth_labels(
          *o.truth_session / "truth" / seq.name / ("labels2d_" + d.cameras[k].name + ".json"), d.cameras[k].name);
      for (auto& f : d.frames)
        if (const auto it = truth.find(f.index); it != truth.end()) f.truth[k] = it->second;
    }
  }
  return d;
}

/// Per-label tables and PCK against the truth.
void measure(SequenceData& d, const QcReportOptions& o) {
  const size_t nc = d.cameras.size();
  validate::PckAccumulator pooled(o.pck_threshold_px, o.auc_max_px);
  std::vector<validate::PckAccumulator> per_camera(nc, validate::PckAccumulator(o.pck_threshold_px, o.auc_max_px));
  bool any_truth = false;
  for (size_t k = 0; k < nc; ++k)
    for (int l = 0; l < kNumLabels; ++l) {
      LabelAgreement a;
      a.camera = d.cameras[k].name;
      a.label = static_cast<Label>(l);
      double tracker_sum = 0, truth_sum = 0;
      int truth_in_image = 0, truth_correct = 0;
      for (const auto& f : d.frames) {
        const Point& p = f.labels[k][l];
        if (f.tracker[k] && p.labelled() && (*f.tracker[k])[l].labelled()) {
          tracker_sum += (p.uv_px - (*f.tracker[k])[l].uv_px).norm();
          ++a.tracker_frames;
        }
        if (!f.truth[k]) continue;
        const Point& t = (*f.truth[k])[l];
        if (t.visibility == Visibility::kNotLabelled) continue;  // outside the image: nothing to find
        any_truth = true;
        const std::optional<Vec2> predicted = p.labelled() ? std::optional<Vec2>(p.uv_px) : std::nullopt;
        per_camera[k].add(a.label, t.uv_px, predicted);
        pooled.add(a.label, t.uv_px, predicted);
        ++truth_in_image;
        if (predicted) {
          const double e = (*predicted - t.uv_px).norm();
          truth_sum += e;
          ++a.truth_frames;
          truth_correct += e <= o.pck_threshold_px;
        }
      }
      if (a.tracker_frames > 0) a.tracker_mean_px = tracker_sum / a.tracker_frames;
      if (a.truth_frames > 0) a.truth_mean_px = truth_sum / a.truth_frames;
      if (truth_in_image > 0) a.truth_pck_percent = 100.0 * truth_correct / truth_in_image;
      d.qc.labels.push_back(a);
    }
  if (any_truth) {
    for (size_t k = 0; k < nc; ++k) d.qc.pck.emplace_back(d.cameras[k].name, per_camera[k].table());
    d.qc.pck.emplace_back("all", pooled.table());
  }

  // The worst frames: what the store says (see the header).
  std::vector<const Frame*> order;
  for (const auto& f : d.frames) order.push_back(&f);
  std::stable_sort(order.begin(), order.end(), [](const Frame* a, const Frame* b) {
    if (a->flags(true) != b->flags(true)) return a->flags(true) > b->flags(true);
    if (a->flags() != b->flags()) return a->flags() > b->flags();
    if (a->worst_tracker_px() != b->worst_tracker_px()) return a->worst_tracker_px() > b->worst_tracker_px();
    const double ra = a->rig && std::isfinite(a->rig->rms_px) ? a->rig->rms_px : -1;
    const double rb = b->rig && std::isfinite(b->rig->rms_px) ? b->rig->rms_px : -1;
    return ra > rb;
  });
  for (int i = 0; i < std::min<int>(o.worst_frames, static_cast<int>(order.size())); ++i)
    d.qc.worst_frames.push_back(order[static_cast<size_t>(i)]->index);
}

// ---- the page -------------------------------------------------------------

/// A timeline plot's frame of axes: x over the sequence's frames.
struct Axes {
  double x0 = 170, width = 730, height = 90;
  int64_t first = 0, last = 1;
  double x(int64_t index) const {
    return x0 + width * static_cast<double>(index - first) / static_cast<double>(std::max<int64_t>(1, last - first));
  }
};

std::string polyline(const std::vector<std::pair<double, double>>& pts, const char* colour, double width = 1.5) {
  if (pts.empty()) return "";
  std::string s = fmt::format(R"(<polyline fill="none" stroke="{}" stroke-width="{}" points=")", colour, width);
  for (const auto& [x, y] : pts) s += fmt::format("{:.1f},{:.1f} ", x, y);
  return s + "\"/>";
}

/// A lane with a y axis from 0 to `top` (its label and top value at the left).
std::string lane_frame(const Axes& a, double y0, const std::string& title, double top, const std::string& unit,
                       const std::string& bottom = "0") {
  std::string s = fmt::format(R"(<rect x="{:.1f}" y="{:.1f}" width="{:.1f}" height="{:.1f}" fill="#fafafa" stroke="#ccc"/>)",
                              a.x0, y0, a.width, a.height);
  s += fmt::format(R"(<text x="4" y="{:.1f}" class="lane">{}</text>)", y0 + 12, escape(title));
  s += fmt::format(R"(<text x="{:.1f}" y="{:.1f}" class="tick" text-anchor="end">{} {}</text>)", a.x0 - 4, y0 + 24,
                   top < 10 ? fmt::format("{:.3g}", top) : fixed(top, 0), escape(unit));
  s += fmt::format(R"(<text x="{:.1f}" y="{:.1f}" class="tick" text-anchor="end">{}</text>)", a.x0 - 4, y0 + a.height,
                   escape(bottom));
  return s;
}

std::string timelines(const SequenceData& d) {
  if (d.frames.empty()) return "<p>No frames.</p>";
  Axes a;
  a.first = d.frames.front().index;
  a.last = d.frames.back().index;
  std::string body;
  double y = 8;
  // Rig pose RMS and status.
  {
    double top = 0.5;
    for (const auto& f : d.frames)
      if (f.rig && std::isfinite(f.rig->rms_px)) top = std::max(top, f.rig->rms_px);
    top *= 1.1;
    body += lane_frame(a, y, "rig pose RMS", top, "px");
    std::vector<std::pair<double, double>> pts;
    std::string marks;
    for (const auto& f : d.frames) {
      const auto s = f.rig ? f.rig->status : storage::RigPoseStatus::kMissing;
      if (f.rig && std::isfinite(f.rig->rms_px)) pts.emplace_back(a.x(f.index), y + a.height * (1 - f.rig->rms_px / top));
      if (s != storage::RigPoseStatus::kOk) {
        const char* colour = s == storage::RigPoseStatus::kMissing ? kFlagColour
                             : s == storage::RigPoseStatus::kSingleView ? "#f9a825" : "#9e9e9e";
        marks += fmt::format(R"(<rect x="{:.1f}" y="{:.1f}" width="3" height="8" fill="{}"><title>frame {}: {}</title></rect>)",
                             a.x(f.index) - 1.5, y + a.height - 8, colour, f.index, storage::to_string(s));
      }
    }
    body += polyline(pts, "#37474f") + marks;
    y += a.height + 10;
  }
  // Tracker agreement per camera.
  bool any_agreement = false;
  for (const auto& f : d.frames)
    for (const auto& [k, v] : f.view_checks) any_agreement |= k.first == "tracker_agreement";
  if (any_agreement) {
    double top = 1;
    for (const auto& f : d.frames)
      for (const auto& [k, v] : f.view_checks)
        if (k.first == "tracker_agreement" && std::isfinite(v.value)) top = std::max(top, v.value);
    top *= 1.1;
    body += lane_frame(a, y, "labels ↔ tracker", top, "px");
    std::string marks;
    for (size_t c = 0; c < d.cameras.size(); ++c) {
      std::vector<std::pair<double, double>> pts;
      for (const auto& f : d.frames) {
        const auto it = f.view_checks.find({"tracker_agreement", static_cast<int>(c)});
        if (it == f.view_checks.end() || !std::isfinite(it->second.value)) continue;
        const double py = y + a.height * (1 - it->second.value / top);
        pts.emplace_back(a.x(f.index), py);
        if (it->second.flagged)
          marks += fmt::format(R"(<circle cx="{:.1f}" cy="{:.1f}" r="3" fill="{}"><title>frame {} {}: {}</title></circle>)",
                               a.x(f.index), py, kFlagColour, f.index, escape(d.cameras[c].name), escape(it->second.message));
      }
      body += polyline(pts, kCameraColours[c % kCameraColours.size()]);
      body += fmt::format(R"(<text x="{:.1f}" y="{:.1f}" class="tick" fill="{}">{}</text>)", a.x0 + a.width - 150.0 + 0,
                          y + 12 + 12.0 * static_cast<double>(c), kCameraColours[c % kCameraColours.size()],
                          escape(d.cameras[c].name));
    }
    body += marks;
    y += a.height + 10;
  }
  // The colour energy at the annotation's pose and at the tracker's.
  bool any_energy = false;
  for (const auto& f : d.frames) any_energy |= std::isfinite(f.colour_energy_annotation);
  if (any_energy) {
    double lo = INFINITY, hi = -INFINITY;
    for (const auto& f : d.frames)
      for (const double e : {f.colour_energy_tracker, f.colour_energy_annotation})
        if (std::isfinite(e)) lo = std::min(lo, e), hi = std::max(hi, e);
    const double span = std::max(1e-9, hi - lo);
    body += lane_frame(a, y, "colour energy", hi, "", fmt::format("{:.3g}", lo));
    const std::pair<const char*, bool> series[2] = {{"#6a1b9a", true}, {"#00838f", false}};
    for (const auto& [colour, annotation] : series) {
      std::vector<std::pair<double, double>> pts;
      for (const auto& f : d.frames) {
        const double e = annotation ? f.colour_energy_annotation : f.colour_energy_tracker;
        if (std::isfinite(e)) pts.emplace_back(a.x(f.index), y + a.height * (1 - (e - lo) / span));
      }
      body += polyline(pts, colour);
    }
    body += fmt::format(R"(<text x="{:.1f}" y="{:.1f}" class="tick" fill="#6a1b9a">at the annotation's pose</text>)"
                        R"(<text x="{:.1f}" y="{:.1f}" class="tick" fill="#00838f">at the tracker's</text>)",
                        a.x0 + a.width - 150.0, y + 12, a.x0 + a.width - 150.0, y + 24);
    y += a.height + 10;
  }
  // The flags, one lane per check.
  if (!d.check_names.empty()) {
    const double lane_h = 14;
    for (const auto& name : d.check_names) {
      body += fmt::format(R"(<rect x="{:.1f}" y="{:.1f}" width="{:.1f}" height="{:.1f}" fill="#f1f8e9" stroke="#ddd"/>)", a.x0,
                          y, a.width, lane_h - 2);
      body += fmt::format(R"(<text x="{:.1f}" y="{:.1f}" class="tick" text-anchor="end">{}</text>)", a.x0 - 4, y + 10,
                          escape(name));
      for (const auto& f : d.frames) {
        std::string reason;
        if (const auto it = f.checks.find(name); it != f.checks.end() && it->second.flagged) reason = it->second.message;
        for (const auto& [k, v] : f.view_checks)
          if (k.first == name && v.flagged) reason += (reason.empty() ? "" : "; ") + d.cameras[static_cast<size_t>(k.second)].name + ": " + v.message;
        if (!reason.empty())
          body += fmt::format(R"(<rect class="flag" x="{:.1f}" y="{:.1f}" width="3" height="{:.1f}" fill="{}"><title>frame {}: {}</title></rect>)",
                              a.x(f.index) - 1.5, y, lane_h - 2, kFlagColour, f.index, escape(reason));
      }
      y += lane_h;
    }
    y += 4;
  }
  // Frame axis.
  for (int t = 0; t <= 5; ++t) {
    const int64_t index = a.first + (a.last - a.first) * t / 5;
    body += fmt::format(R"(<text x="{:.1f}" y="{:.1f}" class="tick" text-anchor="middle">{}</text>)", a.x(index), y + 10, index);
  }
  body += fmt::format(R"(<text x="{:.1f}" y="{:.1f}" class="tick" text-anchor="middle">frame</text>)", a.x0 + a.width / 2,
                      y + 24);
  return fmt::format(R"(<svg class="timeline" width="910" height="{:.0f}" viewBox="0 0 910 {:.0f}">{}</svg>)", y + 30, y + 30, body);
}

/// One fisheye view of a frame with its overlays, as an inline SVG.
std::string view_svg(const SequenceData& d, const Frame& f, size_t k, StoredFrameReader& reader, int thumb_width) {
  const Camera& cam = d.cameras[k];
  std::string picture;
  int w = cam.width_px, h = cam.height_px;
  if (f.image_paths[k].empty()) {
    picture = "<p class=\"missing\">no image</p>";
  } else {
    try {
      cv::Mat img = reader.read(d.session_root / f.image_paths[k]);
      if (img.channels() == 1) cv::cvtColor(img, img, cv::COLOR_GRAY2BGR);
      if (img.channels() == 4) cv::cvtColor(img, img, cv::COLOR_BGRA2BGR);
      if (img.depth() != CV_8U) img.convertTo(img, CV_8U, img.depth() == CV_16U ? 1.0 / 257 : 255.0);
      w = img.cols, h = img.rows;
      cv::Mat small;
      const int th = std::max(1, static_cast<int>(std::lround(static_cast<double>(h) * thumb_width / w)));
      cv::resize(img, small, cv::Size(thumb_width, th), 0, 0, cv::INTER_AREA);
      std::vector<uint8_t> png;
      encode_png_fast(small, png);
      picture = fmt::format(R"(<image href="data:image/png;base64,{}" x="0" y="0" width="{}" height="{}" preserveAspectRatio="none"/>)",
                            base64(png), w, h);
    } catch (const Error& e) {
      picture = fmt::format(R"(<text x="10" y="40" font-size="{}" fill="#b71c1c">{}</text>)", h / 20, escape(e.what()));
    }
  }
  if (w <= 0 || h <= 0) return picture;
  const double unit = static_cast<double>(w) / thumb_width;  // image pixels per screen pixel
  std::string skeleton, labels, tracker;
  const Points& p = f.labels[k];
  for (const auto& [a, b] : kLabelBones)
    if (p[a].labelled() && p[b].labelled())
      skeleton += fmt::format(R"(<line x1="{:.1f}" y1="{:.1f}" x2="{:.1f}" y2="{:.1f}"/>)", p[a].uv_px.x(), p[a].uv_px.y(),
                              p[b].uv_px.x(), p[b].uv_px.y());
  for (int l = 0; l < kNumLabels; ++l) {
    if (!p[l].labelled()) continue;
    labels += fmt::format(R"(<circle cx="{:.1f}" cy="{:.1f}" r="{:.1f}" fill="{}"><title>{} ({})</title></circle>)",
                          p[l].uv_px.x(), p[l].uv_px.y(), 3.5 * unit,
                          p[l].visibility == Visibility::kVisible ? kVisibleColour : kOccludedColour,
                          label_name(static_cast<Label>(l)), p[l].visibility == Visibility::kVisible ? "visible" : "occluded");
  }
  if (f.tracker[k])
    for (int l = 0; l < kNumLabels; ++l) {
      const Point& t = (*f.tracker[k])[l];
      if (!t.labelled() || t.uv_px.x() < 0 || t.uv_px.y() < 0 || t.uv_px.x() > w || t.uv_px.y() > h) continue;
      const double r = 4 * unit;
      tracker += fmt::format(R"(<path d="M{:.1f} {:.1f}l{:.1f} {:.1f}M{:.1f} {:.1f}l{:.1f} {:.1f}"><title>tracker: {}</title></path>)",
                             t.uv_px.x() - r, t.uv_px.y() - r, 2 * r, 2 * r, t.uv_px.x() - r, t.uv_px.y() + r, 2 * r, -2 * r,
                             label_name(static_cast<Label>(l)));
    }
  const int th = static_cast<int>(std::lround(static_cast<double>(h) * thumb_width / w));
  return fmt::format(
      R"(<figure class="view"><svg width="{tw}" height="{th}" viewBox="0 0 {w} {h}" data-camera="{cam}">{pic})"
      R"(<g class="ov skeleton" stroke="{sc}" stroke-width="{sw:.1f}" stroke-opacity="0.8">{skel}</g>)"
      R"(<g class="ov labels">{labels}</g>)"
      R"(<g class="ov tracker" stroke="{tc}" stroke-width="{tw2:.1f}" fill="none">{tracker}</g></svg>)"
      R"(<figcaption>{cam}</figcaption></figure>)",
      fmt::arg("tw", thumb_width), fmt::arg("th", th), fmt::arg("w", w), fmt::arg("h", h), fmt::arg("cam", escape(cam.name)),
      fmt::arg("pic", picture), fmt::arg("sc", kSkeletonColour), fmt::arg("sw", 1.2 * unit), fmt::arg("skel", skeleton),
      fmt::arg("labels", labels), fmt::arg("tc", kTrackerColour), fmt::arg("tw2", 2 * unit), fmt::arg("tracker", tracker));
}

std::string frame_reasons(const SequenceData& d, const Frame& f) {
  std::string s;
  for (const auto& [name, v] : f.checks)
    if (v.flagged) s += fmt::format("<li><b>{}</b>: {}</li>", escape(name), escape(v.message));
  for (const auto& [k, v] : f.view_checks)
    if (v.flagged)
      s += fmt::format("<li><b>{}</b> ({}): {}</li>", escape(k.first), escape(d.cameras[static_cast<size_t>(k.second)].name),
                       escape(v.message));
  if (s.empty()) s = "<li>no check flags this frame</li>";
  std::string rig = "no rig pose";
  if (f.rig)
    rig = fmt::format("rig pose {} ({} views, {} corners, RMS {} px)", storage::to_string(f.rig->status), f.rig->num_views,
                      f.rig->num_corners, fixed(f.rig->rms_px, 2));
  std::string tracker;
  for (const auto& [k, v] : f.view_checks)
    if (k.first == "tracker_agreement")
      tracker += fmt::format(", {} {} px", escape(d.cameras[static_cast<size_t>(k.second)].name), fixed(v.value));
  if (!tracker.empty()) tracker = "; labels ↔ tracker" + tracker;
  if (std::isfinite(f.colour_energy_annotation))
    tracker += fmt::format("; colour energy {:.3g} at the annotation's pose, {:.3g} at the tracker's",
                           f.colour_energy_annotation, f.colour_energy_tracker);
  else if (d.qc.tracked && !f.tracker.empty() && !f.tracker[0]) tracker = "; the tracker has no pose at this frame";
  return fmt::format("<p class=\"frameinfo\">{}{}</p><ul>{}</ul>", escape(rig), tracker, s);
}

std::string pck_curves(const SequenceQc& qc) {
  std::string body;
  const double x0 = 50, y0 = 10, w = 360, h = 180;
  body += fmt::format(R"(<rect x="{}" y="{}" width="{}" height="{}" fill="#fafafa" stroke="#ccc"/>)", x0, y0, w, h);
  for (size_t i = 0; i < qc.pck.size(); ++i) {
    const auto& [name, table] = qc.pck[i];
    const auto& curve = table.all.curve_percent;
    std::vector<std::pair<double, double>> pts;
    for (size_t t = 0; t < curve.size(); ++t)
      pts.emplace_back(x0 + w * static_cast<double>(t) / std::max<double>(1, static_cast<double>(curve.size() - 1)),
                       y0 + h * (1 - curve[t] / 100));
    const char* colour = name == "all" ? "#212121" : kCameraColours[i % kCameraColours.size()];
    body += polyline(pts, colour, name == "all" ? 2.5 : 1.5);
    body += fmt::format(R"(<text x="{}" y="{:.0f}" class="tick" fill="{}">{}</text>)", x0 + w - 110,
                        y0 + h - 50 + 14.0 * static_cast<double>(i), colour, escape(name));
  }
  for (int t = 0; t <= 4; ++t) {
    const double px = qc.pck.front().second.auc_max_px * t / 4;
    body += fmt::format(R"(<text x="{:.1f}" y="{}" class="tick" text-anchor="middle">{}</text>)", x0 + w * t / 4, y0 + h + 14,
                        fixed(px, 0));
    body += fmt::format(R"(<text x="{}" y="{:.1f}" class="tick" text-anchor="end">{}%</text>)", x0 - 4, y0 + h * (1 - t / 4.0) + 4,
                        25 * t);
  }
  body += fmt::format(R"(<text x="{}" y="{}" class="tick" text-anchor="middle">threshold (px)</text>)", x0 + w / 2, y0 + h + 28);
  return fmt::format(R"(<svg class="pck" width="430" height="230" viewBox="0 0 430 230">{}</svg>)", body);
}

std::string sequence_html(const SequenceData& d, const QcReportOptions& o) {
  const SequenceQc& q = d.qc;
  std::string s = fmt::format(R"(<section class="sequence" data-verdict="{}"><h2>{} <span class="verdict {}">{}</span></h2>)",
                              q.verdict(), escape(q.name), q.verdict() == "pass" ? "pass" : q.validated ? "review" : "none", escape(q.verdict()));
  s += fmt::format(
      "<p>{} frames; rig poses: {} ok, {} single-view, {} interpolated, {} missing. ", q.frames, q.rig_ok, q.rig_single_view,
      q.rig_interpolated, q.rig_missing);
  if (q.validated)
    s += fmt::format("validate scored {} frames and flagged <b>{}</b>. ", q.frames_scored, q.frames_flagged());
  else
    s += "<b>validate has not run on this sequence</b> (egocap validate --db …). ";
  if (q.clock_offset_s) s += fmt::format("Mocap clock: {}. ", escape(q.clock_message));
  s += q.tracked ? "The tracker (track-body) ran." : "The tracker (track-body) has not run.";
  if (q.energy_frames > 0)
    s += fmt::format(" Its colour energy (lower: the images fit better), mean over {} frames: {:.3g} at the annotation's "
                     "pose, {:.3g} at its own.",
                     q.energy_frames, q.colour_energy_annotation_mean, q.colour_energy_tracker_mean);
  s += "</p>";
  if (!q.flags_per_check.empty()) {
    s += "<table class=\"checks\"><tr><th>check</th><th>frames flagged</th><th>first reason</th></tr>";
    for (const auto& [name, count] : q.flags_per_check) {
      std::string first;
      for (const auto& f : d.frames) {
        if (!first.empty()) break;
        if (const auto it = f.checks.find(name); it != f.checks.end() && it->second.flagged)
          first = fmt::format("frame {}: {}", f.index, it->second.message);
        for (const auto& [k, v] : f.view_checks)
          if (first.empty() && k.first == name && v.flagged)
            first = fmt::format("frame {} {}: {}", f.index, d.cameras[static_cast<size_t>(k.second)].name, v.message);
      }
      s += fmt::format("<tr class=\"{}\"><td>{}</td><td>{}</td><td>{}</td></tr>", count ? "bad" : "ok", escape(name), count,
                       escape(first));
    }
    s += "</table>";
  }
  s += "<h3>Timelines</h3>" + timelines(d);

  if (!q.worst_frames.empty()) {
    s += fmt::format("<h3>Worst frames first</h3><p class=\"legend\"><span style=\"color:{}\">●</span> label, visible "
                     "<span style=\"color:{}\">●</span> label, occluded <span style=\"color:{}\">✕</span> tracker's joint "
                     "— skeleton between the labels</p>",
                     kVisibleColour, kOccludedColour, kTrackerColour);
    StoredFrameReader reader;
    s += "<div class=\"frames\">";
    for (const int64_t index : q.worst_frames) {
      const auto it = std::find_if(d.frames.begin(), d.frames.end(), [&](const Frame& f) { return f.index == index; });
      s += fmt::format(R"(<div class="frame" data-frame="{}"><h4>frame {}</h4>)", index, index);
      s += frame_reasons(d, *it);
      s += "<div class=\"views\">";
      for (size_t k = 0; k < d.cameras.size(); ++k) s += view_svg(d, *it, k, reader, o.thumbnail_width_px);
      s += "</div></div>";
    }
    s += "</div>";
  }

  if (!q.pck.empty()) {
    s += fmt::format("<h3>Against the truth (PCK at {} px, AUC over 0–{} px)</h3><table class=\"pck\"><tr><th>camera</th>",
                     fixed(o.pck_threshold_px, 0), fixed(o.auc_max_px, 0));
    for (const auto& g : validate::kJointGroupNames) s += fmt::format("<th>{}</th>", g);
    s += "<th>all</th><th>AUC</th><th>evaluated</th></tr>";
    for (const auto& [name, t] : q.pck) {
      s += fmt::format("<tr><td>{}</td>", escape(name));
      for (const auto& g : t.groups) s += fmt::format("<td>{}</td>", g.evaluated ? fixed(g.pck_percent) : "–");
      s += fmt::format("<td><b>{}</b></td><td>{}</td><td>{}</td></tr>", fixed(t.all.pck_percent), fixed(t.all.auc_percent),
                       t.all.evaluated);
    }
    s += "</table>" + pck_curves(q);
  }

  s += "<h3>Per label</h3><table class=\"labels\"><tr><th>label</th>";
  for (const auto& c : d.cameras) s += fmt::format("<th>{} ↔ tracker (px)</th>", escape(c.name));
  if (!q.pck.empty())
    for (const auto& c : d.cameras) s += fmt::format("<th>{} error (px)</th><th>{} PCK</th>", escape(c.name), escape(c.name));
  s += "</tr>";
  for (int l = 0; l < kNumLabels; ++l) {
    s += fmt::format("<tr><td>{}</td>", label_name(static_cast<Label>(l)));
    for (size_t k = 0; k < d.cameras.size(); ++k)
      s += fmt::format("<td>{}</td>", fixed(q.labels[k * kNumLabels + static_cast<size_t>(l)].tracker_mean_px));
    if (!q.pck.empty())
      for (size_t k = 0; k < d.cameras.size(); ++k) {
        const auto& a = q.labels[k * kNumLabels + static_cast<size_t>(l)];
        s += fmt::format("<td>{}</td><td>{}</td>", fixed(a.truth_mean_px, 2), fixed(a.truth_pck_percent));
      }
    s += "</tr>";
  }
  s += "</table></section>";
  return s;
}

constexpr const char* kStyle = R"(
body { font: 14px/1.4 system-ui, sans-serif; margin: 24px; color: #212121; background: #fff; }
h1 { font-size: 22px; } h2 { font-size: 18px; margin-top: 32px; border-bottom: 1px solid #ddd; }
.verdict { font-size: 14px; padding: 2px 8px; border-radius: 4px; color: #fff; }
.verdict.pass { background: #2e7d32; } .verdict.review { background: #c62828; } .verdict.none { background: #757575; }
.frames { display: flex; flex-wrap: wrap; column-gap: 24px; } .frame { max-width: 660px; }
table { border-collapse: collapse; margin: 8px 0; } td, th { border: 1px solid #ddd; padding: 2px 8px; text-align: right; }
td:first-child, th:first-child { text-align: left; } tr.bad td { background: #ffebee; }
.checks td:last-child, .checks th:last-child { text-align: left; }
svg text.lane { font-size: 11px; font-weight: 600; } svg text.tick { font-size: 10px; }
.views { display: flex; gap: 8px; flex-wrap: wrap; } figure.view { margin: 0; } figcaption { font-size: 12px; color: #555; }
.frame { margin: 12px 0; } .frame ul { margin: 2px 0; } .frameinfo { margin: 2px 0; color: #555; }
#toggles { padding: 4px 0; border-bottom: 1px solid #eee; }
body.hide-labels .ov.labels, body.hide-tracker .ov.tracker, body.hide-skeleton .ov.skeleton { display: none; }
)";

constexpr const char* kScript = R"(
for (const box of document.querySelectorAll('#toggles input[data-overlay]'))
  box.addEventListener('change', () => document.body.classList.toggle('hide-' + box.dataset.overlay, !box.checked));
document.body.dataset.ready = '1';
)";

}  // namespace

void QcReportOptions::validate() const {
  if (out_dir.empty()) throw_input_error("qc report", "--out must name a folder");
  if (worst_frames < 0) throw_input_error("qc report", "--worst must be >= 0, got {}", worst_frames);
  if (thumbnail_width_px < 32 || thumbnail_width_px > 4096)
    throw_input_error("qc report", "--thumbnail-width must be in [32, 4096] px, got {}", thumbnail_width_px);
  validate::PckAccumulator check(pck_threshold_px, auc_max_px);  // throws on a bad threshold
}

std::string SequenceQc::verdict() const {
  if (!validated) return "not validated";
  return frames_flagged() > 0 ? "review" : "pass";
}

nlohmann::json QcReport::to_json() const {
  nlohmann::json seqs = nlohmann::json::array();
  for (const auto& q : sequences) {
    nlohmann::json checks = nlohmann::json::object();
    for (const auto& [name, n] : q.flags_per_check) checks[name] = n;
    nlohmann::json labels = nlohmann::json::array();
    for (const auto& a : q.labels)
      labels.push_back({{"camera", a.camera},
                        {"label", label_name(a.label)},
                        {"tracker_frames", a.tracker_frames},
                        {"tracker_mean_px", finite_or_null(a.tracker_mean_px)},
                        {"truth_frames", a.truth_frames},
                        {"truth_mean_px", finite_or_null(a.truth_mean_px)},
                        {"truth_pck_percent", finite_or_null(a.truth_pck_percent)}});
    nlohmann::json pck = nlohmann::json::object();
    for (const auto& [name, t] : q.pck) pck[name] = t.to_json();
    seqs.push_back({{"name", q.name},
                    {"verdict", q.verdict()},
                    {"frames", q.frames},
                    {"rig_poses",
                     {{"ok", q.rig_ok}, {"single_view", q.rig_single_view}, {"interpolated", q.rig_interpolated}, {"missing", q.rig_missing}}},
                    {"validated", q.validated},
                    {"frames_scored", q.frames_scored},
                    {"frames_flagged", q.frames_flagged()},
                    {"flagged_frames_per_check", checks},
                    {"clock_offset_s", q.clock_offset_s ? nlohmann::json(*q.clock_offset_s) : nlohmann::json()},
                    {"clock", q.clock_message},
                    {"tracked", q.tracked},
                    {"colour_energy",
                     {{"frames", q.energy_frames},
                      {"annotation_mean", q.energy_frames ? nlohmann::json(q.colour_energy_annotation_mean) : nlohmann::json()},
                      {"tracker_mean", q.energy_frames ? nlohmann::json(q.colour_energy_tracker_mean) : nlohmann::json()}}},
                    {"flagged_frames", q.flagged_frames},
                    {"worst_frames", q.worst_frames},
                    {"labels", labels},
                    {"pck_vs_truth", pck}});
  }
  return {{"format", "egocap-qc-report"}, {"version", 1}, {"sequences", seqs}, {"sequences_skipped", sequences_skipped}};
}

std::string QcReport::brief() const {
  std::string out = html_path.string() + ":";
  for (const auto& q : sequences) {
    out += fmt::format(" {} {} ({} of {} frames flagged)", q.name, q.verdict(), q.frames_flagged(), q.frames_scored);
    for (const auto& [name, t] : q.pck)
      if (name == "all")
        out += fmt::format(", against the truth PCK@{:g} {:.1f} % AUC {:.1f} %", t.threshold_px, t.all.pck_percent,
                           t.all.auc_percent);
    out += ";";
  }
  if (!out.empty() && out.back() == ';') out.pop_back();
  return out;
}

QcReport write_qc_report(const storage::Store& store, const QcReportOptions& o) {
  o.validate();
  const std::vector<validate::SelectedSequence> selected =
      validate::select_capture_sequences(store, o.session, o.sequence, store.path().string());
  QcReport report;
  std::string sections;
  Progress progress("qc report", static_cast<int64_t>(selected.size()), "sequences", o.quiet);
  for (const auto& sel : selected) {
    SequenceData d = read_sequence(store, sel.id, sel.session, o);
    const bool any_labels = std::any_of(d.frames.begin(), d.frames.end(), [](const Frame& f) {
      return std::any_of(f.labels.begin(), f.labels.end(),
                         [](const Points& p) { return std::any_of(p.begin(), p.end(), [](const Point& x) { return x.labelled(); }); });
    });
    if (!any_labels) {
      spdlog::warn("qc report: {}: no labels (run egocap annotate first); skipped", d.qc.name);
      ++report.sequences_skipped;
      progress.advance(1);
      continue;
    }
    measure(d, o);
    sections += sequence_html(d, o);
    report.sequences.push_back(d.qc);
    progress.advance(1);
  }
  progress.finish();
  if (report.sequences.empty())
    throw_input_error(store.path().string(), "no capture sequence has labels to report on (run egocap annotate first)");

  int flagged = 0, review = 0;
  for (const auto& q : report.sequences) {
    flagged += q.frames_flagged();
    review += q.verdict() != "pass";
  }
  const std::string overall =
      review == 0 ? fmt::format("every sequence passes ({} of them)", report.sequences.size())
                  : fmt::format("{} of {} sequences need review ({} frames flagged)", review, report.sequences.size(), flagged);
  std::string summary_rows;
  for (const auto& q : report.sequences)
    summary_rows += fmt::format("<tr><td>{}</td><td class=\"{}\">{}</td><td>{}</td><td>{}</td><td>{}</td></tr>", escape(q.name),
                                q.verdict() == "pass" ? "" : "bad", escape(q.verdict()), q.frames, q.frames_scored,
                                q.frames_flagged());
  const std::string html = fmt::format(
      "<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>EgoCap QC — {store}</title><style>{style}</style>"
      "</head><body><h1>EgoCap QC report</h1><p>Store <code>{store}</code>{truth}. <b>{overall}</b>.</p>"
      "<table class=\"summary\"><tr><th>sequence</th><th>verdict</th><th>frames</th><th>scored</th><th>flagged</th></tr>{rows}"
      "</table><div id=\"toggles\">overlays: <label><input type=\"checkbox\" data-overlay=\"labels\" checked> labels</label> "
      "<label><input type=\"checkbox\" data-overlay=\"tracker\" checked> tracker</label> <label><input type=\"checkbox\" "
      "data-overlay=\"skeleton\" checked> skeleton</label></div>{sections}<script>{script}</script></body></html>\n",
      fmt::arg("store", escape(store.path().string())),
      fmt::arg("truth", o.truth_session ? fmt::format("; truth from <code>{}</code>", escape(o.truth_session->string())) : ""),
      fmt::arg("style", kStyle), fmt::arg("overall", escape(overall)), fmt::arg("rows", summary_rows),
      fmt::arg("sections", sections), fmt::arg("script", kScript));
  fs::create_directories(o.out_dir);
  report.html_path = o.out_dir / "report.html";
  write_text_file_atomic(report.html_path, html);
  if (o.write_json) {
    report.json_path = o.out_dir / "report.json";
    write_json_file(report.json_path, report.to_json());
  }
  return report;
}

}  // namespace egocap::viewer
