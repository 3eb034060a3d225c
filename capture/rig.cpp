#include "capture/rig.h"

#include "core/camera_io.h"
#include "core/json_io.h"

namespace egocap::capture {
using nlohmann::json;

RigDefinition rig_from_json(const json& j, const std::string& where) {
  validate_json(j, "rig", where);
  RigDefinition rig;
  rig.rig_from_board = rigid_from_json(j.at("rig_from_board"), where + ": field /rig_from_board");
  if (j.contains("cameras"))
    for (size_t i = 0; i < j["cameras"].size(); ++i) {
      const json& c = j["cameras"][i];
      rig.rig_from_camera[c.at("name").get<std::string>()] =
          rigid_from_json(c.at("rig_from_camera"), where + ": field /cameras/" + std::to_string(i) + "/rig_from_camera");
    }
  return rig;
}

RigDefinition load_rig(const std::filesystem::path& path) { return rig_from_json(read_json_file(path), path.string()); }

json rig_to_json(const RigDefinition& rig) {
  json j = {{"format", "egocap-rig"}, {"version", 1}, {"rig_from_board", rigid_to_json(rig.rig_from_board)}};
  j["cameras"] = json::array();
  for (const auto& [name, t] : rig.rig_from_camera)
    j["cameras"].push_back({{"name", name}, {"rig_from_camera", rigid_to_json(t)}});
  return j;
}

void save_rig(const RigDefinition& rig, const std::filesystem::path& path) {
  const json j = rig_to_json(rig);
  validate_json(j, "rig", path.string());
  write_json_file(path, j);
}

}  // namespace egocap::capture
