// The label store: typed reads and writes of every table, and the streaming
// label reader. Connection, migrations and transactions are in store.cpp.

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

#include <fmt/format.h>

#include "core/error.h"
#include "storage/sqlite_util.h"
#include "storage/store.h"
#include "storage/store_impl.h"

namespace egocap::storage {

using detail::Stmt;
using nlohmann::json;

namespace {

// Rigid3 as the workbench's JSON form (same keys as core rigid_to_json).
json rigid_to_json_text(const Rigid3& t) {
  const auto& q = t.rotation;
  return json{{"rotation_wxyz", {q.w(), q.x(), q.y(), q.z()}},
              {"translation_m", {t.translation.x(), t.translation.y(), t.translation.z()}}};
}

Rigid3 rigid_from_json_text(const std::string& text, const std::string& where) {
  json j;
  try {
    j = json::parse(text);
    const auto& q = j.at("rotation_wxyz");
    const auto& t = j.at("translation_m");
    if (q.size() != 4 || t.size() != 3) throw std::runtime_error("wrong array sizes");
    return Rigid3(Eigen::Quaterniond(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(), q[3].get<double>()),
                  Vec3(t[0].get<double>(), t[1].get<double>(), t[2].get<double>()));
  } catch (const std::exception& e) {
    throw_input_error(where, "expected {{\"rotation_wxyz\": [4 numbers], \"translation_m\": [3 numbers]}} ({})",
                      e.what());
  }
}

json parse_json_column(const std::string& text, const std::string& where) {
  try {
    return json::parse(text);
  } catch (const std::exception& e) {
    throw_input_error(where, "stored JSON is invalid: {}", e.what());
  }
}

bool valid_label(Label l) { return static_cast<int>(l) >= 0 && static_cast<int>(l) < kNumLabels; }
bool valid_visibility(Visibility v) { return static_cast<int>(v) >= 0 && static_cast<int>(v) <= 2; }

/// Steps an INSERT ... RETURNING id and returns the id.
int64_t returning_id(Stmt& s) {
  if (!s.step()) throw JobError(s.where() + ": RETURNING gave no row");
  const int64_t id = s.col_int64(0);
  s.reset();
  return id;
}

/// Runs `body` inside the store's open transaction or a new one committed at the end.
template <typename F>
void run_in_transaction(Store& store, F&& body) {
  Transaction tx = store.transaction();
  body();
  tx.commit();
}

}  // namespace

/// Reports the first parent row that does not exist, for foreign-key
/// failures ("frame 999 does not exist"); empty if all exist.
static std::string missing_parent(detail::StoreState& impl, sqlite3* db,
                                  std::initializer_list<std::pair<const char*, int64_t>> parents) {
  for (const auto& [table, id] : parents) {
    auto s = impl.stmt(db, fmt::format("SELECT 1 FROM {} WHERE id = ?1", table), "checking parents");
    s.bind(1, id);
    if (!s.step()) {
      std::string singular(table);
      if (!singular.empty() && singular.back() == 's') singular.pop_back();
      return fmt::format("{} {} does not exist", singular, id);
    }
  }
  return {};
}

/// Rethrows a failed row write with the row's description and, for foreign
/// key failures, which parent is missing.
[[noreturn]] static void rethrow_row(const InputError& e, const std::string& row, const std::string& missing) {
  throw InputError(fmt::format("{} ({}{}{})", e.what(), row, missing.empty() ? "" : ": ", missing));
}

// ---------------------------------------------------------------------------
// sessions

SessionId Store::upsert_session(const SessionRow& row) {
  auto s = impl_->stmt(db_,
                       "INSERT INTO sessions(name, root_path, manifest_json) VALUES (?1, ?2, ?3) "
                       "ON CONFLICT(name) DO UPDATE SET root_path = excluded.root_path, "
                       "manifest_json = excluded.manifest_json RETURNING id",
                       "writing session '" + row.name + "'");
  s.bind(1, row.name);
  s.bind(2, row.root_path);
  s.bind(3, row.manifest.is_null() ? std::string("{}") : row.manifest.dump());
  return SessionId{returning_id(s)};
}

std::optional<SessionId> Store::find_session(const std::string& name) const {
  auto s = impl_->stmt(db_, "SELECT id FROM sessions WHERE name = ?1", "finding session");
  s.bind(1, name);
  if (!s.step()) return std::nullopt;
  return SessionId{s.col_int64(0)};
}

SessionRow Store::get_session(SessionId id) const {
  auto s = impl_->stmt(db_, "SELECT name, root_path, manifest_json FROM sessions WHERE id = ?1", "reading session");
  s.bind(1, id.value);
  if (!s.step()) throw_input_error(impl_->db_name, "no session with id {}", id.value);
  return {s.col_text(0), s.col_text(1), parse_json_column(s.col_text(2), impl_->db_name + ": sessions.manifest_json")};
}

std::vector<Stored<SessionId, SessionRow>> Store::sessions() const {
  std::vector<Stored<SessionId, SessionRow>> out;
  auto s = impl_->stmt(db_, "SELECT id, name, root_path, manifest_json FROM sessions ORDER BY name", "listing sessions");
  while (s.step())
    out.push_back({SessionId{s.col_int64(0)},
                   {s.col_text(1), s.col_text(2),
                    parse_json_column(s.col_text(3), impl_->db_name + ": sessions.manifest_json")}});
  return out;
}

// ---------------------------------------------------------------------------
// subjects

SubjectId Store::upsert_subject(const SubjectRow& row) {
  auto s = impl_->stmt(db_,
                       "INSERT INTO subjects(session_id, name, split) VALUES (?1, ?2, ?3) "
                       "ON CONFLICT(session_id, name) DO UPDATE SET split = excluded.split RETURNING id",
                       "writing subject '" + row.name + "'");
  s.bind(1, row.session.value);
  s.bind(2, row.name);
  s.bind(3, to_string(row.split));
  try {
    return SubjectId{returning_id(s)};
  } catch (const InputError& e) {
    rethrow_row(e, "subject '" + row.name + "'", missing_parent(*impl_, db_, {{"sessions", row.session.value}}));
  }
}

std::optional<SubjectId> Store::find_subject(SessionId session, const std::string& name) const {
  auto s = impl_->stmt(db_, "SELECT id FROM subjects WHERE session_id = ?1 AND name = ?2", "finding subject");
  s.bind(1, session.value);
  s.bind(2, name);
  if (!s.step()) return std::nullopt;
  return SubjectId{s.col_int64(0)};
}

std::vector<Stored<SubjectId, SubjectRow>> Store::subjects(SessionId session) const {
  std::vector<Stored<SubjectId, SubjectRow>> out;
  auto s = impl_->stmt(db_, "SELECT id, name, split FROM subjects WHERE session_id = ?1 ORDER BY name",
                       "listing subjects");
  s.bind(1, session.value);
  while (s.step())
    out.push_back({SubjectId{s.col_int64(0)},
                   {session, s.col_text(1), split_from_string(s.col_text(2), impl_->db_name + ": subjects.split")}});
  return out;
}

// ---------------------------------------------------------------------------
// cameras

CameraId Store::upsert_camera(const CameraRow& row) {
  const std::string what = "camera '" + row.name + "'";
  if (row.kind == CameraKind::kStatic && row.rig_from_camera)
    throw_input_error(impl_->db_name, "{}: a static camera has cam_from_world, not rig_from_camera", what);
  if (row.kind == CameraKind::kFisheye && row.cam_from_world)
    throw_input_error(impl_->db_name, "{}: a fisheye camera has rig_from_camera, not cam_from_world", what);
  auto s = impl_->stmt(db_,
                       "INSERT INTO cameras(session_id, name, kind, model_json, cam_from_world_json, "
                       "rig_from_camera_json) VALUES (?1, ?2, ?3, ?4, ?5, ?6) "
                       "ON CONFLICT(session_id, name) DO UPDATE SET kind = excluded.kind, "
                       "model_json = excluded.model_json, cam_from_world_json = excluded.cam_from_world_json, "
                       "rig_from_camera_json = excluded.rig_from_camera_json RETURNING id",
                       "writing " + what);
  s.bind(1, row.session.value);
  s.bind(2, row.name);
  s.bind(3, to_string(row.kind));
  s.bind(4, row.model.is_null() ? std::string("{}") : row.model.dump());
  if (row.cam_from_world) s.bind(5, rigid_to_json_text(*row.cam_from_world).dump()); else s.bind_null(5);
  if (row.rig_from_camera) s.bind(6, rigid_to_json_text(*row.rig_from_camera).dump()); else s.bind_null(6);
  try {
    return CameraId{returning_id(s)};
  } catch (const InputError& e) {
    rethrow_row(e, what, missing_parent(*impl_, db_, {{"sessions", row.session.value}}));
  }
}

std::optional<CameraId> Store::find_camera(SessionId session, const std::string& name) const {
  auto s = impl_->stmt(db_, "SELECT id FROM cameras WHERE session_id = ?1 AND name = ?2", "finding camera");
  s.bind(1, session.value);
  s.bind(2, name);
  if (!s.step()) return std::nullopt;
  return CameraId{s.col_int64(0)};
}

namespace {
constexpr const char* kCameraColumns =
    "id, session_id, name, kind, model_json, cam_from_world_json, rig_from_camera_json";

CameraRow camera_from_stmt(const Stmt& s, const std::string& db_name) {
  CameraRow r;
  r.session = SessionId{s.col_int64(1)};
  r.name = s.col_text(2);
  const std::string where = db_name + ": camera '" + r.name + "'";
  r.kind = camera_kind_from_string(s.col_text(3), where + " kind");
  r.model = parse_json_column(s.col_text(4), where + " model_json");
  if (!s.col_is_null(5)) r.cam_from_world = rigid_from_json_text(s.col_text(5), where + " cam_from_world_json");
  if (!s.col_is_null(6)) r.rig_from_camera = rigid_from_json_text(s.col_text(6), where + " rig_from_camera_json");
  return r;
}
}  // namespace

CameraRow Store::get_camera(CameraId id) const {
  auto s = impl_->stmt(db_, fmt::format("SELECT {} FROM cameras WHERE id = ?1", kCameraColumns), "reading camera");
  s.bind(1, id.value);
  if (!s.step()) throw_input_error(impl_->db_name, "no camera with id {}", id.value);
  return camera_from_stmt(s, impl_->db_name);
}

std::vector<Stored<CameraId, CameraRow>> Store::cameras(SessionId session) const {
  std::vector<Stored<CameraId, CameraRow>> out;
  auto s = impl_->stmt(db_, fmt::format("SELECT {} FROM cameras WHERE session_id = ?1 ORDER BY name", kCameraColumns),
                       "listing cameras");
  s.bind(1, session.value);
  while (s.step()) out.push_back({CameraId{s.col_int64(0)}, camera_from_stmt(s, impl_->db_name)});
  return out;
}

// ---------------------------------------------------------------------------
// sequences

SequenceId Store::upsert_sequence(const SequenceRow& row) {
  const std::string what = "sequence '" + row.name + "'";
  auto s = impl_->stmt(db_,
                       "INSERT INTO sequences(session_id, subject_id, name, kind, frame_rate_hz, num_frames) "
                       "VALUES (?1, ?2, ?3, ?4, ?5, ?6) ON CONFLICT(session_id, name) DO UPDATE SET "
                       "subject_id = excluded.subject_id, kind = excluded.kind, "
                       "frame_rate_hz = excluded.frame_rate_hz, num_frames = excluded.num_frames RETURNING id",
                       "writing " + what);
  s.bind(1, row.session.value);
  if (row.subject) s.bind(2, row.subject->value); else s.bind_null(2);
  s.bind(3, row.name);
  s.bind(4, to_string(row.kind));
  s.bind(5, row.frame_rate_hz);
  s.bind(6, row.num_frames);
  try {
    return SequenceId{returning_id(s)};
  } catch (const InputError& e) {
    rethrow_row(e, fmt::format("{}, frame_rate_hz {}, num_frames {}", what, row.frame_rate_hz, row.num_frames),
                missing_parent(*impl_, db_,
                               {{"sessions", row.session.value}, {"subjects", row.subject ? row.subject->value : 0}}));
  }
}

std::optional<SequenceId> Store::find_sequence(SessionId session, const std::string& name) const {
  auto s = impl_->stmt(db_, "SELECT id FROM sequences WHERE session_id = ?1 AND name = ?2", "finding sequence");
  s.bind(1, session.value);
  s.bind(2, name);
  if (!s.step()) return std::nullopt;
  return SequenceId{s.col_int64(0)};
}

namespace {
constexpr const char* kSequenceColumns = "id, session_id, subject_id, name, kind, frame_rate_hz, num_frames";
SequenceRow sequence_from_stmt(const Stmt& s, const std::string& db_name) {
  SequenceRow r;
  r.session = SessionId{s.col_int64(1)};
  if (!s.col_is_null(2)) r.subject = SubjectId{s.col_int64(2)};
  r.name = s.col_text(3);
  r.kind = sequence_kind_from_string(s.col_text(4), db_name + ": sequence '" + r.name + "' kind");
  r.frame_rate_hz = s.col_double(5);
  r.num_frames = s.col_int64(6);
  return r;
}
}  // namespace

SequenceRow Store::get_sequence(SequenceId id) const {
  auto s = impl_->stmt(db_, fmt::format("SELECT {} FROM sequences WHERE id = ?1", kSequenceColumns),
                       "reading sequence");
  s.bind(1, id.value);
  if (!s.step()) throw_input_error(impl_->db_name, "no sequence with id {}", id.value);
  return sequence_from_stmt(s, impl_->db_name);
}

std::vector<Stored<SequenceId, SequenceRow>> Store::sequences(SessionId session) const {
  std::vector<Stored<SequenceId, SequenceRow>> out;
  auto s = impl_->stmt(db_,
                       fmt::format("SELECT {} FROM sequences WHERE session_id = ?1 ORDER BY name", kSequenceColumns),
                       "listing sequences");
  s.bind(1, session.value);
  while (s.step()) out.push_back({SequenceId{s.col_int64(0)}, sequence_from_stmt(s, impl_->db_name)});
  return out;
}

// ---------------------------------------------------------------------------
// frames and frame images

std::vector<FrameId> Store::upsert_frames(std::span<const FrameRow> rows) {
  std::vector<FrameId> ids;
  ids.reserve(rows.size());
  run_in_transaction(*this, [&] {
    auto s = impl_->stmt(db_,
                         "INSERT INTO frames(sequence_id, frame_index, timestamp_s) VALUES (?1, ?2, ?3) "
                         "ON CONFLICT(sequence_id, frame_index) DO UPDATE SET timestamp_s = excluded.timestamp_s "
                         "RETURNING id",
                         "writing frames");
    for (size_t i = 0; i < rows.size(); ++i) {
      const FrameRow& r = rows[i];
      s.bind(1, r.sequence.value);
      s.bind(2, r.index);
      s.bind(3, r.timestamp_s);
      try {
        ids.emplace_back(returning_id(s));
      } catch (const InputError& e) {
        rethrow_row(e, fmt::format("row {}: sequence {}, index {}, timestamp_s {}", i, r.sequence.value, r.index,
                                   r.timestamp_s),
                    missing_parent(*impl_, db_, {{"sequences", r.sequence.value}}));
      }
    }
  });
  return ids;
}

std::optional<FrameId> Store::find_frame(SequenceId sequence, int64_t index) const {
  auto s = impl_->stmt(db_, "SELECT id FROM frames WHERE sequence_id = ?1 AND frame_index = ?2", "finding frame");
  s.bind(1, sequence.value);
  s.bind(2, index);
  if (!s.step()) return std::nullopt;
  return FrameId{s.col_int64(0)};
}

std::vector<Stored<FrameId, FrameRow>> Store::frames(SequenceId sequence) const {
  std::vector<Stored<FrameId, FrameRow>> out;
  auto s = impl_->stmt(db_,
                       "SELECT id, frame_index, timestamp_s FROM frames WHERE sequence_id = ?1 ORDER BY frame_index",
                       "listing frames");
  s.bind(1, sequence.value);
  while (s.step()) out.push_back({FrameId{s.col_int64(0)}, {sequence, s.col_int64(1), s.col_double(2)}});
  return out;
}

void Store::upsert_frame_images(std::span<const FrameImageRow> rows) {
  run_in_transaction(*this, [&] {
    auto s = impl_->stmt(db_,
                         "INSERT OR REPLACE INTO frame_images(frame_id, camera_id, image_path, status) "
                         "VALUES (?1, ?2, ?3, ?4)",
                         "writing frame images");
    for (size_t i = 0; i < rows.size(); ++i) {
      const FrameImageRow& r = rows[i];
      s.bind(1, r.frame.value);
      s.bind(2, r.camera.value);
      s.bind(3, r.image_path);
      s.bind(4, to_string(r.status));
      try {
        s.run();
      } catch (const InputError& e) {
        rethrow_row(e, fmt::format("row {}: frame {}, camera {}, '{}'", i, r.frame.value, r.camera.value, r.image_path),
                    missing_parent(*impl_, db_, {{"frames", r.frame.value}, {"cameras", r.camera.value}}));
      }
    }
  });
}

std::vector<FrameImageRow> Store::frame_images(FrameId frame) const {
  std::vector<FrameImageRow> out;
  auto s = impl_->stmt(db_,
                       "SELECT camera_id, image_path, status FROM frame_images WHERE frame_id = ?1 ORDER BY camera_id",
                       "reading frame images");
  s.bind(1, frame.value);
  while (s.step())
    out.push_back({frame, CameraId{s.col_int64(0)}, s.col_text(1),
                   image_status_from_string(s.col_text(2), impl_->db_name + ": frame_images.status")});
  return out;
}

std::optional<ImageCheckRow> Store::image_check(FrameId frame, CameraId camera) const {
  auto s = impl_->stmt(db_,
                       schema_version_ >= 3  // the size and message columns (0003_frame_image_checks.sql)
                           ? "SELECT status, ifnull(width_px, 0), ifnull(height_px, 0), message FROM frame_images "
                             "WHERE frame_id = ?1 AND camera_id = ?2"
                           : "SELECT status, 0, 0, '' FROM frame_images WHERE frame_id = ?1 AND camera_id = ?2",
                       "reading an image check");
  s.bind(1, frame.value);
  s.bind(2, camera.value);
  if (!s.step()) return std::nullopt;
  return ImageCheckRow{frame, camera, image_status_from_string(s.col_text(0), impl_->db_name + ": frame_images.status"),
                       s.col_int(1), s.col_int(2), s.col_text(3)};
}

int64_t Store::record_image_checks(std::span<const ImageCheckRow> checks) {
  if (checks.empty()) return 0;
  if (schema_version_ < 3)
    throw JobError(fmt::format("{}: schema version {} cannot record image checks (needs 3); run `egocap db migrate "
                               "--db {}`",
                               impl_->db_name, schema_version_, impl_->db_name));
  int64_t changed = 0;
  run_in_transaction(*this, [&] {
    auto s = impl_->stmt(db_,
                         "UPDATE frame_images SET status = ?3, width_px = ?4, height_px = ?5, message = ?6 "
                         "WHERE frame_id = ?1 AND camera_id = ?2 AND status = 'ok' "
                         "AND (?3 <> 'ok' OR width_px IS NULL)",
                         "recording image checks");
    for (const ImageCheckRow& c : checks) {
      const bool ok = c.status == ImageStatus::kOk;
      if (ok && (c.width_px <= 0 || c.height_px <= 0))
        throw_input_error(impl_->db_name, "image check of frame {}, camera {}: a readable image needs its size, got {}x{}",
                          c.frame.value, c.camera.value, c.width_px, c.height_px);
      s.bind(1, c.frame.value);
      s.bind(2, c.camera.value);
      s.bind(3, to_string(c.status));
      if (ok) {
        s.bind(4, c.width_px);
        s.bind(5, c.height_px);
      } else {
        s.bind_null(4);
        s.bind_null(5);
      }
      s.bind(6, ok ? std::string() : c.message);
      s.run();
      changed += sqlite3_changes(db_);
    }
  });
  return changed;
}

// ---------------------------------------------------------------------------
// rig poses

void Store::upsert_rig_poses(std::span<const RigPoseRow> rows) {
  run_in_transaction(*this, [&] {
    auto s = impl_->stmt(db_,
                         "INSERT OR REPLACE INTO rig_poses(frame_id, qw, qx, qy, qz, tx_m, ty_m, tz_m, status, "
                         "num_views, num_corners, rms_px, sigma_rotation_rad, sigma_translation_m, covariance) "
                         "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15)",
                         "writing rig poses");
    for (size_t i = 0; i < rows.size(); ++i) {
      const RigPoseRow& r = rows[i];
      const std::string row = fmt::format("row {}: frame {}, status {}", i, r.frame.value, to_string(r.status));
      if ((r.status == RigPoseStatus::kMissing) != !r.world_from_rig.has_value())
        throw_input_error(impl_->db_name, "writing rig poses: {}: world_from_rig must be empty exactly when the "
                          "status is 'missing'", row);
      if (r.world_from_rig) {
        const auto& q = r.world_from_rig->rotation;
        const auto& t = r.world_from_rig->translation;
        if (std::abs(q.squaredNorm() - 1.0) > 1e-9 || !t.allFinite())
          throw_input_error(impl_->db_name, "writing rig poses: {}: expected a unit quaternion and a finite "
                            "translation (|q|^2 = {})", row, q.squaredNorm());
        s.bind(2, q.w());
        s.bind(3, q.x());
        s.bind(4, q.y());
        s.bind(5, q.z());
        s.bind(6, t.x());
        s.bind(7, t.y());
        s.bind(8, t.z());
      }
      s.bind(1, r.frame.value);
      s.bind(9, to_string(r.status));
      s.bind(10, r.num_views);
      s.bind(11, r.num_corners);
      s.bind(12, r.rms_px);
      s.bind(13, r.sigma_rotation_rad);
      s.bind(14, r.sigma_translation_m);
      if (r.covariance) {
        const Eigen::Matrix<double, 6, 6, Eigen::RowMajor> rm = *r.covariance;
        s.bind_blob(15, rm.data(), static_cast<int>(sizeof(double) * 36));
      } else {
        s.bind_null(15);
      }
      try {
        s.run();
      } catch (const InputError& e) {
        rethrow_row(e, row, missing_parent(*impl_, db_, {{"frames", r.frame.value}}));
      }
      sqlite3_clear_bindings(s.get());
    }
  });
}

namespace {
constexpr const char* kRigPoseColumns =
    "p.frame_id, p.qw, p.qx, p.qy, p.qz, p.tx_m, p.ty_m, p.tz_m, p.status, p.num_views, p.num_corners, p.rms_px, "
    "p.sigma_rotation_rad, p.sigma_translation_m, p.covariance";

RigPoseRow rig_pose_from_stmt(const Stmt& s, const std::string& db_name) {
  RigPoseRow r;
  r.frame = FrameId{s.col_int64(0)};
  if (!s.col_is_null(1))
    r.world_from_rig = Rigid3(Eigen::Quaterniond(s.col_double(1), s.col_double(2), s.col_double(3), s.col_double(4)),
                              Vec3(s.col_double(5), s.col_double(6), s.col_double(7)));
  r.status = rig_pose_status_from_string(s.col_text(8), db_name + ": rig_poses.status");
  r.num_views = s.col_int(9);
  r.num_corners = s.col_int(10);
  r.rms_px = s.col_double(11);
  r.sigma_rotation_rad = s.col_double(12);
  r.sigma_translation_m = s.col_double(13);
  if (!s.col_is_null(14)) {
    if (sqlite3_column_bytes(s.get(), 14) != static_cast<int>(sizeof(double) * 36))
      throw_input_error(db_name, "rig_poses.covariance of frame {}: expected 36 doubles", r.frame.value);
    Eigen::Matrix<double, 6, 6, Eigen::RowMajor> rm;
    std::memcpy(rm.data(), sqlite3_column_blob(s.get(), 14), sizeof(double) * 36);
    r.covariance = rm;
  }
  return r;
}
}  // namespace

std::optional<RigPoseRow> Store::rig_pose(FrameId frame) const {
  auto s = impl_->stmt(db_, fmt::format("SELECT {} FROM rig_poses p WHERE p.frame_id = ?1", kRigPoseColumns),
                       "reading rig pose");
  s.bind(1, frame.value);
  if (!s.step()) return std::nullopt;
  return rig_pose_from_stmt(s, impl_->db_name);
}

std::vector<RigPoseRow> Store::rig_poses(SequenceId sequence) const {
  std::vector<RigPoseRow> out;
  auto s = impl_->stmt(db_,
                       fmt::format("SELECT {} FROM frames f JOIN rig_poses p ON p.frame_id = f.id "
                                   "WHERE f.sequence_id = ?1 ORDER BY f.frame_index",
                                   kRigPoseColumns),
                       "reading rig poses");
  s.bind(1, sequence.value);
  while (s.step()) out.push_back(rig_pose_from_stmt(s, impl_->db_name));
  return out;
}

// ---------------------------------------------------------------------------
// mocap registrations

void Store::upsert_mocap_registration(const MocapRegistrationRow& r) {
  if (schema_version_ < 5)
    throw JobError(fmt::format("{}: schema version {} cannot store a mocap registration (needs 5); run `egocap db "
                               "migrate --db {}`",
                               impl_->db_name, schema_version_, impl_->db_name));
  const auto& q = r.world_from_mocap.rotation;
  const auto& t = r.world_from_mocap.translation;
  if (!std::isfinite(r.offset_s) || !t.allFinite() || !(std::abs(q.squaredNorm() - 1.0) < 1e-9) || !(r.scale > 0) ||
      !std::isfinite(r.scale) || !(r.rms_m >= 0) || r.samples_used <= 0 || r.mocap_source.empty())
    throw_input_error(impl_->db_name,
                      "writing the mocap registration of sequence {}: expected a finite offset, a unit rotation, a "
                      "finite translation, a positive scale, an RMS >= 0, frames used > 0 and the mocap's source",
                      r.sequence.value);
  run_in_transaction(*this, [&] {
    auto s = impl_->stmt(db_,
                         "INSERT OR REPLACE INTO mocap_registrations(sequence_id, offset_s, qw, qx, qy, qz, tx_m, ty_m, "
                         "tz_m, scale, sigma_offset_s, sigma_rotation_rad, sigma_translation_m, rms_m, samples_used, "
                         "mocap_source, result_json, settings_json) "
                         "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18)",
                         "writing the mocap registration");
    s.bind(1, r.sequence.value);
    s.bind(2, r.offset_s);
    s.bind(3, q.w());
    s.bind(4, q.x());
    s.bind(5, q.y());
    s.bind(6, q.z());
    s.bind(7, t.x());
    s.bind(8, t.y());
    s.bind(9, t.z());
    s.bind(10, r.scale);
    s.bind(11, r.sigma_offset_s);
    s.bind(12, r.sigma_rotation_rad);
    s.bind(13, r.sigma_translation_m);
    s.bind(14, r.rms_m);
    s.bind(15, static_cast<int64_t>(r.samples_used));
    s.bind(16, r.mocap_source);
    s.bind(17, r.result.dump());
    s.bind(18, r.settings.dump());
    s.run();
  });
}

std::optional<MocapRegistrationRow> Store::mocap_registration(SequenceId sequence) const {
  if (schema_version_ < 5) return std::nullopt;
  auto s = impl_->stmt(db_,
                       "SELECT offset_s, qw, qx, qy, qz, tx_m, ty_m, tz_m, scale, sigma_offset_s, sigma_rotation_rad, "
                       "sigma_translation_m, rms_m, samples_used, mocap_source, result_json, settings_json "
                       "FROM mocap_registrations WHERE sequence_id = ?1",
                       "reading the mocap registration");
  s.bind(1, sequence.value);
  if (!s.step()) return std::nullopt;
  const std::string where = fmt::format("{}: mocap_registrations sequence {}", impl_->db_name, sequence.value);
  MocapRegistrationRow r;
  r.sequence = sequence;
  r.offset_s = s.col_double(0);
  const Eigen::Quaterniond q(s.col_double(1), s.col_double(2), s.col_double(3), s.col_double(4));
  const Vec3 t(s.col_double(5), s.col_double(6), s.col_double(7));
  r.scale = s.col_double(8);
  // The table's CHECKs hold a unit quaternion and a positive scale, not
  // finite numbers: a store another tool wrote may hold NULL there.
  if (!std::isfinite(r.offset_s) || !t.allFinite() || !std::isfinite(q.squaredNorm()) || !(r.scale > 0))
    throw_input_error(where, "expected a finite offset, rotation, translation and a positive scale");
  r.world_from_mocap = Rigid3(q, t);
  r.sigma_offset_s = s.col_double(9);
  r.sigma_rotation_rad = s.col_double(10);
  r.sigma_translation_m = s.col_double(11);
  r.rms_m = s.col_double(12);
  r.samples_used = s.col_int(13);
  r.mocap_source = s.col_text(14);
  r.result = parse_json_column(s.col_text(15), where + " result_json");
  r.settings = parse_json_column(s.col_text(16), where + " settings_json");
  return r;
}

// ---------------------------------------------------------------------------
// body poses

void Store::upsert_body_poses(std::span<const BodyPoseRow> rows) {
  run_in_transaction(*this, [&] {
    auto s = impl_->stmt(db_,
                         "INSERT OR REPLACE INTO body_poses(frame_id, source, theta_json, qw, qx, qy, qz, tx_m, ty_m, "
                         "tz_m, energy_colour, energy_detection, energy_pose, energy_smooth, iterations, converged, "
                         "settings_json) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17)",
                         "writing body poses");
    for (size_t i = 0; i < rows.size(); ++i) {
      const BodyPoseRow& r = rows[i];
      const std::string row = fmt::format("row {}: frame {}, source '{}'", i, r.frame.value, r.source);
      bool finite = r.rig_from_head.translation.allFinite() && std::abs(r.rig_from_head.rotation.squaredNorm() - 1.0) < 1e-9;
      for (double v : r.theta_rad) finite = finite && std::isfinite(v);
      for (double v : {r.energy_colour, r.energy_detection, r.energy_pose, r.energy_smooth}) finite = finite && std::isfinite(v);
      if (!finite || r.source.empty() || r.iterations < 0)
        throw_input_error(impl_->db_name, "writing body poses: {}: expected finite parameters, energies and head "
                          "frame, a source and iterations >= 0", row);
      s.bind(1, r.frame.value);
      s.bind(2, r.source);
      s.bind(3, nlohmann::json(r.theta_rad).dump());
      const auto& q = r.rig_from_head.rotation;
      const auto& t = r.rig_from_head.translation;
      s.bind(4, q.w());
      s.bind(5, q.x());
      s.bind(6, q.y());
      s.bind(7, q.z());
      s.bind(8, t.x());
      s.bind(9, t.y());
      s.bind(10, t.z());
      s.bind(11, r.energy_colour);
      s.bind(12, r.energy_detection);
      s.bind(13, r.energy_pose);
      s.bind(14, r.energy_smooth);
      s.bind(15, r.iterations);
      s.bind(16, r.converged ? 1 : 0);
      s.bind(17, r.settings.dump());
      s.run();
    }
  });
}

std::vector<BodyPoseRow> Store::body_poses(SequenceId sequence, const std::string& source) const {
  std::vector<BodyPoseRow> out;
  auto s = impl_->stmt(db_,
                       "SELECT p.frame_id, p.theta_json, p.qw, p.qx, p.qy, p.qz, p.tx_m, p.ty_m, p.tz_m, "
                       "p.energy_colour, p.energy_detection, p.energy_pose, p.energy_smooth, p.iterations, p.converged, "
                       "p.settings_json FROM frames f JOIN body_poses p ON p.frame_id = f.id "
                       "WHERE f.sequence_id = ?1 AND p.source = ?2 ORDER BY f.frame_index",
                       "reading body poses");
  s.bind(1, sequence.value);
  s.bind(2, source);
  while (s.step()) {
    BodyPoseRow r;
    r.frame = FrameId(s.col_int64(0));
    r.source = source;
    const std::string where = fmt::format("{}: body_poses frame {} theta_json", impl_->db_name, r.frame.value);
    const json theta = parse_json_column(s.col_text(1), where);
    // The column's CHECK holds the length, not the type: a store another tool
    // wrote may hold anything there.
    if (!theta.is_array() || theta.size() != r.theta_rad.size())
      throw_input_error(where, "expected an array of {} numbers", r.theta_rad.size());
    for (std::size_t k = 0; k < r.theta_rad.size(); ++k) {
      if (!theta[k].is_number()) throw_input_error(where, "entry {}: expected a number, got {}", k, theta[k].dump());
      r.theta_rad[k] = theta[k].get<double>();
    }
    r.rig_from_head = Rigid3(Eigen::Quaterniond(s.col_double(2), s.col_double(3), s.col_double(4), s.col_double(5)),
                             Vec3(s.col_double(6), s.col_double(7), s.col_double(8)));
    r.energy_colour = s.col_double(9);
    r.energy_detection = s.col_double(10);
    r.energy_pose = s.col_double(11);
    r.energy_smooth = s.col_double(12);
    r.iterations = s.col_int(13);
    r.converged = s.col_int(14) != 0;
    r.settings = parse_json_column(s.col_text(15), impl_->db_name + ": body_poses.settings_json");
    out.push_back(std::move(r));
  }
  return out;
}

// ---------------------------------------------------------------------------
// mocap joints

void Store::upsert_mocap_joints(std::span<const MocapJointRow> rows) {
  run_in_transaction(*this, [&] {
    auto s = impl_->stmt(db_,
                         "INSERT OR REPLACE INTO mocap_joints(frame_id, source, label, x_m, y_m, z_m) "
                         "VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                         "writing mocap joints");
    for (size_t i = 0; i < rows.size(); ++i) {
      const MocapJointRow& r = rows[i];
      const std::string row = fmt::format("row {}: frame {}, label {}, source '{}'", i, r.frame.value,
                                          static_cast<int>(r.label), r.source);
      if (!valid_label(r.label) || !r.position_in_world_m.allFinite())
        throw_input_error(impl_->db_name, "writing mocap joints: {}: expected a label in 0..17 and a finite "
                          "position", row);
      s.bind(1, r.frame.value);
      s.bind(2, r.source);
      s.bind(3, static_cast<int>(r.label));
      s.bind(4, r.position_in_world_m.x());
      s.bind(5, r.position_in_world_m.y());
      s.bind(6, r.position_in_world_m.z());
      try {
        s.run();
      } catch (const InputError& e) {
        rethrow_row(e, row, missing_parent(*impl_, db_, {{"frames", r.frame.value}}));
      }
    }
  });
}

std::vector<MocapJointRow> Store::mocap_joints(FrameId frame) const {
  std::vector<MocapJointRow> out;
  auto s = impl_->stmt(db_,
                       "SELECT source, label, x_m, y_m, z_m FROM mocap_joints WHERE frame_id = ?1 "
                       "ORDER BY source, label",
                       "reading mocap joints");
  s.bind(1, frame.value);
  while (s.step())
    out.push_back({frame, static_cast<Label>(s.col_int(1)), Vec3(s.col_double(2), s.col_double(3), s.col_double(4)),
                   s.col_text(0)});
  return out;
}

// ---------------------------------------------------------------------------
// 2D labels: the hot path

namespace {

constexpr int kLabelColumns = 8;
// Rows per multi-row INSERT. 64 rows x 8 = 512 parameters, far below
// SQLITE_MAX_VARIABLE_NUMBER (32766); larger statements gained nothing (bench/store.cpp).
constexpr int kLabelRowsPerStatement = 64;

std::string label_insert_sql(int rows) {
  std::string sql =
      "INSERT OR REPLACE INTO labels_2d(frame_id, camera_id, image_camera_id, label, u_px, v_px, visibility, flags) "
      "VALUES ";
  for (int r = 0; r < rows; ++r) {
    sql += r ? ",(" : "(";
    for (int c = 0; c < kLabelColumns; ++c) sql += fmt::format("{}?{}", c ? "," : "", r * kLabelColumns + c + 1);
    sql += ")";
  }
  return sql;
}

/// Binds one label row at parameter offset `base` (0-based) without the
/// wrapper's per-call checks: the values were validated and binding an int or
/// double into a valid index cannot fail.
inline void bind_label(sqlite3_stmt* s, int base, const Label2dRow& r) {
  const int64_t image_camera = r.mirrored_from ? r.mirrored_from->value : r.camera.value;
  sqlite3_bind_int64(s, base + 1, r.frame.value);
  sqlite3_bind_int64(s, base + 2, r.camera.value);
  sqlite3_bind_int64(s, base + 3, image_camera);
  sqlite3_bind_int(s, base + 4, static_cast<int>(r.label));
  if (std::isnan(r.uv_px.x())) sqlite3_bind_null(s, base + 5); else sqlite3_bind_double(s, base + 5, r.uv_px.x());
  if (std::isnan(r.uv_px.y())) sqlite3_bind_null(s, base + 6); else sqlite3_bind_double(s, base + 6, r.uv_px.y());
  sqlite3_bind_int(s, base + 7, static_cast<int>(r.visibility));
  sqlite3_bind_int(s, base + 8, static_cast<int>(r.flags));
}

std::string describe_label(size_t i, const Label2dRow& r) {
  return fmt::format("row {}: frame {}, camera {}, label {}{}", i, r.frame.value, r.camera.value,
                     static_cast<int>(r.label),
                     r.mirrored_from ? fmt::format(", mirrored from camera {}", r.mirrored_from->value) : "");
}

}  // namespace

void Store::upsert_labels_2d(std::span<const Label2dRow> rows) {
  // Validate everything first: cheap, and the message names the row.
  for (size_t i = 0; i < rows.size(); ++i) {
    const Label2dRow& r = rows[i];
    const char* problem = nullptr;
    if (!valid_label(r.label)) problem = "label index outside 0..17";
    else if (!valid_visibility(r.visibility)) problem = "visibility outside 0..2";
    else if ((r.flags & ~label_flags::kAll) != 0) problem = "unknown flag bits";
    else if (r.mirrored_from.has_value() != ((r.flags & label_flags::kMirrored) != 0))
      problem = "mirrored_from and the kMirrored flag must go together";
    else if (r.mirrored_from && *r.mirrored_from == r.camera) problem = "a label cannot be mirrored from its own camera";
    else if (r.visibility != Visibility::kNotLabelled && !r.uv_px.allFinite())
      problem = "u/v must be finite unless visibility is 0 (not labelled)";
    if (problem) throw_input_error(impl_->db_name, "writing 2D labels: {}: {}", describe_label(i, r), problem);
  }

  static const std::string kMultiSql = label_insert_sql(kLabelRowsPerStatement);
  static const std::string kOneSql = label_insert_sql(1);
  run_in_transaction(*this, [&] {
    const std::string where = impl_->db_name + ": writing 2D labels";
    sqlite3_stmt* multi = impl_->cache.get(db_, kMultiSql, where);
    sqlite3_stmt* one = impl_->cache.get(db_, kOneSql, where);
    size_t i = 0;
    auto fail = [&](sqlite3_stmt* s, int rc, size_t first, size_t count) {
      // Keep SQLite's message before the diagnosis queries overwrite it.
      const std::string msg = sqlite3_errmsg(db_);
      sqlite3_reset(s);
      sqlite3_clear_bindings(s);
      std::string diag;
      size_t bad = first;
      for (size_t k = first; k < first + count && diag.empty(); ++k) {
        const Label2dRow& r = rows[k];
        diag = missing_parent(*impl_, db_,
                              {{"frames", r.frame.value},
                               {"cameras", r.camera.value},
                               {"cameras", r.mirrored_from ? r.mirrored_from->value : r.camera.value}});
        for (const CameraId c : {r.camera, r.mirrored_from.value_or(r.camera)}) {
          if (!diag.empty()) break;
          auto kind = impl_->stmt(db_, "SELECT kind FROM cameras WHERE id = ?1", "checking camera kind");
          kind.bind(1, c.value);
          if (kind.step() && kind.col_text(0) != "fisheye")
            diag = fmt::format("camera {} is a {} camera; 2D labels are only for fisheye cameras", c.value,
                               kind.col_text(0));
        }
        bad = k;
      }
      const int primary = rc & 0xff;
      const std::string text = fmt::format("{}: {} ({}{}{})", where, msg,
                                           diag.empty() ? fmt::format("rows {}..{}", first, first + count - 1)
                                                        : describe_label(bad, rows[bad]),
                                           diag.empty() ? "" : ": ", diag);
      if (primary == SQLITE_CONSTRAINT) throw InputError(text);
      throw JobError(text);
    };
    for (; i + kLabelRowsPerStatement <= rows.size(); i += kLabelRowsPerStatement) {
      for (int k = 0; k < kLabelRowsPerStatement; ++k) bind_label(multi, k * kLabelColumns, rows[i + k]);
      const int rc = sqlite3_step(multi);
      if (rc != SQLITE_DONE) fail(multi, rc, i, kLabelRowsPerStatement);
      sqlite3_reset(multi);
    }
    for (; i < rows.size(); ++i) {
      bind_label(one, 0, rows[i]);
      const int rc = sqlite3_step(one);
      if (rc != SQLITE_DONE) fail(one, rc, i, 1);
      sqlite3_reset(one);
    }
  });
}

std::vector<Label2dRow> Store::labels_2d(FrameId frame, CameraId camera) const {
  std::vector<Label2dRow> out;
  auto s = impl_->stmt(db_,
                       "SELECT image_camera_id, label, u_px, v_px, visibility, flags FROM labels_2d "
                       "WHERE frame_id = ?1 AND camera_id = ?2 ORDER BY image_camera_id, label",
                       "reading 2D labels");
  s.bind(1, frame.value);
  s.bind(2, camera.value);
  while (s.step()) {
    Label2dRow r;
    r.frame = frame;
    r.camera = camera;
    const CameraId image_camera{s.col_int64(0)};
    if (image_camera != camera) r.mirrored_from = image_camera;
    r.label = static_cast<Label>(s.col_int(1));
    r.uv_px = Vec2(s.col_double(2), s.col_double(3));
    r.visibility = static_cast<Visibility>(s.col_int(4));
    r.flags = static_cast<uint32_t>(s.col_int64(5));
    out.push_back(r);
  }
  return out;
}

// ---------------------------------------------------------------------------
// streaming reader

Label2dReader Store::read_labels_2d(const Label2dQuery& q) const {
  // CROSS JOIN fixes the loop order session -> sequence -> frame -> label so the
  // ORDER BY is satisfied by the indices (sessions(name), sequences(session_id,
  // name), frames(sequence_id, frame_index), the labels_2d primary key) and
  // SQLite streams rows without a sorter.
  static const char* kSql =
      "SELECT se.name, ifnull(su.name, ''), ifnull(su.split, 'train'), sq.name, f.id, f.frame_index, "
      "f.timestamp_s, l.camera_id, c.name, ic.name, ifnull(fi.image_path, ''), ifnull(fi.status, 'missing'), "
      "l.label, l.u_px, l.v_px, l.visibility, l.flags, l.image_camera_id, @SIZE@ "
      "FROM sessions se "
      "CROSS JOIN sequences sq ON sq.session_id = se.id "
      "CROSS JOIN frames f ON f.sequence_id = sq.id "
      "CROSS JOIN labels_2d l ON l.frame_id = f.id "
      "JOIN cameras c ON c.id = l.camera_id "
      "JOIN cameras ic ON ic.id = l.image_camera_id "
      "LEFT JOIN subjects su ON su.id = sq.subject_id "
      "LEFT JOIN frame_images fi ON fi.frame_id = l.frame_id AND fi.camera_id = l.image_camera_id "
      "WHERE (?1 IS NULL OR se.name = ?1) AND (?2 IS NULL OR ifnull(su.split, 'train') = ?2) "
      "AND (?3 IS NULL OR c.name = ?3) AND (?4 IS NULL OR sq.name = ?4) "
      "AND (?5 OR l.image_camera_id = l.camera_id) "
      "ORDER BY se.name, sq.name, f.frame_index, l.camera_id, l.image_camera_id, l.label";
  // The decoded image size exists from schema 3 (0003_frame_image_checks.sql).
  std::string sql = kSql;
  sql.replace(sql.find("@SIZE@"), 6,
              schema_version_ >= 3 ? "ifnull(fi.width_px, 0), ifnull(fi.height_px, 0)" : "0, 0");
  sqlite3_stmt* raw = nullptr;
  const int rc = sqlite3_prepare_v2(db_, sql.c_str(), -1, &raw, nullptr);
  if (rc != SQLITE_OK) detail::throw_sqlite(db_, rc, impl_->db_name + ": preparing the label reader");
  Label2dReader reader(this, raw);  // owns raw from here on
  auto bind_opt = [&](int i, const std::optional<std::string>& v) {
    if (v) sqlite3_bind_text(raw, i, v->c_str(), -1, SQLITE_TRANSIENT);
  };
  bind_opt(1, q.session);
  if (q.split) bind_opt(2, to_string(*q.split));
  bind_opt(3, q.camera);
  bind_opt(4, q.sequence);
  sqlite3_bind_int(raw, 5, q.include_mirrored ? 1 : 0);
  return reader;
}

Label2dReader::Label2dReader(const Store* store, sqlite3_stmt* stmt) : store_(store), stmt_(stmt) {}

Label2dReader::Label2dReader(Label2dReader&& o) noexcept
    : store_(o.store_),
      stmt_(std::exchange(o.stmt_, nullptr)),
      done_(o.done_),
      have_pending_(o.have_pending_),
      pending_(std::move(o.pending_)) {}

Label2dReader& Label2dReader::operator=(Label2dReader&& o) noexcept {
  if (this != &o) {
    if (stmt_) sqlite3_finalize(stmt_);
    store_ = o.store_;
    stmt_ = std::exchange(o.stmt_, nullptr);
    done_ = o.done_;
    have_pending_ = o.have_pending_;
    pending_ = std::move(o.pending_);
  }
  return *this;
}

Label2dReader::~Label2dReader() {
  if (stmt_) sqlite3_finalize(stmt_);
}

bool Label2dReader::next(Label2dRecord& out) {
  if (have_pending_) {
    out = std::move(pending_);
    have_pending_ = false;
    return true;
  }
  if (done_ || !stmt_) return false;
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_DONE) {
    done_ = true;
    return false;
  }
  if (rc != SQLITE_ROW)
    detail::throw_sqlite(sqlite3_db_handle(stmt_), rc, store_->impl_->db_name + ": reading 2D labels");
  sqlite3_stmt* st = stmt_;
  auto text = [st](int i) {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(st, i));
    return p ? std::string(p, static_cast<size_t>(sqlite3_column_bytes(st, i))) : std::string();
  };
  auto real = [st](int i) { return sqlite3_column_type(st, i) == SQLITE_NULL ? NAN : sqlite3_column_double(st, i); };
  const std::string& db_name = store_->impl_->db_name;
  out.session = text(0);
  out.subject = text(1);
  out.split = split_from_string(text(2), db_name + ": subjects.split");
  out.sequence = text(3);
  out.frame = FrameId{sqlite3_column_int64(st, 4)};
  out.frame_index = sqlite3_column_int64(st, 5);
  out.timestamp_s = real(6);
  out.camera = CameraId{sqlite3_column_int64(st, 7)};
  out.camera_name = text(8);
  out.image_camera_name = text(9);
  out.image_path = text(10);
  out.image_status = image_status_from_string(text(11), db_name + ": frame_images.status");
  out.label = static_cast<Label>(sqlite3_column_int(st, 12));
  out.uv_px = Vec2(real(13), real(14));
  out.visibility = static_cast<Visibility>(sqlite3_column_int(st, 15));
  out.flags = static_cast<uint32_t>(sqlite3_column_int64(st, 16));
  out.image_camera = CameraId{sqlite3_column_int64(st, 17)};
  out.image_width_px = sqlite3_column_int(st, 18);
  out.image_height_px = sqlite3_column_int(st, 19);
  return true;
}

bool Label2dReader::next_image(LabeledImage& out) {
  out.labels.clear();
  Label2dRecord r;
  if (!next(r)) return false;
  out.first = r;
  out.labels.push_back(std::move(r));
  while (next(r)) {
    if (r.frame != out.first.frame || r.camera != out.first.camera ||
        r.image_camera_name != out.first.image_camera_name) {
      pending_ = std::move(r);
      have_pending_ = true;
      break;
    }
    out.labels.push_back(std::move(r));
  }
  return true;
}

// ---------------------------------------------------------------------------
// samples

std::vector<SampleId> Store::upsert_samples(std::span<const SampleRow> rows) {
  std::vector<SampleId> ids;
  ids.reserve(rows.size());
  run_in_transaction(*this, [&] {
    auto s = impl_->stmt(db_,
                         "INSERT INTO samples(source_frame_id, source_camera_id, job_id, job_seed, sample_index, "
                         "params_json, image_path, width_px, height_px) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9) "
                         "ON CONFLICT(source_frame_id, source_camera_id, job_seed, sample_index) DO UPDATE SET "
                         "job_id = excluded.job_id, params_json = excluded.params_json, "
                         "image_path = excluded.image_path, width_px = excluded.width_px, "
                         "height_px = excluded.height_px RETURNING id",
                         "writing samples");
    auto del = impl_->stmt(db_, "DELETE FROM sample_labels WHERE sample_id = ?1", "writing sample labels");
    auto lab = impl_->stmt(db_,
                           "INSERT INTO sample_labels(sample_id, label, u_px, v_px, visibility) "
                           "VALUES (?1, ?2, ?3, ?4, ?5)",
                           "writing sample labels");
    for (size_t i = 0; i < rows.size(); ++i) {
      const SampleRow& r = rows[i];
      const std::string row = fmt::format("row {}: frame {}, camera {}, seed {}, sample {}", i, r.source_frame.value,
                                          r.source_camera.value, r.job_seed, r.sample_index);
      for (const auto& l : r.labels)
        if (!valid_label(l.label) || !valid_visibility(l.visibility) ||
            (l.visibility != Visibility::kNotLabelled && !l.uv_px.allFinite()))
          throw_input_error(impl_->db_name, "writing samples: {}: label {}: expected label 0..17, visibility "
                            "0..2 and finite u/v unless not labelled", row, static_cast<int>(l.label));
      s.bind(1, r.source_frame.value);
      s.bind(2, r.source_camera.value);
      if (r.job) s.bind(3, r.job->value); else s.bind_null(3);
      s.bind(4, static_cast<int64_t>(r.job_seed));  // bit-cast: uint64 seeds round-trip through int64
      s.bind(5, r.sample_index);
      s.bind(6, r.params.is_null() ? std::string("{}") : r.params.dump());
      s.bind(7, r.image_path);
      s.bind(8, r.width_px);
      s.bind(9, r.height_px);
      int64_t id = 0;
      try {
        id = returning_id(s);
      } catch (const InputError& e) {
        rethrow_row(e, row,
                    missing_parent(*impl_, db_, {{"frames", r.source_frame.value},
                                                 {"cameras", r.source_camera.value},
                                                 {"jobs", r.job ? r.job->value : 0}}));
      }
      sqlite3_clear_bindings(s.get());
      del.bind(1, id);
      del.run();
      for (const auto& l : r.labels) {
        lab.bind(1, id);
        lab.bind(2, static_cast<int>(l.label));
        lab.bind(3, l.uv_px.x());
        lab.bind(4, l.uv_px.y());
        lab.bind(5, static_cast<int>(l.visibility));
        try {
          lab.run();
        } catch (const InputError& e) {
          rethrow_row(e, fmt::format("{}, label {} (one row per label index)", row, static_cast<int>(l.label)), "");
        }
      }
      ids.emplace_back(id);
    }
  });
  return ids;
}

namespace {
constexpr const char* kSampleColumns =
    "id, source_frame_id, source_camera_id, job_id, job_seed, sample_index, params_json, image_path, width_px, "
    "height_px";
}  // namespace

static std::vector<Stored<SampleId, SampleRow>> read_samples(detail::StoreState& impl, sqlite3* db, Stmt& s) {
  std::vector<Stored<SampleId, SampleRow>> out;
  while (s.step()) {
    SampleRow r;
    const SampleId id{s.col_int64(0)};
    r.source_frame = FrameId{s.col_int64(1)};
    r.source_camera = CameraId{s.col_int64(2)};
    if (!s.col_is_null(3)) r.job = JobId{s.col_int64(3)};
    r.job_seed = static_cast<uint64_t>(s.col_int64(4));
    r.sample_index = s.col_int64(5);
    r.params = parse_json_column(s.col_text(6), impl.db_name + ": samples.params_json");
    r.image_path = s.col_text(7);
    r.width_px = s.col_int(8);
    r.height_px = s.col_int(9);
    out.push_back({id, std::move(r)});
  }
  auto lab = impl.stmt(db, "SELECT label, u_px, v_px, visibility FROM sample_labels WHERE sample_id = ?1 ORDER BY label",
                       "reading sample labels");
  for (auto& [id, r] : out) {
    lab.bind(1, id.value);
    while (lab.step())
      r.labels.push_back({static_cast<Label>(lab.col_int(0)), Vec2(lab.col_double(1), lab.col_double(2)),
                          static_cast<Visibility>(lab.col_int(3))});
    lab.reset();
  }
  return out;
}

SampleRow Store::get_sample(SampleId id) const {
  auto s = impl_->stmt(db_, fmt::format("SELECT {} FROM samples WHERE id = ?1", kSampleColumns), "reading sample");
  s.bind(1, id.value);
  auto rows = read_samples(*impl_, db_, s);
  if (rows.empty()) throw_input_error(impl_->db_name, "no sample with id {}", id.value);
  return std::move(rows.front().row);
}

std::vector<Stored<SampleId, SampleRow>> Store::samples(JobId job) const {
  auto s = impl_->stmt(db_, fmt::format("SELECT {} FROM samples WHERE job_id = ?1 ORDER BY id", kSampleColumns),
                       "listing samples");
  s.bind(1, job.value);
  return read_samples(*impl_, db_, s);
}

std::vector<Stored<SampleId, SampleRow>> Store::samples(FrameId source_frame, CameraId source_camera) const {
  auto s = impl_->stmt(db_,
                       fmt::format("SELECT {} FROM samples WHERE source_frame_id = ?1 AND source_camera_id = ?2 "
                                   "ORDER BY job_seed, sample_index",
                                   kSampleColumns),
                       "listing samples");
  s.bind(1, source_frame.value);
  s.bind(2, source_camera.value);
  return read_samples(*impl_, db_, s);
}

// ---------------------------------------------------------------------------
// QC results

void Store::upsert_qc_results(std::span<const QcResultRow> rows) {
  run_in_transaction(*this, [&] {
    auto s = impl_->stmt(db_,
                         "INSERT INTO qc_results(frame_id, camera_id, check_name, value, flagged, message) "
                         "VALUES (?1, ?2, ?3, ?4, ?5, ?6) "
                         "ON CONFLICT(frame_id, ifnull(camera_id, 0), check_name) DO UPDATE SET "
                         "value = excluded.value, flagged = excluded.flagged, message = excluded.message",
                         "writing QC results");
    for (size_t i = 0; i < rows.size(); ++i) {
      const QcResultRow& r = rows[i];
      s.bind(1, r.frame.value);
      if (r.camera) s.bind(2, r.camera->value); else s.bind_null(2);
      s.bind(3, r.check_name);
      s.bind(4, r.value);
      s.bind(5, r.flagged ? 1 : 0);
      s.bind(6, r.message);
      try {
        s.run();
      } catch (const InputError& e) {
        rethrow_row(e, fmt::format("row {}: frame {}, check '{}'", i, r.frame.value, r.check_name),
                    missing_parent(*impl_, db_, {{"frames", r.frame.value},
                                                 {"cameras", r.camera ? r.camera->value : 0}}));
      }
      sqlite3_clear_bindings(s.get());
    }
  });
}

int64_t Store::delete_qc_results(SequenceId sequence, const std::string& check_name) {
  int64_t removed = 0;
  run_in_transaction(*this, [&] {
    auto s = impl_->stmt(db_,
                         "DELETE FROM qc_results WHERE check_name = ?2 AND frame_id IN "
                         "(SELECT id FROM frames WHERE sequence_id = ?1)",
                         "deleting QC results");
    s.bind(1, sequence.value);
    s.bind(2, check_name);
    s.run();
    removed = sqlite3_changes64(db_);
  });
  return removed;
}

std::vector<QcResultRow> Store::qc_results(SequenceId sequence, bool flagged_only) const {
  std::vector<QcResultRow> out;
  auto s = impl_->stmt(db_,
                       "SELECT q.frame_id, q.camera_id, q.check_name, q.value, q.flagged, q.message "
                       "FROM frames f JOIN qc_results q ON q.frame_id = f.id "
                       "WHERE f.sequence_id = ?1 AND (?2 = 0 OR q.flagged = 1) "
                       "ORDER BY f.frame_index, q.check_name, ifnull(q.camera_id, 0)",
                       "reading QC results");
  s.bind(1, sequence.value);
  s.bind(2, flagged_only ? 1 : 0);
  while (s.step()) {
    QcResultRow r;
    r.frame = FrameId{s.col_int64(0)};
    if (!s.col_is_null(1)) r.camera = CameraId{s.col_int64(1)};
    r.check_name = s.col_text(2);
    r.value = s.col_double(3);
    r.flagged = s.col_int(4) != 0;
    r.message = s.col_text(5);
    out.push_back(std::move(r));
  }
  return out;
}

// ---------------------------------------------------------------------------
// jobs

// ---------------------------------------------------------------------------
// job locks: one process runs a job at a time
//
// A job being run holds a write lock on one byte of "<store>-jobs.lock" (the
// byte at the FNV-1a hash of its name), an open-file-description lock
// (F_OFD_SETLK): the kernel drops it when the process ends, however it ends
// (kill -9 included), so a crashed job never blocks its resume. A second
// process that begins the same job while the first runs it is refused with
// JobError before it writes anything; SQLite's own locks keep each
// transaction whole but would let both run the job, batch by batch.

detail::StoreState::~StoreState() {
  if (job_lock_fd >= 0) ::close(job_lock_fd);  // drops every lock this Store holds
}

namespace {

off_t job_lock_offset(const std::string& name) {
  uint64_t h = 1469598103934665603ull;
  for (const unsigned char c : name) h = (h ^ c) * 1099511628211ull;
  return static_cast<off_t>(h >> 2);  // positive, below 2^62
}

bool set_byte_lock(int fd, off_t at, short type) {
  struct flock fl {};
  fl.l_type = type;
  fl.l_whence = SEEK_SET;
  fl.l_start = at;
  fl.l_len = 1;
  while (::fcntl(fd, F_OFD_SETLK, &fl) != 0) {
    if (errno == EINTR) continue;
    if (errno == EAGAIN || errno == EACCES) return false;
    throw JobError(fmt::format("locking a job (fcntl F_OFD_SETLK): {}", std::strerror(errno)));
  }
  return true;
}

}  // namespace

JobResume Store::begin_or_resume_job(const std::string& name, const json& params) {
  const std::string lock_path = path_.string() + "-jobs.lock";
  const off_t lock_at = job_lock_offset(name);
  bool locked_here = false;
  bool held = false;
  for (const auto& [id, at] : impl_->job_locks) held = held || at == lock_at;
  if (!held && !path_.empty() && path_ != ":memory:") {
    if (impl_->job_lock_fd < 0) {
      impl_->job_lock_fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
      if (impl_->job_lock_fd < 0)
        throw JobError(fmt::format("{}: cannot open the job lock file: {}", lock_path, std::strerror(errno)));
    }
    if (!set_byte_lock(impl_->job_lock_fd, lock_at, F_WRLCK))
      throw JobError(fmt::format("{}: job '{}' is being run by another process (it holds {}); wait for it to end, "
                                 "then run the same command again to resume or check it",
                                 impl_->db_name, name, lock_path));
    locked_here = true;
  }
  const auto begin = [&] {
    const json given = params.is_null() ? json::object() : params;
    // Normalise through text so numbers compare as stored.
    const json given_norm = json::parse(given.dump());
    JobResume out;
    run_in_transaction(*this, [&] {
      auto find = impl_->stmt(db_, "SELECT id, params_json, status, cursor FROM jobs WHERE name = ?1",
                              "finding job '" + name + "'");
      find.bind(1, name);
      if (find.step()) {
        out.id = JobId{find.col_int64(0)};
        const json stored = parse_json_column(find.col_text(1), impl_->db_name + ": jobs.params_json");
        out.status = job_status_from_string(find.col_text(2), impl_->db_name + ": jobs.status");
        out.cursor = find.col_int64(3);
        out.resumed = true;
        find.reset();
        if (stored != given_norm)
          throw_input_error(impl_->db_name, "job '{}' exists with different params (stored {}, given {}); a resumed "
                            "job must be the same job: use another job name", name, stored.dump(), given_norm.dump());
        if (out.status != JobStatus::kDone) {
          auto up = impl_->stmt(db_,
                                "UPDATE jobs SET status = 'running', "
                                "updated_at = strftime('%Y-%m-%dT%H:%M:%SZ', 'now') WHERE id = ?1",
                                "resuming job '" + name + "'");
          up.bind(1, out.id.value);
          up.run();
          out.status = JobStatus::kRunning;
        }
        return;
      }
      find.reset();
      auto ins = impl_->stmt(db_, "INSERT INTO jobs(name, params_json, status, cursor) VALUES (?1, ?2, 'running', 0) "
                             "RETURNING id", "creating job '" + name + "'");
      ins.bind(1, name);
      ins.bind(2, given_norm.dump());
      out.id = JobId{returning_id(ins)};
    });
    return out;
  };
  try {
    JobResume out = begin();
    if (locked_here) {
      if (out.status == JobStatus::kDone)
        set_byte_lock(impl_->job_lock_fd, lock_at, F_UNLCK);  // nothing to run
      else
        impl_->job_locks[out.id.value] = lock_at;
    }
    return out;
  } catch (...) {
    if (locked_here) set_byte_lock(impl_->job_lock_fd, lock_at, F_UNLCK);
    throw;
  }
}

void Store::advance_job_cursor(JobId job, int64_t cursor) {
  if (!in_transaction())
    throw std::logic_error("Store::advance_job_cursor: call it inside the Transaction that holds the job's writes");
  auto s = impl_->stmt(db_,
                       "UPDATE jobs SET cursor = ?2, updated_at = strftime('%Y-%m-%dT%H:%M:%SZ', 'now') WHERE id = ?1",
                       "advancing job cursor");
  s.bind(1, job.value);
  s.bind(2, cursor);
  s.run();
  if (sqlite3_changes(db_) == 0) throw_input_error(impl_->db_name, "no job with id {}", job.value);
}

void Store::finish_job(JobId job, JobStatus status, const std::string& message) {
  auto s = impl_->stmt(db_,
                       "UPDATE jobs SET status = ?2, message = ?3, "
                       "updated_at = strftime('%Y-%m-%dT%H:%M:%SZ', 'now') WHERE id = ?1",
                       "finishing job");
  s.bind(1, job.value);
  s.bind(2, to_string(status));
  s.bind(3, message);
  s.run();
  if (sqlite3_changes(db_) == 0) throw_input_error(impl_->db_name, "no job with id {}", job.value);
  const auto lock = impl_->job_locks.find(job.value);
  if (lock != impl_->job_locks.end() && status != JobStatus::kRunning) {
    set_byte_lock(impl_->job_lock_fd, lock->second, F_UNLCK);
    impl_->job_locks.erase(lock);
  }
}

JobRow Store::get_job(JobId job) const {
  auto s = impl_->stmt(db_,
                       "SELECT name, params_json, status, cursor, started_at, updated_at, message FROM jobs "
                       "WHERE id = ?1",
                       "reading job");
  s.bind(1, job.value);
  if (!s.step()) throw_input_error(impl_->db_name, "no job with id {}", job.value);
  JobRow r;
  r.name = s.col_text(0);
  r.params = parse_json_column(s.col_text(1), impl_->db_name + ": jobs.params_json");
  r.status = job_status_from_string(s.col_text(2), impl_->db_name + ": jobs.status");
  r.cursor = s.col_int64(3);
  r.started_at = s.col_text(4);
  r.updated_at = s.col_text(5);
  r.message = s.col_text(6);
  return r;
}

std::optional<JobId> Store::find_job(const std::string& name) const {
  auto s = impl_->stmt(db_, "SELECT id FROM jobs WHERE name = ?1", "finding job");
  s.bind(1, name);
  if (!s.step()) return std::nullopt;
  return JobId{s.col_int64(0)};
}

}  // namespace egocap::storage
