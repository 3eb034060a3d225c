#include "annotate/mapping.h"

#include <algorithm>

#include <fmt/format.h>

#include "core/error.h"
#include "core/json_io.h"

namespace egocap::annotate {

namespace {

LabelSource source_from_json(const nlohmann::json& e) {
  LabelSource s;
  if (e.contains("from")) {
    s.kind = LabelSource::Kind::kBetween;
    s.a = e.at("from").get<std::string>();
    s.b = e.at("toward").get<std::string>();
    s.fraction = e.at("fraction").get<double>();
  } else {
    s.a = e.at("point").get<std::string>();
    if (e.contains("offset_m")) {
      s.kind = LabelSource::Kind::kOffset;
      for (int i = 0; i < 3; ++i) s.offset_m[i] = e.at("offset_m").at(i).get<double>();
    }
  }
  return s;
}

nlohmann::json source_to_json(const LabelSource& s) {
  nlohmann::json e;
  if (s.kind == LabelSource::Kind::kBetween) {
    e = {{"from", s.a}, {"toward", s.b}, {"fraction", s.fraction}};
  } else {
    e = {{"point", s.a}};
    if (s.kind == LabelSource::Kind::kOffset) e["offset_m"] = {s.offset_m.x(), s.offset_m.y(), s.offset_m.z()};
  }
  return e;
}

int body_joint_index(const std::string& name) {
  for (size_t k = 0; k < kMappingBodyJoints.size(); ++k)
    if (joint_name(kMappingBodyJoints[k]) == name) return static_cast<int>(k);
  return -1;
}

Vec3 source_point(const ResolvedMapping::Entry& e, const std::vector<Rigid3>& world_from_point) {
  switch (e.kind) {
    case LabelSource::Kind::kBetween:
      return (1 - e.fraction) * world_from_point[e.a].translation + e.fraction * world_from_point[e.b].translation;
    case LabelSource::Kind::kOffset:
      return world_from_point[e.a] * e.offset_m;
    case LabelSource::Kind::kPoint:
      break;
  }
  return world_from_point[e.a].translation;
}

}  // namespace

MocapMapping mapping_from_json(const nlohmann::json& j, const std::string& where) {
  validate_json(j, "mocap-mapping", where);
  MocapMapping m;
  m.name = j.value("name", "");
  m.source = where;
  const auto& labels = j.at("labels");
  for (auto it = labels.begin(); it != labels.end(); ++it) {
    const auto label = label_from_name(it.key());
    if (!label) throw_input_error(where, "field /labels/{}: not an EgoCap label (expected one of head, neck, right_shoulder, ...)", it.key());
  }
  for (int l = 0; l < kNumLabels; ++l) {
    const std::string key(kLabelNames[l]);
    if (!labels.contains(key)) throw_input_error(where, "field /labels: label '{}' is missing (all 18 are required)", key);
    m.labels[l] = source_from_json(labels.at(key));
  }
  if (j.contains("body_joints")) {
    const auto& joints = j.at("body_joints");
    for (auto it = joints.begin(); it != joints.end(); ++it)
      if (body_joint_index(it.key()) < 0)
        throw_input_error(where, "field /body_joints/{}: not a body joint a mapping may give (expected spine_upper, "
                          "spine_lower or pelvis)", it.key());
    for (size_t k = 0; k < kMappingBodyJoints.size(); ++k) {
      const std::string key(joint_name(kMappingBodyJoints[k]));
      if (joints.contains(key)) m.body_joints[k] = source_from_json(joints.at(key));
    }
  }
  return m;
}

nlohmann::json mapping_to_json(const MocapMapping& m) {
  nlohmann::json labels = nlohmann::json::object();
  for (int l = 0; l < kNumLabels; ++l) labels[std::string(kLabelNames[l])] = source_to_json(m.labels[l]);
  nlohmann::json out = {{"format", "egocap-mocap-mapping"}, {"version", 1}, {"name", m.name}, {"labels", labels}};
  for (size_t k = 0; k < kMappingBodyJoints.size(); ++k)
    if (m.body_joints[k]) out["body_joints"][std::string(joint_name(kMappingBodyJoints[k]))] = source_to_json(*m.body_joints[k]);
  return out;
}

std::vector<std::string> builtin_mapping_names() {
  std::vector<std::string> out;
  const auto dir = schema_dir() / "mappings";
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(dir, ec))
    if (e.path().extension() == ".json") out.push_back(e.path().stem().string());
  std::sort(out.begin(), out.end());
  return out;
}

MocapMapping load_mapping(const std::string& name_or_path) {
  std::filesystem::path p(name_or_path);
  if (p.extension() != ".json" && p.parent_path().empty()) {
    const auto builtin = schema_dir() / "mappings" / (name_or_path + ".json");
    if (!std::filesystem::exists(builtin)) {
      std::string names;
      for (const auto& n : builtin_mapping_names()) names += (names.empty() ? "" : ", ") + n;
      throw_input_error(name_or_path, "no such built-in mapping (built-in: {}; or give a .json file)", names);
    }
    p = builtin;
  }
  return mapping_from_json(read_json_file(p), p.string());
}

ResolvedMapping resolve_mapping(const MocapMapping& m, const MocapClip& clip) {
  ResolvedMapping r;
  // `what`: "label 'neck'" or "body joint 'spine_upper'", for the errors.
  auto need = [&](const std::string& name, const std::string& what) {
    const int i = clip.find(name);
    if (i < 0) {
      std::string hint;
      const auto& names = clip.point_names();
      for (size_t k = 0; k < names.size() && k < 60; ++k) hint += (k ? ", " : "") + names[k];
      throw_input_error(m.source, "{} uses '{}', which {} does not have (its points: {})", what, name, clip.source(),
                        hint);
    }
    return i;
  };
  auto resolve = [&](const LabelSource& s, const std::string& what) {
    ResolvedMapping::Entry e;
    e.kind = s.kind;
    e.a = need(s.a, what);
    if (s.kind == LabelSource::Kind::kBetween) {
      e.b = need(s.b, what);
      e.fraction = s.fraction;
    }
    if (s.kind == LabelSource::Kind::kOffset) {
      if (!clip.has_orientations())
        throw_input_error(m.source, "{} is an offset in '{}''s frame, but {} has positions only (no joint frames)", what,
                          s.a, clip.source());
      e.offset_m = s.offset_m;
    }
    return e;
  };
  for (int l = 0; l < kNumLabels; ++l) r.labels[l] = resolve(m.labels[l], fmt::format("label '{}'", kLabelNames[l]));
  // Body joints are extras: a clip without one (a CSV of the 18 labels read
  // through a built-in mapping) falls back to placing that joint from the labels.
  for (size_t k = 0; k < kMappingBodyJoints.size(); ++k) {
    if (!m.body_joints[k]) continue;
    const LabelSource& s = *m.body_joints[k];
    const std::string what = fmt::format("body joint '{}'", joint_name(kMappingBodyJoints[k]));
    if (clip.find(s.a) < 0 || (s.kind == LabelSource::Kind::kBetween && clip.find(s.b) < 0) ||
        (s.kind == LabelSource::Kind::kOffset && !clip.has_orientations())) {
      r.skipped_body_joints.push_back(fmt::format("{} ('{}'{})", what, s.a,
                                                  s.kind == LabelSource::Kind::kOffset && clip.find(s.a) >= 0
                                                      ? ": an offset, and the clip has no joint frames"
                                                      : ": not in the clip"));
      continue;
    }
    r.body_joints[k] = resolve(s, what);
  }
  return r;
}

std::vector<CoincidentLabels> coincident_labels(const ResolvedMapping& m, const MocapClip& clip, double within_m,
                                                int max_frames) {
  const int n = clip.num_samples();
  const int k = std::min(n, std::max(1, max_frames));
  std::array<std::array<double, kNumLabels>, kNumLabels> max_d{};
  for (int s = 0; s < k; ++s) {
    const int i = k > 1 ? static_cast<int>((static_cast<int64_t>(s) * (n - 1)) / (k - 1)) : 0;
    const auto p = label_points(m, clip.sample_index(i));
    for (int a = 0; a < kNumLabels; ++a)
      for (int b = a + 1; b < kNumLabels; ++b) max_d[a][b] = std::max(max_d[a][b], (p[a] - p[b]).norm());
  }
  std::vector<CoincidentLabels> out;
  if (n == 0) return out;
  for (int a = 0; a < kNumLabels; ++a)
    for (int b = a + 1; b < kNumLabels; ++b)
      if (max_d[a][b] <= within_m) out.push_back({static_cast<Label>(a), static_cast<Label>(b), max_d[a][b], k});
  return out;
}

std::array<Vec3, kNumLabels> label_points(const ResolvedMapping& m, const std::vector<Rigid3>& world_from_point) {
  std::array<Vec3, kNumLabels> out;
  for (int l = 0; l < kNumLabels; ++l) out[l] = source_point(m.labels[l], world_from_point);
  return out;
}

std::array<std::optional<Vec3>, kMappingBodyJoints.size()> body_joint_points(const ResolvedMapping& m,
                                                                             const std::vector<Rigid3>& world_from_point) {
  std::array<std::optional<Vec3>, kMappingBodyJoints.size()> out;
  for (size_t k = 0; k < kMappingBodyJoints.size(); ++k)
    if (m.body_joints[k]) out[k] = source_point(*m.body_joints[k], world_from_point);
  return out;
}

}  // namespace egocap::annotate
