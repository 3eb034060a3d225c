-- EgoCap Workbench label store, schema version 1.
-- Applied by storage/store.cpp inside one transaction; PRAGMA user_version is
-- set by the runner after this file succeeds. Do not edit a released
-- migration: add NNNN_<name>.sql instead.
--
-- Conventions: ids are INTEGER PRIMARY KEY rowids (storage/store.h strong ids);
-- enums are short lower-case words with CHECK constraints; JSON columns are
-- checked with json_valid(); units in column names (_m, _s, _rad, _px, _hz).
-- Frames: world = studio frame (z up, metres); transforms are a_from_b.

CREATE TABLE schema_migrations (
  version     INTEGER PRIMARY KEY,
  name        TEXT NOT NULL,
  applied_at  TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%SZ', 'now'))
);

CREATE TABLE sessions (
  id            INTEGER PRIMARY KEY,
  name          TEXT NOT NULL UNIQUE CHECK (length(name) > 0),
  root_path     TEXT NOT NULL,
  manifest_json TEXT NOT NULL CHECK (json_valid(manifest_json)),
  created_at    TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%SZ', 'now'))
);

CREATE TABLE subjects (
  id          INTEGER PRIMARY KEY,
  session_id  INTEGER NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
  name        TEXT NOT NULL CHECK (length(name) > 0),
  split       TEXT NOT NULL CHECK (split IN ('train', 'validation')),
  UNIQUE (session_id, name)
);

-- Static cameras carry cam_from_world, fisheye cameras rig_from_camera
-- (JSON {"rotation_wxyz": [w,x,y,z], "translation_m": [x,y,z]}), never the other.
CREATE TABLE cameras (
  id                   INTEGER PRIMARY KEY,
  session_id           INTEGER NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
  name                 TEXT NOT NULL CHECK (length(name) > 0),
  kind                 TEXT NOT NULL CHECK (kind IN ('static', 'fisheye')),
  model_json           TEXT NOT NULL CHECK (json_valid(model_json)),
  cam_from_world_json  TEXT CHECK (cam_from_world_json IS NULL OR json_valid(cam_from_world_json)),
  rig_from_camera_json TEXT CHECK (rig_from_camera_json IS NULL OR json_valid(rig_from_camera_json)),
  UNIQUE (session_id, name),
  UNIQUE (id, kind),  -- target of labels_2d's (camera_id, 'fisheye') foreign keys
  CHECK (kind = 'static' OR cam_from_world_json IS NULL),
  CHECK (kind = 'fisheye' OR rig_from_camera_json IS NULL)
);

CREATE TABLE sequences (
  id             INTEGER PRIMARY KEY,
  session_id     INTEGER NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
  subject_id     INTEGER REFERENCES subjects(id) ON DELETE SET NULL,
  name           TEXT NOT NULL CHECK (length(name) > 0),
  kind           TEXT NOT NULL CHECK (kind IN ('capture', 'fisheye_calibration', 'hand_eye')),
  frame_rate_hz  REAL NOT NULL CHECK (frame_rate_hz > 0),
  num_frames     INTEGER NOT NULL CHECK (num_frames >= 0),
  UNIQUE (session_id, name)
);
CREATE INDEX sequences_by_subject ON sequences(subject_id);

-- The unique (sequence_id, frame_index) index also serves the foreign key and
-- every "frames of a sequence in order" query.
CREATE TABLE frames (
  id           INTEGER PRIMARY KEY,
  sequence_id  INTEGER NOT NULL REFERENCES sequences(id) ON DELETE CASCADE,
  frame_index  INTEGER NOT NULL CHECK (frame_index >= 0),
  timestamp_s  REAL NOT NULL,
  UNIQUE (sequence_id, frame_index)
);

CREATE TABLE frame_images (
  frame_id    INTEGER NOT NULL REFERENCES frames(id) ON DELETE CASCADE,
  camera_id   INTEGER NOT NULL REFERENCES cameras(id) ON DELETE CASCADE,
  image_path  TEXT NOT NULL,
  status      TEXT NOT NULL CHECK (status IN ('ok', 'missing', 'unreadable')),
  PRIMARY KEY (frame_id, camera_id),
  CHECK (status <> 'ok' OR length(image_path) > 0)
) WITHOUT ROWID;
CREATE INDEX frame_images_by_camera ON frame_images(camera_id);

-- world_from_rig: unit quaternion (w, x, y, z) and translation in metres.
-- The pose columns are NULL exactly when status = 'missing'.
-- covariance: 36 little-endian doubles (row-major 6x6 of [rx ry rz tx ty tz]).
CREATE TABLE rig_poses (
  frame_id             INTEGER PRIMARY KEY REFERENCES frames(id) ON DELETE CASCADE,
  qw REAL, qx REAL, qy REAL, qz REAL,
  tx_m REAL, ty_m REAL, tz_m REAL,
  status               TEXT NOT NULL CHECK (status IN ('ok', 'single_view', 'interpolated', 'missing')),
  num_views            INTEGER NOT NULL CHECK (num_views >= 0),
  num_corners          INTEGER NOT NULL CHECK (num_corners >= 0),
  rms_px               REAL CHECK (rms_px IS NULL OR rms_px >= 0),
  sigma_rotation_rad   REAL CHECK (sigma_rotation_rad IS NULL OR sigma_rotation_rad >= 0),
  sigma_translation_m  REAL CHECK (sigma_translation_m IS NULL OR sigma_translation_m >= 0),
  covariance           BLOB CHECK (covariance IS NULL OR length(covariance) = 288),
  CHECK ((status = 'missing') =
         (qw IS NULL AND qx IS NULL AND qy IS NULL AND qz IS NULL
          AND tx_m IS NULL AND ty_m IS NULL AND tz_m IS NULL)),
  CHECK (qw IS NULL OR abs(qw*qw + qx*qx + qy*qy + qz*qz - 1.0) < 1e-6)
);

-- Label positions from mocap, world frame, metres (label = core/skeleton.h Label).
CREATE TABLE mocap_joints (
  frame_id  INTEGER NOT NULL REFERENCES frames(id) ON DELETE CASCADE,
  source    TEXT NOT NULL CHECK (length(source) > 0),
  label     INTEGER NOT NULL CHECK (label BETWEEN 0 AND 17),
  x_m REAL NOT NULL, y_m REAL NOT NULL, z_m REAL NOT NULL,
  PRIMARY KEY (frame_id, source, label)
) WITHOUT ROWID;

-- 2D labels: the product. camera_id is the fisheye camera the label is for;
-- image_camera_id is the camera whose image holds the pixels (= camera_id for
-- original labels; the other camera for labels mirrored onto this one, which
-- then carry flag bit 4 = mirrored). flags: 1 weak rig pose, 2 interpolated rig
-- pose, 4 mirrored. u/v in pixels (OpenCV convention), NULL only if unlabelled.
-- Visibility: 0 not labelled, 1 occluded, 2 visible (COCO).
-- Labels exist only for fisheye cameras: both camera references are composite
-- foreign keys (id, kind) with the kind fixed to 'fisheye' by a VIRTUAL
-- generated column (stored nowhere), so the check costs no more than the
-- foreign key itself (a trigger doing the same cost ~20 % of the insert rate).
CREATE TABLE labels_2d (
  frame_id         INTEGER NOT NULL REFERENCES frames(id) ON DELETE CASCADE,
  camera_id        INTEGER NOT NULL,
  image_camera_id  INTEGER NOT NULL,
  label            INTEGER NOT NULL CHECK (label BETWEEN 0 AND 17),
  u_px             REAL,
  v_px             REAL,
  visibility       INTEGER NOT NULL CHECK (visibility IN (0, 1, 2)),
  flags            INTEGER NOT NULL CHECK (flags BETWEEN 0 AND 7),
  camera_kind      TEXT GENERATED ALWAYS AS ('fisheye') VIRTUAL,
  PRIMARY KEY (frame_id, camera_id, image_camera_id, label),
  FOREIGN KEY (camera_id, camera_kind) REFERENCES cameras(id, kind) ON DELETE CASCADE,
  FOREIGN KEY (image_camera_id, camera_kind) REFERENCES cameras(id, kind) ON DELETE CASCADE,
  CHECK (visibility = 0 OR (u_px IS NOT NULL AND v_px IS NOT NULL)),
  CHECK (((flags & 4) <> 0) = (image_camera_id <> camera_id))
) WITHOUT ROWID;

CREATE TABLE jobs (
  id           INTEGER PRIMARY KEY,
  name         TEXT NOT NULL UNIQUE CHECK (length(name) > 0),
  params_json  TEXT NOT NULL CHECK (json_valid(params_json)),
  status       TEXT NOT NULL CHECK (status IN ('running', 'done', 'failed')),
  cursor       INTEGER NOT NULL DEFAULT 0 CHECK (cursor >= 0),
  started_at   TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%SZ', 'now')),
  updated_at   TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%SZ', 'now'))
);

-- Augmented samples; reproducible from (job_seed, sample_index) and params.
CREATE TABLE samples (
  id                INTEGER PRIMARY KEY,
  source_frame_id   INTEGER NOT NULL REFERENCES frames(id) ON DELETE CASCADE,
  source_camera_id  INTEGER NOT NULL REFERENCES cameras(id) ON DELETE CASCADE,
  job_id            INTEGER REFERENCES jobs(id) ON DELETE SET NULL,
  job_seed          INTEGER NOT NULL,
  sample_index      INTEGER NOT NULL CHECK (sample_index >= 0),
  params_json       TEXT NOT NULL CHECK (json_valid(params_json)),
  image_path        TEXT NOT NULL CHECK (length(image_path) > 0),
  width_px          INTEGER NOT NULL CHECK (width_px > 0),
  height_px         INTEGER NOT NULL CHECK (height_px > 0),
  UNIQUE (source_frame_id, source_camera_id, job_seed, sample_index)
);
CREATE INDEX samples_by_job ON samples(job_id);

CREATE TABLE sample_labels (
  sample_id   INTEGER NOT NULL REFERENCES samples(id) ON DELETE CASCADE,
  label       INTEGER NOT NULL CHECK (label BETWEEN 0 AND 17),
  u_px        REAL,
  v_px        REAL,
  visibility  INTEGER NOT NULL CHECK (visibility IN (0, 1, 2)),
  PRIMARY KEY (sample_id, label),
  CHECK (visibility = 0 OR (u_px IS NOT NULL AND v_px IS NOT NULL))
) WITHOUT ROWID;

-- One row per (frame, camera or whole frame, check). camera_id NULL = the
-- whole frame; the unique index maps NULL to 0 so re-running a check replaces it.
CREATE TABLE qc_results (
  id          INTEGER PRIMARY KEY,
  frame_id    INTEGER NOT NULL REFERENCES frames(id) ON DELETE CASCADE,
  camera_id   INTEGER REFERENCES cameras(id) ON DELETE CASCADE,
  check_name  TEXT NOT NULL CHECK (length(check_name) > 0),
  value       REAL,
  flagged     INTEGER NOT NULL CHECK (flagged IN (0, 1)),
  message     TEXT NOT NULL DEFAULT ''
);
CREATE UNIQUE INDEX qc_results_key ON qc_results(frame_id, ifnull(camera_id, 0), check_name);
