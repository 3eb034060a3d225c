-- Schema version 4: the bundled tracker's body poses (egocap track-body,
-- validate/track_body.h). One row per frame and source ('tracker'):
--   theta_json   the 37 twist parameters, radians, tracker/body_model.h order
--                (a JSON array: readable with any SQLite client);
--   rig_from_head the head frame the skeleton hangs from, in the rig frame
--                (quaternion wxyz, metres);
--   the energy's terms at the solved pose (tracker/energy.h), the iterations
--   the solve took and whether it met its tolerance;
--   settings_json the tracker options the row was made with (a rerun with other
--                settings replaces it, with the same settings skips it).
-- The tracker's 3D joints go to mocap_joints with source 'tracker' (world
-- frame, like the mocap's).
CREATE TABLE body_poses (
  frame_id        INTEGER NOT NULL REFERENCES frames(id) ON DELETE CASCADE,
  source          TEXT NOT NULL CHECK (length(source) > 0),
  theta_json      TEXT NOT NULL CHECK (json_valid(theta_json) AND json_array_length(theta_json) = 37),
  qw REAL NOT NULL, qx REAL NOT NULL, qy REAL NOT NULL, qz REAL NOT NULL,
  tx_m REAL NOT NULL, ty_m REAL NOT NULL, tz_m REAL NOT NULL,
  energy_colour    REAL NOT NULL,
  energy_detection REAL NOT NULL,
  energy_pose      REAL NOT NULL,
  energy_smooth    REAL NOT NULL,
  iterations       INTEGER NOT NULL CHECK (iterations >= 0),
  converged        INTEGER NOT NULL CHECK (converged IN (0, 1)),
  settings_json    TEXT NOT NULL CHECK (json_valid(settings_json)),
  PRIMARY KEY (frame_id, source),
  CHECK (abs(qw*qw + qx*qx + qy*qy + qz*qz - 1.0) < 1e-6)
) WITHOUT ROWID;
