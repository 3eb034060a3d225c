#pragma once
// The head rig's fixed geometry (schemas/rig.schema.json): where the board and
// each fisheye camera sit in the rig frame. The rig frame is its own frame
// (origin between the two fisheye cameras), not the board frame.
//   world_from_rig = world_from_board * board_from_rig
//   world_from_cam = world_from_rig * rig_from_camera

#include <filesystem>
#include <map>
#include <string>

#include <nlohmann/json.hpp>

#include "core/geometry.h"

namespace egocap::capture {

struct RigDefinition {
  Rigid3 rig_from_board;
  std::map<std::string, Rigid3> rig_from_camera;  ///< key: fisheye camera name

  Rigid3 board_from_rig() const { return rig_from_board.inverse(); }
};

/// Validates against the schema; InputError naming the file and field.
RigDefinition rig_from_json(const nlohmann::json& j, const std::string& where);
RigDefinition load_rig(const std::filesystem::path& path);
nlohmann::json rig_to_json(const RigDefinition& rig);
void save_rig(const RigDefinition& rig, const std::filesystem::path& path);

}  // namespace egocap::capture
