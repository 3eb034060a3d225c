-- Schema version 6: the two tables every bulk stage fills (labels_2d by
-- annotate, sample_labels by augment) keep their constraints, with visibility's
-- written as an OR of equalities instead of IN (0, 1, 2). The meaning is the
-- same (1.5 or 3 is still refused), but SQLite evaluates an IN list inside a
-- CHECK through an ephemeral table for every row: on labels_2d it cost a third
-- of the insert rate (bench/store.cpp: ~0.65 -> ~1 M rows/s with every other
-- constraint kept). SQLite cannot alter a CHECK, so each table is rebuilt
-- (create, copy, drop, rename; nothing references either table, and neither
-- has an index or trigger of its own).
CREATE TABLE labels_2d_v6 (
  frame_id         INTEGER NOT NULL REFERENCES frames(id) ON DELETE CASCADE,
  camera_id        INTEGER NOT NULL,
  image_camera_id  INTEGER NOT NULL,
  label            INTEGER NOT NULL CHECK (label BETWEEN 0 AND 17),
  u_px             REAL,
  v_px             REAL,
  visibility       INTEGER NOT NULL CHECK (visibility = 0 OR visibility = 1 OR visibility = 2),
  flags            INTEGER NOT NULL CHECK (flags BETWEEN 0 AND 7),
  camera_kind      TEXT GENERATED ALWAYS AS ('fisheye') VIRTUAL,
  PRIMARY KEY (frame_id, camera_id, image_camera_id, label),
  FOREIGN KEY (camera_id, camera_kind) REFERENCES cameras(id, kind) ON DELETE CASCADE,
  FOREIGN KEY (image_camera_id, camera_kind) REFERENCES cameras(id, kind) ON DELETE CASCADE,
  CHECK (visibility = 0 OR (u_px IS NOT NULL AND v_px IS NOT NULL)),
  CHECK (((flags & 4) <> 0) = (image_camera_id <> camera_id))
) WITHOUT ROWID;
INSERT INTO labels_2d_v6(frame_id, camera_id, image_camera_id, label, u_px, v_px, visibility, flags)
  SELECT frame_id, camera_id, image_camera_id, label, u_px, v_px, visibility, flags FROM labels_2d;
DROP TABLE labels_2d;
ALTER TABLE labels_2d_v6 RENAME TO labels_2d;

CREATE TABLE sample_labels_v6 (
  sample_id   INTEGER NOT NULL REFERENCES samples(id) ON DELETE CASCADE,
  label       INTEGER NOT NULL CHECK (label BETWEEN 0 AND 17),
  u_px        REAL,
  v_px        REAL,
  visibility  INTEGER NOT NULL CHECK (visibility = 0 OR visibility = 1 OR visibility = 2),
  PRIMARY KEY (sample_id, label),
  CHECK (visibility = 0 OR (u_px IS NOT NULL AND v_px IS NOT NULL))
) WITHOUT ROWID;
INSERT INTO sample_labels_v6(sample_id, label, u_px, v_px, visibility)
  SELECT sample_id, label, u_px, v_px, visibility FROM sample_labels;
DROP TABLE sample_labels;
ALTER TABLE sample_labels_v6 RENAME TO sample_labels;
