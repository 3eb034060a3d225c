#pragma once
// The capture sequences of a store that have mocap, with the mocap file their
// session's manifest names ("sequences": [{"name", "mocap": {"file", "format"}}],
// the file relative to the session root). annotate and register-mocap read
// the same sequences the same way.

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "storage/store.h"

namespace egocap::annotate {

struct SequenceMocap {
  storage::SessionId session;
  std::string session_name;
  storage::Stored<storage::SequenceId, storage::SequenceRow> sequence;
  std::filesystem::path mocap_file;   ///< absolute or relative to the working folder, as the root makes it
  std::string mocap_file_in_manifest; ///< as the manifest names it
  std::string mocap_format = "auto";  ///< "bvh", "csv" or "auto"
};

/// The capture sequences with mocap, in store order, optionally only those of
/// one session and/or one sequence name. Each capture sequence without mocap
/// is logged (info, `stage` in the line) and counted in `without_mocap`.
std::vector<SequenceMocap> sequences_with_mocap(const storage::Store& store, const std::optional<std::string>& session,
                                                const std::optional<std::string>& sequence, const std::string& stage,
                                                int* without_mocap);

}  // namespace egocap::annotate
