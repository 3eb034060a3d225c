#include "annotate/mapping.h"

#include <algorithm>

#include "core/error.h"
#include "core/json_io.h"

namespace egocap::annotate {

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
    const auto& e = labels.at(key);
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
    m.labels[l] = s;
  }
  return m;
}

nlohmann::json mapping_to_json(const MocapMapping& m) {
  nlohmann::json labels = nlohmann::json::object();
  for (int l = 0; l < kNumLabels; ++l) {
    const LabelSource& s = m.labels[l];
    nlohmann::json e;
    if (s.kind == LabelSource::Kind::kBetween) {
      e = {{"from", s.a}, {"toward", s.b}, {"fraction", s.fraction}};
    } else {
      e = {{"point", s.a}};
      if (s.kind == LabelSource::Kind::kOffset) e["offset_m"] = {s.offset_m.x(), s.offset_m.y(), s.offset_m.z()};
    }
    labels[std::string(kLabelNames[l])] = e;
  }
  return {{"format", "egocap-mocap-mapping"}, {"version", 1}, {"name", m.name}, {"labels", labels}};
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
  auto need = [&](const std::string& name, int label) {
    const int i = clip.find(name);
    if (i < 0) {
      std::string hint;
      const auto& names = clip.point_names();
      for (size_t k = 0; k < names.size() && k < 60; ++k) hint += (k ? ", " : "") + names[k];
      throw_input_error(m.source, "label '{}' uses '{}', which {} does not have (its points: {})", kLabelNames[label],
                        name, clip.source(), hint);
    }
    return i;
  };
  for (int l = 0; l < kNumLabels; ++l) {
    const LabelSource& s = m.labels[l];
    ResolvedMapping::Entry e;
    e.kind = s.kind;
    e.a = need(s.a, l);
    if (s.kind == LabelSource::Kind::kBetween) {
      e.b = need(s.b, l);
      e.fraction = s.fraction;
    }
    if (s.kind == LabelSource::Kind::kOffset) {
      if (!clip.has_orientations())
        throw_input_error(m.source, "label '{}' is an offset in '{}''s frame, but {} has positions only (no joint frames)",
                          kLabelNames[l], s.a, clip.source());
      e.offset_m = s.offset_m;
    }
    r.labels[l] = e;
  }
  return r;
}

std::array<Vec3, kNumLabels> label_points(const ResolvedMapping& m, const std::vector<Rigid3>& world_from_point) {
  std::array<Vec3, kNumLabels> out;
  for (int l = 0; l < kNumLabels; ++l) {
    const auto& e = m.labels[l];
    switch (e.kind) {
      case LabelSource::Kind::kPoint:
        out[l] = world_from_point[e.a].translation;
        break;
      case LabelSource::Kind::kBetween:
        out[l] = (1 - e.fraction) * world_from_point[e.a].translation + e.fraction * world_from_point[e.b].translation;
        break;
      case LabelSource::Kind::kOffset:
        out[l] = world_from_point[e.a] * e.offset_m;
        break;
    }
  }
  return out;
}

}  // namespace egocap::annotate
