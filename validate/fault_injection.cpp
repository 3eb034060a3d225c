#include "validate/fault_injection.h"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <map>

#include <fmt/format.h>

#include "core/camera_io.h"
#include "core/error.h"
#include "core/random.h"
#include "storage/shard.h"
#include "validate/validate.h"

namespace egocap::validate {
namespace {

struct KindInfo {
  FaultKind kind;
  std::string_view name, check, unit;
};
constexpr std::array<KindInfo, kNumFaultKinds> kKinds = {{
    {FaultKind::kClockOffset, "clock_offset", "mocap_offset", "frames"},
    {FaultKind::kRigTranslation, "rig_translation", "rig_glitch", "mm"},
    {FaultKind::kRigRotation, "rig_rotation", "rig_glitch", "deg"},
    {FaultKind::kLabelMoved, "label_moved", "mocap_joint", "cm"},
    {FaultKind::kLabelZeroed, "label_zeroed", "mocap_joint", ""},
    {FaultKind::kLabelFrozen, "label_frozen", "mocap_joint", ""},
    {FaultKind::kLeftRightSwap, "left_right_swap", "left_right_swap", ""},
    {FaultKind::kLabelHidden, "label_hidden", "label_visibility", ""},
    {FaultKind::kLabelShown, "label_shown", "label_visibility", ""},
}};
const KindInfo& info(FaultKind k) { return kKinds[static_cast<size_t>(k)]; }

constexpr int kEndMargin = 12;   // frames clear of the sequence's ends
constexpr int kMinSpacing = 9;   // frames between two faults, at least

Vec3 random_direction(Random& rng) {
  for (;;) {
    const Vec3 v(rng.normal(), rng.normal(), rng.normal());
    if (v.norm() > 1e-6) return v.normalized();
  }
}

std::string vec_text(const Vec3& v) { return fmt::format("({:.2f}, {:.2f}, {:.2f})", v.x(), v.y(), v.z()); }

/// The mocap labels at fractional frame position `x` (linear between the
/// labelled frames around it, the nearest one beyond the ends).
std::array<Vec3, kNumLabels> labels_at(const std::vector<FrameEvidence>& frames, const std::vector<size_t>& labelled,
                                       double x) {
  const auto index_of = [&](size_t k) { return static_cast<double>(frames[labelled[k]].index); };
  if (x <= index_of(0)) return *frames[labelled.front()].labels_in_world;
  if (x >= index_of(labelled.size() - 1)) return *frames[labelled.back()].labels_in_world;
  const auto it = std::upper_bound(labelled.begin(), labelled.end(), x,
                                   [&](double v, size_t k) { return v < static_cast<double>(frames[k].index); });
  const size_t hi = static_cast<size_t>(it - labelled.begin()), lo = hi - 1;
  const double s = (x - index_of(lo)) / (index_of(hi) - index_of(lo));
  std::array<Vec3, kNumLabels> out;
  for (int l = 0; l < kNumLabels; ++l)
    out[l] = (1 - s) * (*frames[labelled[lo]].labels_in_world)[l] + s * (*frames[labelled[hi]].labels_in_world)[l];
  return out;
}

}  // namespace

std::string_view fault_kind_name(FaultKind kind) { return info(kind).name; }
std::string_view expected_check(FaultKind kind) { return info(kind).check; }
std::string_view fault_size_unit(FaultKind kind) { return info(kind).unit; }
std::optional<FaultKind> fault_kind_from_name(std::string_view name) {
  for (const auto& k : kKinds)
    if (k.name == name) return k.kind;
  return std::nullopt;
}

FaultSpec FaultSpec::parse(const std::string& text, const std::string& where) {
  std::string t;
  for (const char c : text)
    if (c != ' ') t += c;
  FaultSpec spec;
  // No kind's name holds an 'x': "NAME=SIZExCOUNT" splits at it, then at '='.
  std::string name = t, size_text, count_text;
  if (const auto x = name.find('x'); x != std::string::npos) {
    count_text = name.substr(x + 1);
    name = name.substr(0, x);
  }
  if (const auto eq = name.find('='); eq != std::string::npos) {
    size_text = name.substr(eq + 1);
    name = name.substr(0, eq);
  }
  const auto kind = fault_kind_from_name(name);
  if (!kind) {
    std::string names;
    for (const auto& k : kKinds) names += (names.empty() ? "" : ", ") + std::string(k.name);
    throw_input_error(where, "'{}': unknown fault kind '{}' (one of {})", text, name, names);
  }
  spec.kind = *kind;
  const bool sized = !info(*kind).unit.empty();
  if (sized && size_text.empty())
    throw_input_error(where, "'{}': {} needs a size in {} (e.g. {}=8)", text, name, info(*kind).unit, name);
  if (!sized && !size_text.empty()) throw_input_error(where, "'{}': {} takes no size", text, name);
  if (sized) {
    const char* end = size_text.data() + size_text.size();
    const auto r = std::from_chars(size_text.data(), end, spec.size);
    if (r.ec != std::errc() || r.ptr != end || !std::isfinite(spec.size))
      throw_input_error(where, "'{}': the size must be a number of {}, got '{}'", text, info(*kind).unit, size_text);
  }
  if (!count_text.empty()) {
    const char* end = count_text.data() + count_text.size();
    const auto r = std::from_chars(count_text.data(), end, spec.count);
    if (r.ec != std::errc() || r.ptr != end || spec.count < 1)
      throw_input_error(where, "'{}': the count after 'x' must be a whole number >= 1, got '{}'", text, count_text);
  }
  return spec;
}

std::string FaultSpec::to_string() const {
  std::string s(fault_kind_name(kind));
  if (!fault_size_unit(kind).empty()) s += fmt::format("={:g}", size);
  if (kind != FaultKind::kClockOffset) s += fmt::format("x{}", count);
  return s;
}

nlohmann::json InjectedFault::to_json() const {
  nlohmann::json j = {{"kind", fault_kind_name(kind)}, {"expected_check", expected_check(kind)}, {"frames", frames},
                      {"description", description}};
  if (!fault_size_unit(kind).empty()) {
    j["size"] = size;
    j["unit"] = fault_size_unit(kind);
  }
  if (label) j["label"] = label_name(*label);
  if (!camera.empty()) j["camera"] = camera;
  return j;
}

std::vector<InjectedFault> inject_faults(SequenceEvidence& s, const FaultSpec& spec, uint64_t seed) {
  const std::string where = s.name + ": inject " + spec.to_string();
  Random rng = stream(seed, "fault_injection", static_cast<uint64_t>(spec.kind));
  const bool visibility_kind = spec.kind == FaultKind::kLabelHidden || spec.kind == FaultKind::kLabelShown;
  const Visibility from = spec.kind == FaultKind::kLabelHidden ? Visibility::kVisible : Visibility::kOccluded;
  // The (view, label) pairs a visibility fault can turn at frame i: not the head.
  const auto turnable = [&](size_t i) {
    std::vector<std::pair<size_t, int>> out;
    const auto& vis = s.frames[i].label_visibility;
    for (size_t c = 0; c < vis.size() && c < s.fisheyes.size(); ++c)
      for (int l = 1; l < kNumLabels; ++l)
        if (vis[c][static_cast<size_t>(l)] == from) out.emplace_back(c, l);
    return out;
  };
  std::vector<size_t> labelled, candidates;  // positions in s.frames
  for (size_t i = 0; i < s.frames.size(); ++i) {
    if (!s.frames[i].labels_in_world) continue;
    labelled.push_back(i);
    if (s.frames[i].world_from_rig && !s.frames[i].weak_rig_pose && (!visibility_kind || !turnable(i).empty()))
      candidates.push_back(i);
  }
  if (visibility_kind && candidates.empty())
    throw_input_error(where, "no frame has a stored {} label to turn (annotate's fisheye labels are needed)",
                      from == Visibility::kVisible ? "visible" : "occluded");
  if (labelled.empty()) throw_input_error(where, "the sequence has no mocap labels (run egocap annotate first)");
  std::vector<InjectedFault> out;

  if (spec.kind == FaultKind::kClockOffset) {
    const double max_frames = 0.1 * static_cast<double>(labelled.size());
    if (!(std::abs(spec.size) >= 0.05 && std::abs(spec.size) <= max_frames))
      throw_input_error(where, "a clock offset must be 0.05 to {:.1f} frames (a tenth of the sequence) either way, got {}",
                        max_frames, spec.size);
    const SequenceEvidence original = s;
    InjectedFault f{spec.kind, spec.size, {}, std::nullopt, "", ""};
    for (const size_t i : labelled) {
      s.frames[i].labels_in_world = labels_at(original.frames, labelled, static_cast<double>(s.frames[i].index) - spec.size);
      f.frames.push_back(s.frames[i].index);
    }
    f.description = fmt::format("every frame: the mocap {:g} frames ({:+.1f} ms) late", spec.size,
                                1e3 * spec.size / s.frame_rate_hz);
    out.push_back(std::move(f));
    return out;
  }

  if ((spec.kind == FaultKind::kRigTranslation || spec.kind == FaultKind::kRigRotation ||
       spec.kind == FaultKind::kLabelMoved) &&
      !(spec.size > 0))
    throw_input_error(where, "the size must be > 0 {}, got {}", fault_size_unit(spec.kind), spec.size);
  const int n = static_cast<int>(candidates.size());
  // A fault's frames lie in [pos, pos + extent): drawn so that the next one starts kMinSpacing after.
  const int extent = spec.kind == FaultKind::kLabelFrozen ? 3 : 1;
  const int stretch = spec.count > 0 ? (n - 2 * kEndMargin) / spec.count : 0;
  if (stretch < kMinSpacing + extent - 1)
    throw_input_error(where, "{} faults need {} frames with an ok rig pose and labels ({} clear of each end, {} apart); "
                      "the sequence has {}",
                      spec.count, 2 * kEndMargin + kMinSpacing * spec.count, kEndMargin, kMinSpacing, n);
  for (int k = 0; k < spec.count; ++k) {
    const int pos = kEndMargin + k * stretch +
                    static_cast<int>(rng.below(static_cast<uint64_t>(std::max(1, stretch - kMinSpacing - extent + 2))));
    FrameEvidence& fe = s.frames[candidates[static_cast<size_t>(pos)]];
    InjectedFault f{spec.kind, spec.size, {fe.index}, std::nullopt, "", ""};
    auto& labels = *fe.labels_in_world;
    const auto pick_label = [&] { return static_cast<Label>(1 + rng.below(kNumLabels - 1)); };  // not the head
    switch (spec.kind) {
      case FaultKind::kRigTranslation: {
        const Vec3 d = random_direction(rng);
        fe.world_from_rig->translation += 1e-3 * spec.size * d;
        f.description = fmt::format("frame {}: rig pose moved {:g} mm along {}", fe.index, spec.size, vec_text(d));
        break;
      }
      case FaultKind::kRigRotation: {
        const Vec3 axis = random_direction(rng);
        *fe.world_from_rig = *fe.world_from_rig * Rigid3::from_rotation_vector(axis * (spec.size * kPi / 180), Vec3::Zero());
        f.description = fmt::format("frame {}: rig pose turned {:g}° about {}", fe.index, spec.size, vec_text(axis));
        break;
      }
      case FaultKind::kLabelMoved: {
        f.label = pick_label();
        const Vec3 d = random_direction(rng);
        labels[static_cast<int>(*f.label)] += 1e-2 * spec.size * d;
        f.description = fmt::format("frame {}: {} moved {:g} cm along {}", fe.index, label_name(*f.label), spec.size, vec_text(d));
        break;
      }
      case FaultKind::kLabelZeroed:
        f.label = pick_label();
        labels[static_cast<int>(*f.label)] = Vec3::Zero();
        f.description = fmt::format("frame {}: {} at the studio's origin", fe.index, label_name(*f.label));
        break;
      case FaultKind::kLabelFrozen: {
        f.label = pick_label();
        const Vec3 held = labels[static_cast<int>(*f.label)];
        f.frames.clear();
        const size_t at = candidates[static_cast<size_t>(pos)];
        for (size_t g = at + 1; g <= at + 2 && g < s.frames.size(); ++g)
          if (s.frames[g].labels_in_world) {
            (*s.frames[g].labels_in_world)[static_cast<int>(*f.label)] = held;
            f.frames.push_back(s.frames[g].index);
          }
        f.description = fmt::format("frames {}-{}: {} held at frame {}'s position", fe.index + 1, fe.index + 2,
                                    label_name(*f.label), fe.index);
        break;
      }
      case FaultKind::kLeftRightSwap: {
        const auto original = labels;
        for (int l = 0; l < kNumLabels; ++l) labels[l] = original[kLabelFlip[l]];
        f.description = fmt::format("frame {}: left and right labels exchanged", fe.index);
        break;
      }
      case FaultKind::kLabelHidden:
      case FaultKind::kLabelShown: {
        const auto pairs = turnable(candidates[static_cast<size_t>(pos)]);
        const auto [c, l] = pairs[rng.below(pairs.size())];
        f.label = static_cast<Label>(l);
        f.camera = s.fisheyes[c].name;
        fe.label_visibility[c][static_cast<size_t>(l)] =
            from == Visibility::kVisible ? Visibility::kOccluded : Visibility::kVisible;
        f.description = fmt::format("frame {}: {} in {} marked {} (stored {})", fe.index, label_name(*f.label),
                                    f.camera, from == Visibility::kVisible ? "occluded" : "visible",
                                    from == Visibility::kVisible ? "visible" : "occluded");
        break;
      }
      case FaultKind::kClockOffset: break;
    }
    out.push_back(std::move(f));
  }
  return out;
}

int apply_to_store(storage::Store& store, storage::SequenceId sequence, const SequenceEvidence& before,
                   const SequenceEvidence& after) {
  if (before.frames.size() != after.frames.size())
    throw_input_error(after.name, "apply_to_store: the evidence before and after differ in frames");
  std::map<int64_t, storage::FrameId> frame_ids;
  for (const auto& f : store.frames(sequence)) frame_ids.emplace(f.row.index, f.id);
  struct Fisheye {
    storage::CameraId id;
    int view = -1;  ///< its index in the evidence's fisheyes (by name); -1: not there
    CameraModel model;
    Rigid3 rig_from_camera;
    int width = 0, height = 0;
  };
  std::map<int64_t, Fisheye> fisheyes;  // by camera id
  for (const auto& c : store.cameras(store.get_sequence(sequence).session)) {
    if (c.row.kind != storage::CameraKind::kFisheye || !c.row.rig_from_camera) continue;
    const auto view = std::find_if(after.fisheyes.begin(), after.fisheyes.end(),
                                   [&](const FisheyeView& v) { return v.name == c.row.name; });
    Fisheye f{c.id, view == after.fisheyes.end() ? -1 : static_cast<int>(view - after.fisheyes.begin()),
              camera_model_from_json(c.row.model, "camera " + c.row.name), *c.row.rig_from_camera, 0, 0};
    f.width = image_width(f.model), f.height = image_height(f.model);
    fisheyes.emplace(c.id.value, std::move(f));
  }
  const auto same_pose = [](const std::optional<Rigid3>& a, const std::optional<Rigid3>& b) {
    return a.has_value() == b.has_value() &&
           (!a || (a->translation == b->translation && a->rotation.coeffs() == b->rotation.coeffs()));
  };
  int written = 0;
  storage::Transaction tx(store);
  for (size_t i = 0; i < after.frames.size(); ++i) {
    const FrameEvidence &was = before.frames[i], &now = after.frames[i];
    const bool rig_changed = !same_pose(was.world_from_rig, now.world_from_rig);
    const bool labels_changed = was.labels_in_world.has_value() != now.labels_in_world.has_value() ||
                                (now.labels_in_world && *was.labels_in_world != *now.labels_in_world);
    const bool visibility_changed = was.label_visibility != now.label_visibility;
    if (!rig_changed && !labels_changed && !visibility_changed) continue;
    const storage::FrameId fid = frame_ids.at(now.index);
    if (rig_changed) {
      auto row = store.rig_pose(fid);
      if (!row || !now.world_from_rig) throw_input_error(after.name, "frame {}: no stored rig pose to change", now.index);
      row->world_from_rig = now.world_from_rig;
      store.upsert_rig_poses(std::span<const storage::RigPoseRow>(&*row, 1));
    }
    if (labels_changed && now.labels_in_world) {
      std::vector<storage::MocapJointRow> joints;
      for (auto j : store.mocap_joints(fid))
        if (j.source.rfind("mocap:", 0) == 0) {
          j.position_in_world_m = (*now.labels_in_world)[static_cast<int>(j.label)];
          joints.push_back(j);
        }
      store.upsert_mocap_joints(joints);
    }
    // The fisheye labels of the frame, original and mirrored rows: a turned
    // visibility written, and each label placed again from the changed points and pose.
    const bool turn = visibility_changed && now.label_visibility.size() == after.fisheyes.size() &&
                      was.label_visibility.size() == now.label_visibility.size();
    const bool place = (rig_changed || labels_changed) && now.world_from_rig && now.labels_in_world;
    if (turn || place) {
      for (const auto& [camera_value, target] : fisheyes) {
        std::vector<storage::Label2dRow> rows = store.labels_2d(fid, target.id);
        for (auto& r : rows) {
          const bool mirrored = r.mirrored_from.has_value();
          const auto src = fisheyes.find(mirrored ? r.mirrored_from->value : camera_value);
          if (src == fisheyes.end()) continue;
          const Label source_label = mirrored ? flip(r.label) : r.label;
          if (turn && src->second.view >= 0) {
            const auto& before = was.label_visibility[static_cast<size_t>(src->second.view)];
            const auto& turned = now.label_visibility[static_cast<size_t>(src->second.view)];
            const auto l = static_cast<size_t>(source_label);
            if (before[l] != turned[l]) r.visibility = turned[l];
          }
          if (!place) continue;
          const Rigid3 cam_from_world = (*now.world_from_rig * src->second.rig_from_camera).inverse();
          const auto uv = project(src->second.model, cam_from_world * (*now.labels_in_world)[static_cast<int>(source_label)]);
          const bool inside = uv && uv->x() >= 0 && uv->y() >= 0 && uv->x() <= src->second.width - 1 &&
                              uv->y() <= src->second.height - 1;
          if (!inside) {
            r.uv_px = Vec2::Constant(NAN);
            r.visibility = Visibility::kNotLabelled;
            continue;
          }
          r.uv_px = mirrored ? Vec2(src->second.width - 1 - uv->x(), uv->y()) : *uv;
          if (r.visibility == Visibility::kNotLabelled) r.visibility = Visibility::kVisible;
        }
        store.upsert_labels_2d(rows);
      }
    }
    ++written;
  }
  // validate's verdicts of the sequence no longer describe it.
  for (const char* check : kValidateChecks) store.delete_qc_results(sequence, check);
  tx.commit();
  return written;
}

nlohmann::json InjectSummary::to_json(const std::string& input) const {
  nlohmann::json seqs = nlohmann::json::array();
  for (const auto& s : sequences) {
    nlohmann::json faults = nlohmann::json::array();
    for (const auto& f : s.faults) faults.push_back(f.to_json());
    seqs.push_back({{"name", s.name}, {"faults", faults}});
  }
  return {{"format", "egocap-injected-faults"}, {"version", 1}, {"input", input}, {"sequences", seqs}};
}

std::string InjectSummary::brief() const {
  std::string out;
  for (const auto& s : sequences) {
    std::map<std::string, std::pair<int, int>> per_kind;  // faults, frames
    for (const auto& f : s.faults) {
      auto& [n, frames] = per_kind[std::string(fault_kind_name(f.kind))];
      ++n;
      frames += static_cast<int>(f.frames.size());
    }
    out += fmt::format("{}{}:", out.empty() ? "" : "; ", s.name);
    for (const auto& [kind, nf] : per_kind) out += fmt::format(" {} {} ({} frames)", nf.first, kind, nf.second);
  }
  return out;
}

InjectSummary inject_store(const std::filesystem::path& input, const std::filesystem::path& output,
                           const InjectOptions& o) {
  namespace fs = std::filesystem;
  if (o.faults.empty()) throw_input_error("qc inject", "no fault to inject (--fault KIND[=SIZE][xCOUNT])");
  if (!fs::exists(input)) throw_input_error(input.string(), "no such label store");
  std::error_code ec;
  if (fs::exists(output) && fs::equivalent(input, output, ec))
    throw_input_error(output.string(), "the output must not be the input store (qc inject writes a copy)");
  const fs::path tmp = output.parent_path() / ("." + output.filename().string() + ".inject.tmp");
  storage::remove_store_files(tmp);
  storage::backup_store(input, tmp);
  InjectSummary summary;
  try {
    storage::Store store = storage::Store::open(tmp);
    for (const auto& sel : select_capture_sequences(store, o.session, o.sequence, input.string())) {
      const SequenceEvidence before = read_sequence_evidence(store, sel.id, sel.name());
      if (std::none_of(before.frames.begin(), before.frames.end(),
                       [](const FrameEvidence& f) { return f.labels_in_world.has_value(); }))
        continue;
      SequenceEvidence after = before;
      InjectedSequence done{sel.name(), {}};
      for (size_t k = 0; k < o.faults.size(); ++k) {
        auto faults = inject_faults(after, o.faults[k], splitmix64_at(o.seed, k));
        done.faults.insert(done.faults.end(), faults.begin(), faults.end());
      }
      apply_to_store(store, sel.id, before, after);
      summary.sequences.push_back(std::move(done));
    }
    if (summary.sequences.empty())
      throw_input_error(input.string(), "no capture sequence has mocap labels to put faults in (run egocap annotate first)");
  } catch (...) {
    storage::remove_store_files(tmp);
    throw;
  }
  storage::remove_store_files(output);
  fs::rename(tmp, output, ec);
  if (ec) {
    storage::remove_store_files(tmp);
    throw JobError(fmt::format("{}: cannot rename {} into place: {}", output.string(), tmp.string(), ec.message()));
  }
  storage::remove_store_files(tmp);  // the companions (job lock) the copy's connection left
  return summary;
}

}  // namespace egocap::validate
