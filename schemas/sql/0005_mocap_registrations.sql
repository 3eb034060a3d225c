-- Schema version 5: the mocap's registration to the studio per capture
-- sequence (egocap register-mocap, annotate/mocap_registration.h), which
-- annotate uses instead of --mocap-offset and --axes:
--   offset_s          t_mocap = t_video + offset_s, seconds;
--   world_from_mocap  x_world = scale * R * x_mocap + t: R as a quaternion
--                     (wxyz), t in metres, scale 1 unless it was estimated;
--   the 1-sigma uncertainties (NULL where the frames left a direction free);
--   rms_m, samples_used: how well the mocap's head followed the rig, over how many mocap samples;
--   mocap_source      the mocap file it was made from (a new file is a new
--                     registration);
--   result_json       the whole result (MocapRegistrationResult::to_json), and
--   settings_json     the options it was made with.
CREATE TABLE mocap_registrations (
  sequence_id     INTEGER PRIMARY KEY REFERENCES sequences(id) ON DELETE CASCADE,
  offset_s        REAL NOT NULL,
  qw REAL NOT NULL, qx REAL NOT NULL, qy REAL NOT NULL, qz REAL NOT NULL,
  tx_m REAL NOT NULL, ty_m REAL NOT NULL, tz_m REAL NOT NULL,
  scale           REAL NOT NULL CHECK (scale > 0),
  sigma_offset_s      REAL,
  sigma_rotation_rad  REAL,
  sigma_translation_m REAL,
  rms_m           REAL NOT NULL CHECK (rms_m >= 0),
  samples_used     INTEGER NOT NULL CHECK (samples_used > 0),
  mocap_source    TEXT NOT NULL,
  result_json     TEXT NOT NULL CHECK (json_valid(result_json)),
  settings_json   TEXT NOT NULL CHECK (json_valid(settings_json)),
  CHECK (abs(qw*qw + qx*qx + qy*qy + qz*qz - 1.0) < 1e-6)
);
