#!/usr/bin/python3
"""Split the label error of `egocap annotate` into capture's part and the chain's.

Usage: label_error_split.py EGOCAP SESSION WORKDIR [SEQUENCE]

Runs, on a synthetic session (egocap synth, truth/ inside):
  ingest + track-rig  -> WORKDIR/capture.db     (rig poses estimated by capture; kept
                         between runs, delete it after changing capture)
  a copy of it        -> WORKDIR/estimated.db
  a copy of that store whose rig poses are replaced by truth/<seq>/rig_poses.json
                      -> WORKDIR/truth_rig.db   (the chain alone: interpolation,
                         board/camera transforms, projection, body model)
then `egocap annotate` on both (the session's rig calibration, the true mocap
offset from truth/mocap.json, with and without the occlusion test) and prints,
per run, the pixel error against truth/<seq>/labels2d_<camera>.json over labels
both call labelled (mean, median, p99, max), the visibility agreement and the
confusion of visibilities (truth -> ours). Originals only (mirrored rows left out).
"""
import json
import os
import shutil
import sqlite3
import subprocess
import sys

# The statistics are the demo's (scripts/compare_labels.py), with the details on.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "scripts"))
from compare_labels import compare, describe  # noqa: E402

egocap, session, work = sys.argv[1], sys.argv[2], sys.argv[3]
seq = sys.argv[4] if len(sys.argv) > 4 else "walk"
os.makedirs(work, exist_ok=True)


def run(*args):
    subprocess.run([egocap, "--quiet", *args], check=True, stdout=subprocess.DEVNULL)


def mocap_offset():
    m = json.load(open(f"{session}/truth/mocap.json"))["sequences"][seq]
    # Annotate's convention: t_mocap = t_video + offset. Older truth wrote the video
    # time of mocap frame 0 (time_offset_s, = -offset); newer truth writes ours.
    if "mocap_offset_s" in m:
        return m["mocap_offset_s"]
    return -m["time_offset_s"]


base = f"{work}/capture.db"
if not os.path.exists(base):
    run("ingest", session, "--db", base + ".tmp")
    try:
        run("track-rig", "--db", base + ".tmp", "--sequence", seq)
    except subprocess.CalledProcessError as e:
        print(f"track-rig failed ({e}); only the truth-rig run is meaningful", file=sys.stderr)
    os.replace(base + ".tmp", base)
# Fresh copies every run: annotate resumes, and would keep an earlier run's labels.
est, tru = f"{work}/estimated.db", f"{work}/truth_rig.db"
shutil.copy(base, est)
shutil.copy(base, tru)
db = sqlite3.connect(tru)
poses = json.load(open(f"{session}/truth/{seq}/rig_poses.json"))["frames"]
for f in poses:
    (qw, qx, qy, qz), (tx, ty, tz) = f["world_from_rig"]["rotation_wxyz"], f["world_from_rig"]["translation_m"]
    fid = db.execute("SELECT f.id FROM frames f JOIN sequences s ON s.id = f.sequence_id"
                     " WHERE s.name = ? AND f.frame_index = ?", (seq, f["frame"])).fetchone()[0]
    db.execute("INSERT OR REPLACE INTO rig_poses(frame_id, qw, qx, qy, qz, tx_m, ty_m, tz_m, status, num_views,"
               " num_corners, rms_px) VALUES (?, ?, ?, ?, ?, ?, ?, ?, 'ok', 0, 0, 0)",
               (fid, qw, qx, qy, qz, tx, ty, tz))
db.commit()
db.close()


offset = f"{mocap_offset():.9f}"
est_ok = sqlite3.connect(est).execute("SELECT count(*) FROM rig_poses WHERE status != 'missing'").fetchone()[0] > 0
runs = ((est, "estimated rig poses"), (tru, "truth rig poses")) if est_ok else ((tru, "truth rig poses"),)
for dbfile, what in runs:
    for occl in (False, True):  # occlusion last: the stores keep the full labels
        args = ["annotate", "--db", dbfile, "--mapping", "captury", "--units", "mm", "--axes", "zxy",
                "--mocap-offset", offset]
        if not occl:
            args.append("--no-occlusion")
        run(*args)
        print(f"{what}, occlusion {'on' if occl else 'off'}: {describe(compare(dbfile, session, seq), 3, True)}")
