#pragma once
// The label store: one SQLite file per project that every stage reads and
// writes (DESIGN.md: "stages talk through storage"). Capture writes rig poses,
// annotate writes mocap joints and 2D labels, augment writes samples, the
// tracker writes QC results, exporters stream labels back out.
//
// Connection: WAL journal, foreign keys ON (per connection: SQLite's default is
// off), a busy timeout, synchronous=FULL (see store.cpp for why), prepared
// statements cached per SQL text.
//
// Schema: SQL migrations schemas/sql/NNNN_<name>.sql (found at run time under
// egocap::schema_dir() / "sql"), applied in order, each inside one transaction,
// tracked with PRAGMA user_version. Opening a file made by an older schema
// migrates it; a newer one is refused (InputError naming the file, its version
// and the supported version); a file that is not SQLite is an InputError.
//
// Conventions of every row type below:
//   - Frames: world = studio frame (z up, metres); rig = the head rig's own
//     frame; transforms are a_from_b (x_in_a = a_from_b * x_in_b).
//   - Pixels: OpenCV's (u = column right, v = row down, centre of the top-left
//     pixel at (0, 0)), in the image the row refers to.
//   - Paths of images are stored as given (relative to the session root by
//     convention, see capture/session.h).
//   - A NaN double is stored as SQL NULL and read back as NaN.
//   - "upsert": writing a row whose natural key exists replaces its values and
//     keeps its id (re-running a stage overwrites its own output).
//
// Errors: bad data (a missing parent row, a value out of range, a wrong camera
// kind) -> egocap::InputError naming the database file, the table and the row;
// I/O trouble (disk full, locked past the busy timeout) -> egocap::JobError.
//
// Threading: a Store is one connection; use it from one thread at a time. Other
// processes may read concurrently (WAL).

#include <cmath>
#include <compare>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "core/geometry.h"
#include "core/skeleton.h"
#include "storage/vocabulary.h"

struct sqlite3;
struct sqlite3_stmt;

namespace egocap::storage {

// ---------------------------------------------------------------------------
// Strong ids: the SQLite rowid of a row, wrapped so that a FrameId cannot be
// passed where a CameraId is expected. Construct explicitly: FrameId{42}.
// Ids are only meaningful inside the database they came from.
template <typename Tag>
struct Id {
  int64_t value = 0;
  constexpr Id() = default;
  constexpr explicit Id(int64_t v) : value(v) {}
  friend constexpr auto operator<=>(const Id&, const Id&) = default;
  friend constexpr bool operator==(const Id&, const Id&) = default;
};

using SessionId = Id<struct SessionTag>;
using SubjectId = Id<struct SubjectTag>;
using CameraId = Id<struct CameraTag>;
using SequenceId = Id<struct SequenceTag>;
using FrameId = Id<struct FrameTag>;
using SampleId = Id<struct SampleTag>;
using JobId = Id<struct JobTag>;

/// A stored row with the id the store gave it.
template <typename IdT, typename Row>
struct Stored {
  IdT id;
  Row row;
};

// Enumerations (Split, CameraKind, SequenceKind, ImageStatus, RigPoseStatus,
// JobStatus): storage/vocabulary.h, the one set every stage shares.

/// Bits of Label2dRow::flags.
namespace label_flags {
constexpr uint32_t kWeakRigPose = 1u << 0;          ///< the frame's rig pose came from a single view / weak fit
constexpr uint32_t kInterpolatedRigPose = 1u << 1;  ///< the frame's rig pose was interpolated from neighbours
constexpr uint32_t kMirrored = 1u << 2;             ///< derived by mirroring another camera's image (see Label2dRow)
constexpr uint32_t kAll = kWeakRigPose | kInterpolatedRigPose | kMirrored;
}  // namespace label_flags

// ---------------------------------------------------------------------------
// Row types. Natural keys (the upsert keys) are named on each.

/// A capture session. Key: name.
struct SessionRow {
  std::string name;
  std::string root_path;            ///< the session folder (as given by the importer)
  nlohmann::json manifest;          ///< session.json as read (schemas/session-manifest.schema.json)
};

/// A subject (actor). Key: (session, name).
struct SubjectRow {
  SessionId session;
  std::string name;                 ///< e.g. "s01"
  Split split = Split::kTrain;
};

/// A camera of the studio. Key: (session, name).
struct CameraRow {
  SessionId session;
  std::string name;                 ///< e.g. "cam00", "fisheye_left"
  CameraKind kind = CameraKind::kStatic;
  nlohmann::json model;             ///< core camera_model_to_json() form (schemas/camera-model.schema.json)
  /// Static cameras: cam_from_world (world = studio). Must be empty for fisheye cameras.
  std::optional<Rigid3> cam_from_world;
  /// Fisheye cameras: rig_from_camera (the camera's pose in the rig frame, from
  /// hand-eye calibration). Must be empty for static cameras.
  std::optional<Rigid3> rig_from_camera;
};

/// A sequence of frames. Key: (session, name).
struct SequenceRow {
  SessionId session;
  std::optional<SubjectId> subject;  ///< empty for calibration sequences without an actor
  std::string name;
  SequenceKind kind = SequenceKind::kCapture;
  double frame_rate_hz = 30.0;       ///< > 0
  int64_t num_frames = 0;            ///< >= 0, as the manifest declares
};

/// A frame (one synchronised instant of all cameras). Key: (sequence, index).
struct FrameRow {
  SequenceId sequence;
  int64_t index = 0;                 ///< 0-based frame number in the sequence
  double timestamp_s = 0;            ///< index / frame_rate_hz in a synchronised studio
};

/// The image of one camera at one frame. Key: (frame, camera).
///
/// Ingest records what exists (a file, not whether it decodes). The first
/// stage that decodes the file records what it found (record_image_checks,
/// schema 3+): its size, or status kUnreadable / kMissing with the reason;
/// every later stage honours that status without reading the file again.
struct FrameImageRow {
  FrameId frame;
  CameraId camera;
  std::string image_path;            ///< relative to the session root; may be empty if kMissing
  ImageStatus status = ImageStatus::kOk;
};

/// What a stage found when it decoded (or failed to decode) a frame image
/// (schema 3+; Store::record_image_checks, Store::image_check): kOk with the
/// decoded size, or kUnreadable (the file exists but does not decode) /
/// kMissing (no such file) with a message naming the stage, the file and the
/// reason.
struct ImageCheckRow {
  FrameId frame;
  CameraId camera;
  ImageStatus status = ImageStatus::kOk;
  int width_px = 0;                  ///< decoded size; 0 = not decoded yet (only in what image_check reads)
  int height_px = 0;
  std::string message;               ///< empty when status is kOk
};

/// The rig's pose at a frame (capture's output). Key: frame.
struct RigPoseRow {
  FrameId frame;
  /// world_from_rig; empty iff status == kMissing. Quaternion stored wxyz, translation metres.
  std::optional<Rigid3> world_from_rig;
  RigPoseStatus status = RigPoseStatus::kOk;
  int num_views = 0;                 ///< static cameras that saw the board
  int num_corners = 0;               ///< board corners used in the fit
  double rms_px = NAN;               ///< reprojection RMS of the fit, pixels; NaN = unknown
  double sigma_rotation_rad = NAN;   ///< 1-sigma rotation uncertainty, radians; NaN = unknown
  double sigma_translation_m = NAN;  ///< 1-sigma translation uncertainty, metres; NaN = unknown
  /// Optional 6x6 covariance of (rotation vector rad, translation m), in the
  /// order [rx ry rz tx ty tz], as capture reports it. Stored as 36 doubles.
  std::optional<Eigen::Matrix<double, 6, 6>> covariance;
};

/// One mocap label position at a frame (annotate's input, synced to the frame).
/// Key: (frame, source, label).
struct MocapJointRow {
  FrameId frame;
  Label label = Label::kHead;        ///< one of the 18 EgoCap labels (core/skeleton.h)
  Vec3 position_in_world_m = Vec3::Zero();
  std::string source;                ///< where it came from, e.g. "bvh:sequences/walk/mocap.bvh" or "truth"
};

/// The bundled tracker's pose of a frame (schema 4+; egocap track-body).
/// Key: (frame, source).
struct BodyPoseRow {
  FrameId frame;
  std::string source = "tracker";
  std::array<double, 37> theta_rad{};  ///< tracker/body_model.h parameter order
  Rigid3 rig_from_head;                ///< the skeleton's head frame in the rig frame
  double energy_colour = 0, energy_detection = 0, energy_pose = 0, energy_smooth = 0;
  int iterations = 0;
  bool converged = false;
  nlohmann::json settings;             ///< the tracker options it was made with
};

/// One 2D label in a fisheye camera (annotate's output: the product).
/// Key: (frame, camera, mirrored_from or camera, label).
///
/// `camera` is the camera the label is FOR (the detector it trains; always a
/// fisheye camera). An original label lies in `camera`'s own image and has no
/// `mirrored_from`. A mirrored label is derived: the image of camera
/// `mirrored_from` flipped horizontally so that it looks like `camera`'s view,
/// with u' = width - 1 - u and the label index swapped by kLabelFlip; its
/// (u, v) are in the flipped image. Mirrored rows must carry
/// label_flags::kMirrored and non-mirrored rows must not.
struct Label2dRow {
  FrameId frame;
  CameraId camera;
  std::optional<CameraId> mirrored_from;
  Label label = Label::kHead;
  Vec2 uv_px = Vec2::Zero();         ///< NaN allowed (stored NULL) only when visibility is kNotLabelled
  Visibility visibility = Visibility::kVisible;
  uint32_t flags = 0;                ///< label_flags bits
};

/// One label of an augmented sample, in the sample's own image (after scale,
/// mirror, resize), pixels.
struct SampleLabel {
  Label label = Label::kHead;
  Vec2 uv_px = Vec2::Zero();
  Visibility visibility = Visibility::kVisible;
};

/// An augmented training sample (augment's output). Key:
/// (source_frame, source_camera, job_seed, sample_index) — a sample is
/// reproducible from exactly these and `params`.
struct SampleRow {
  FrameId source_frame;
  CameraId source_camera;            ///< the fisheye camera whose image was augmented
  std::optional<JobId> job;          ///< the job that wrote it, if any
  uint64_t job_seed = 0;             ///< the job's random seed (stored bit-cast into SQLite's int64)
  int64_t sample_index = 0;          ///< index of the sample within the job / source image
  nlohmann::json params;             ///< the drawn augmentation parameters (background, gamma, scale, mirror...)
  std::string image_path;            ///< the written image, relative to the dataset root
  int width_px = 0;                  ///< > 0
  int height_px = 0;                 ///< > 0
  std::vector<SampleLabel> labels;   ///< at most one per label index
};

/// The mocap's registration to the studio for one capture sequence (schema
/// 5+; egocap register-mocap, annotate/mocap_registration.h). Key: sequence.
///   t_mocap = t_video + offset_s;  x_world = scale · world_from_mocap · x_mocap.
struct MocapRegistrationRow {
  SequenceId sequence;
  double offset_s = 0;
  Rigid3 world_from_mocap;
  double scale = 1;
  double sigma_offset_s = NAN;       ///< 1-sigma; NaN = unknown (stored NULL)
  double sigma_rotation_rad = NAN;
  double sigma_translation_m = NAN;
  double rms_m = 0;                  ///< residual of the mocap head against the rig, metres
  int samples_used = 0;              ///< mocap samples the fit used
  std::string mocap_source;          ///< the mocap file (as the manifest names it)
  nlohmann::json result;             ///< MocapRegistrationResult::to_json()
  nlohmann::json settings;           ///< the options it was made with
};

/// One quality-check result (tracker / QC). Key: (frame, camera or none, check_name).
struct QcResultRow {
  FrameId frame;
  std::optional<CameraId> camera;    ///< empty for checks of the whole frame
  std::string check_name;            ///< e.g. "tracker_mpjpe_m"
  double value = NAN;                ///< the measured value, in the unit the check's name says
  bool flagged = false;              ///< true if the frame is suspect by this check
  std::string message;
};

/// A resumable job. Key: name.
struct JobRow {
  std::string name;
  nlohmann::json params;
  JobStatus status = JobStatus::kRunning;
  int64_t cursor = 0;                ///< progress cursor: meaning defined by the job (e.g. next frame index)
  std::string started_at;            ///< UTC, ISO 8601 ("2026-12-13T18:00:00Z")
  std::string updated_at;            ///< UTC, ISO 8601
  std::string message;               ///< failure reason for kFailed (schema 2+), else empty
};

/// begin_or_resume_job's answer.
struct JobResume {
  JobId id;
  int64_t cursor = 0;                ///< where to resume (0 for a new job)
  JobStatus status = JobStatus::kRunning;  ///< kDone if the job already finished (nothing to do)
  bool resumed = false;              ///< true if the job existed before this call
};

// ---------------------------------------------------------------------------
// Streaming export read.

/// Which 2D labels read_labels_2d() yields. Empty fields do not filter.
struct Label2dQuery {
  std::optional<std::string> session;      ///< session name
  std::optional<Split> split;              ///< subjects' split
  std::optional<std::string> camera;       ///< camera name (the camera the label is FOR)
  std::optional<std::string> sequence;     ///< sequence name
  bool include_mirrored = true;
};

/// One 2D label joined with its frame, camera, sequence, subject and session.
struct Label2dRecord {
  std::string session;
  std::string subject;               ///< empty if the sequence has no subject
  Split split = Split::kTrain;       ///< kTrain if the sequence has no subject
  std::string sequence;
  FrameId frame;
  int64_t frame_index = 0;
  double timestamp_s = 0;
  CameraId camera;
  std::string camera_name;
  std::string image_camera_name;     ///< camera whose image holds the pixels (= camera_name unless mirrored)
  CameraId image_camera;             ///< id of that camera (= camera unless mirrored)
  std::string image_path;            ///< that camera's image at this frame; empty if none recorded
  ImageStatus image_status = ImageStatus::kMissing;  ///< kMissing if no frame_images row
  int image_width_px = 0;            ///< the image's decoded size (FrameImageRow); 0 = not decoded yet
  int image_height_px = 0;
  Label label = Label::kHead;
  Vec2 uv_px = Vec2::Zero();
  Visibility visibility = Visibility::kVisible;
  uint32_t flags = 0;
};

/// The 2D labels of one image (one frame, one camera, one image source),
/// grouped from consecutive Label2dRecords.
struct LabeledImage {
  Label2dRecord first;               ///< the first record (session, frame, camera, image fields)
  std::vector<Label2dRecord> labels; ///< all its labels in label order
};

class Store;

/// Iterates labels ordered by session name, sequence name, frame index,
/// camera id, image camera id, label (camera ids follow insertion order) — one
/// row in memory at a time: the query walks the indices in that order and
/// never sorts (tested with EXPLAIN QUERY PLAN).
/// Owns its statement; must not outlive the Store. Not copyable, movable.
class Label2dReader {
 public:
  Label2dReader(Label2dReader&&) noexcept;
  Label2dReader& operator=(Label2dReader&&) noexcept;
  ~Label2dReader();

  /// Fills `out` with the next record; false at the end.
  bool next(Label2dRecord& out);
  /// Fills `out` with the next image's labels; false at the end.
  bool next_image(LabeledImage& out);

 private:
  friend class Store;
  Label2dReader(const Store* store, sqlite3_stmt* stmt);
  const Store* store_ = nullptr;
  sqlite3_stmt* stmt_ = nullptr;
  bool done_ = false;
  bool have_pending_ = false;
  Label2dRecord pending_;
};

// ---------------------------------------------------------------------------

/// How to open a store.
struct OpenOptions {
  bool create_if_missing = true;   ///< false: a missing file is an InputError
  bool migrate = true;             ///< false: an older schema is an InputError (no writes happen)
  /// Opens without writing anything (no WAL switch, no migration); an older
  /// schema is accepted for inspection. Implies create_if_missing = false.
  bool read_only = false;
  int busy_timeout_ms = 10000;     ///< wait this long for another writer's lock
  /// Migrations folder; empty = egocap::schema_dir() / "sql".
  std::filesystem::path migrations_dir;
  /// Apply migrations only up to this version (0 = all). For tests and tools
  /// that must produce an older database; normal code leaves it 0.
  int max_version = 0;
};

/// Counts per table, for `egocap db info`.
struct StoreInfo {
  std::filesystem::path path;
  int schema_version = 0;            ///< PRAGMA user_version of the file
  int supported_version = 0;         ///< highest migration found
  std::string journal_mode;          ///< "wal" normally
  int64_t page_size = 0;
  std::vector<std::pair<std::string, int64_t>> row_counts;  ///< table name -> rows, schema order
};

/// The info as `egocap db info` prints it (aligned text, one table per line).
std::string format_info(const StoreInfo& info);
/// The same as JSON: {"path", "schema_version", "supported_version", "journal_mode",
/// "page_size", "row_counts": {"table": n, ...}}.
nlohmann::json info_to_json(const StoreInfo& info);

/// One SQL migration file.
struct Migration {
  int version = 0;                   ///< NNNN of NNNN_<name>.sql, contiguous from 1
  std::string name;                  ///< <name>
  std::filesystem::path file;
};
/// Lists NNNN_*.sql in `dir` in order; InputError if none, a gap, or a duplicate.
std::vector<Migration> list_migrations(const std::filesystem::path& dir);

class Transaction;

class Store {
 public:
  /// Opens (creating if allowed) and migrates. Who owns what: the Store owns
  /// the sqlite3 connection and its cached statements; they die with it.
  static Store open(const std::filesystem::path& path, const OpenOptions& options = {});

  Store(Store&&) noexcept;
  Store& operator=(Store&&) noexcept;
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;
  ~Store();

  const std::filesystem::path& path() const { return path_; }
  int schema_version() const;        ///< PRAGMA user_version
  int supported_version() const { return supported_version_; }
  StoreInfo info() const;
  /// Applies pending migrations; returns how many were applied.
  int migrate();

  /// Starts a transaction (BEGIN IMMEDIATE, or a SAVEPOINT when one is already
  /// open on this store). See Transaction.
  Transaction transaction();
  bool in_transaction() const { return tx_depth_ > 0; }

  // --- sessions, subjects, cameras, sequences (upsert by natural key) -------
  SessionId upsert_session(const SessionRow& row);
  std::optional<SessionId> find_session(const std::string& name) const;
  SessionRow get_session(SessionId id) const;
  std::vector<Stored<SessionId, SessionRow>> sessions() const;

  SubjectId upsert_subject(const SubjectRow& row);
  std::optional<SubjectId> find_subject(SessionId session, const std::string& name) const;
  std::vector<Stored<SubjectId, SubjectRow>> subjects(SessionId session) const;

  CameraId upsert_camera(const CameraRow& row);
  std::optional<CameraId> find_camera(SessionId session, const std::string& name) const;
  CameraRow get_camera(CameraId id) const;
  std::vector<Stored<CameraId, CameraRow>> cameras(SessionId session) const;

  SequenceId upsert_sequence(const SequenceRow& row);
  std::optional<SequenceId> find_sequence(SessionId session, const std::string& name) const;
  SequenceRow get_sequence(SequenceId id) const;
  std::vector<Stored<SequenceId, SequenceRow>> sequences(SessionId session) const;

  // --- frames ---------------------------------------------------------------
  /// Upserts frames in one transaction; returns their ids in input order.
  std::vector<FrameId> upsert_frames(std::span<const FrameRow> rows);
  std::optional<FrameId> find_frame(SequenceId sequence, int64_t index) const;
  /// Frames of a sequence ordered by index.
  std::vector<Stored<FrameId, FrameRow>> frames(SequenceId sequence) const;

  /// Writes the rows as given; a replaced row loses what checks recorded.
  void upsert_frame_images(std::span<const FrameImageRow> rows);
  std::vector<FrameImageRow> frame_images(FrameId frame) const;
  /// The status of one frame image with what checks recorded (size, message;
  /// on a schema older than 3 the size is 0, the message empty); empty if the
  /// image has no row.
  std::optional<ImageCheckRow> image_check(FrameId frame, CameraId camera) const;
  /// Records what stages found by decoding frame images, in one transaction
  /// (joins an open one). Only rows still 'ok' change, so the first finding
  /// stands: a kOk check sets the size of a row not yet decoded; a failed
  /// check turns an 'ok' row into kUnreadable / kMissing with its message.
  /// Checks of images without a frame_images row are ignored. Returns how many
  /// rows changed. Schema 3+ (on an older file: JobError asking to migrate).
  int64_t record_image_checks(std::span<const ImageCheckRow> checks);

  // --- stage outputs (batched: one transaction, one prepared statement) -----
  void upsert_rig_poses(std::span<const RigPoseRow> rows);
  std::optional<RigPoseRow> rig_pose(FrameId frame) const;
  /// Rig poses of a sequence ordered by frame index.
  std::vector<RigPoseRow> rig_poses(SequenceId sequence) const;

  /// Replaces the sequence's registration (schema 5+).
  void upsert_mocap_registration(const MocapRegistrationRow& row);
  /// The sequence's registration, if one is stored (none on a schema older than 5).
  std::optional<MocapRegistrationRow> mocap_registration(SequenceId sequence) const;

  void upsert_body_poses(std::span<const BodyPoseRow> rows);
  /// The body poses of a sequence from `source`, by frame index.
  std::vector<BodyPoseRow> body_poses(SequenceId sequence, const std::string& source = "tracker") const;
  void upsert_mocap_joints(std::span<const MocapJointRow> rows);
  /// Ordered by source, label.
  std::vector<MocapJointRow> mocap_joints(FrameId frame) const;

  /// The hot path: multi-row INSERT statements bound by index, reused.
  void upsert_labels_2d(std::span<const Label2dRow> rows);
  /// Labels of one frame and camera (originals and mirrored), ordered by
  /// image camera then label.
  std::vector<Label2dRow> labels_2d(FrameId frame, CameraId camera) const;
  /// Streams labels joined with their context (see Label2dReader).
  Label2dReader read_labels_2d(const Label2dQuery& query = {}) const;

  /// Upserts samples and their labels; returns their ids in input order.
  std::vector<SampleId> upsert_samples(std::span<const SampleRow> rows);
  SampleRow get_sample(SampleId id) const;
  /// Samples written by a job, ordered by id.
  std::vector<Stored<SampleId, SampleRow>> samples(JobId job) const;
  /// Samples made from one source image, ordered by (job_seed, sample_index).
  std::vector<Stored<SampleId, SampleRow>> samples(FrameId source_frame, CameraId source_camera) const;

  void upsert_qc_results(std::span<const QcResultRow> rows);
  /// Results of a sequence ordered by frame index, check name, camera.
  std::vector<QcResultRow> qc_results(SequenceId sequence, bool flagged_only = false) const;
  /// Deletes a sequence's results of one check (joins an open transaction);
  /// returns how many rows went.
  int64_t delete_qc_results(SequenceId sequence, const std::string& check_name);

  // --- jobs -------------------------------------------------------------------
  /// A job named `name` with `params`: creates it (cursor 0) or returns the
  /// existing one with its last cursor, marking a failed or interrupted job
  /// running again. InputError if it exists with different params (a resumed
  /// job must be the same job).
  JobResume begin_or_resume_job(const std::string& name, const nlohmann::json& params);
  /// Sets the job's cursor. Must be called inside a Transaction so that the
  /// cursor commits atomically with the job's writes (std::logic_error otherwise).
  void advance_job_cursor(JobId job, int64_t cursor);
  /// Marks the job done or failed (with a message, schema 2+).
  void finish_job(JobId job, JobStatus status, const std::string& message = {});
  JobRow get_job(JobId job) const;
  std::optional<JobId> find_job(const std::string& name) const;

  // --- low level --------------------------------------------------------------
  /// Executes SQL text (several statements allowed); for tools and tests.
  void exec(const std::string& sql);
  /// The raw connection (owned by the Store). For tests and benchmarks.
  sqlite3* handle() const { return db_; }

 private:
  friend class Transaction;
  friend class Label2dReader;
  struct Impl;
  Store(std::filesystem::path path, sqlite3* db, std::unique_ptr<Impl> impl);

  sqlite3* db_ = nullptr;
  std::filesystem::path path_;
  int supported_version_ = 0;
  int schema_version_ = 0;           ///< user_version when opened / last migrated (decides which columns exist)
  int tx_depth_ = 0;
  std::unique_ptr<Impl> impl_;
};

/// RAII transaction. Commit explicitly with commit(); if the object is
/// destroyed without commit() (an exception unwound it), everything written
/// since it began is rolled back. Nested transactions are SAVEPOINTs: an inner
/// rollback undoes only the inner part; an inner commit becomes durable only
/// when the outermost commits. The batched writers join an open transaction.
class Transaction {
 public:
  explicit Transaction(Store& store);
  Transaction(Transaction&& other) noexcept;
  Transaction& operator=(Transaction&&) = delete;
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  ~Transaction();

  void commit();
  void rollback();
  bool active() const { return store_ != nullptr; }

 private:
  Store* store_ = nullptr;
  int depth_ = 0;   ///< 1 = outermost (BEGIN), >1 = SAVEPOINT sp<depth>
};

}  // namespace egocap::storage

template <typename Tag>
struct std::hash<egocap::storage::Id<Tag>> {
  size_t operator()(const egocap::storage::Id<Tag>& id) const noexcept {
    return std::hash<int64_t>{}(id.value);
  }
};
