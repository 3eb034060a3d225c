#include "annotate/register_mocap.h"

#include <map>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "annotate/mapping.h"
#include "annotate/mocap.h"
#include "annotate/sequence_mocap.h"

namespace egocap::annotate {

nlohmann::json RegisterMocapOptions::to_json() const {
  return {{"mapping", mapping}, {"units", units}, {"registration", registration.to_json()}};
}

std::string RegisterMocapSummary::brief() const {
  std::string text = fmt::format("register-mocap: {} sequences registered ({} without mocap)", sequences.size(),
                                 sequences_skipped);
  for (const auto& s : sequences) text += fmt::format("\n  {}: {}", s.name, s.result.brief());
  return text;
}

RegisterMocapSummary run_register_mocap(storage::Store& store, const RegisterMocapOptions& options) {
  options.registration.validate("register-mocap options");
  RegisterMocapSummary summary;
  const MocapMapping mapping = load_mapping(options.mapping);
  const std::vector<SequenceMocap> work =
      sequences_with_mocap(store, options.session, options.sequence, "register-mocap", &summary.sequences_skipped);
  for (const auto& w : work) {
    const std::string where = fmt::format("{}: sequence '{}'", store.path().string(), w.sequence.row.name);
    std::map<int64_t, double> time_of_frame;
    for (const auto& f : store.frames(w.sequence.id)) time_of_frame[f.id.value] = f.row.timestamp_s;
    std::vector<RigSample> rig;
    for (const auto& p : store.rig_poses(w.sequence.id))
      if (p.status == storage::RigPoseStatus::kOk && p.world_from_rig && time_of_frame.count(p.frame.value))
        rig.push_back({time_of_frame.at(p.frame.value), *p.world_from_rig});
    MocapReadOptions mo;
    mo.format = w.mocap_format;
    mo.units = options.units;
    const MocapClip clip = load_mocap(w.mocap_file, mo);
    const ResolvedMapping resolved = resolve_mapping(mapping, clip);
    const MocapHeadTrack head = mocap_head_track(clip, resolved);
    const MocapRegistrationResult result = register_mocap(rig, head, options.registration, where);
    for (const auto& warning : result.warnings) spdlog::warn("register-mocap: {}: {}", where, warning);
    storage::MocapRegistrationRow row;
    row.sequence = w.sequence.id;
    row.offset_s = result.offset_s;
    row.world_from_mocap = result.world_from_mocap;
    row.scale = result.scale;
    row.sigma_offset_s = result.sigma_offset_s;
    row.sigma_rotation_rad = result.sigma_rotation_rad;
    row.sigma_translation_m = result.sigma_translation_m;
    row.rms_m = result.rms_m;
    row.samples_used = result.samples_used;
    row.mocap_source = w.mocap_file_in_manifest;
    row.result = result.to_json();
    row.settings = options.to_json();
    store.upsert_mocap_registration(row);
    summary.sequences.push_back({w.session_name + "/" + w.sequence.row.name, result});
  }
  return summary;
}

}  // namespace egocap::annotate
