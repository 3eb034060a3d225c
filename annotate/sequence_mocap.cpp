#include "annotate/sequence_mocap.h"

#include <spdlog/spdlog.h>

namespace egocap::annotate {

std::vector<SequenceMocap> sequences_with_mocap(const storage::Store& store, const std::optional<std::string>& session,
                                                const std::optional<std::string>& sequence, const std::string& stage,
                                                int* without_mocap) {
  std::vector<SequenceMocap> out;
  for (const auto& s : store.sessions()) {
    if (session && s.row.name != *session) continue;
    const auto& manifest = s.row.manifest;
    for (const auto& q : store.sequences(s.id)) {
      if (sequence && q.row.name != *sequence) continue;
      if (q.row.kind != storage::SequenceKind::kCapture) continue;
      const nlohmann::json* mj = nullptr;
      if (manifest.contains("sequences"))
        for (const auto& js : manifest.at("sequences"))
          if (js.value("name", "") == q.row.name && js.contains("mocap")) mj = &js.at("mocap");
      if (!mj) {
        spdlog::info("{}: {}/{} has no mocap, skipped", stage, s.row.name, q.row.name);
        if (without_mocap) ++*without_mocap;
        continue;
      }
      SequenceMocap w;
      w.session = s.id;
      w.session_name = s.row.name;
      w.sequence = q;
      w.mocap_file_in_manifest = mj->at("file").get<std::string>();
      w.mocap_file = std::filesystem::path(s.row.root_path) / w.mocap_file_in_manifest;
      w.mocap_format = mj->value("format", "auto");
      out.push_back(std::move(w));
    }
  }
  return out;
}

}  // namespace egocap::annotate
