#!/usr/bin/python3
"""Split the label error of `egocap annotate` into capture's part and the chain's.

Usage: label_error_split.py EGOCAP SESSION WORKDIR [SEQUENCE]

Runs, on a synthetic session (egocap synth, truth/ inside):
  ingest + track-rig  -> WORKDIR/estimated.db   (rig poses estimated by capture)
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
import math
import os
import shutil
import sqlite3
import subprocess
import sys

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


est = f"{work}/estimated.db"
if not os.path.exists(est):
    run("ingest", session, "--db", est)
    try:
        run("track-rig", "--db", est, "--sequence", seq)
    except subprocess.CalledProcessError as e:
        print(f"track-rig failed ({e}); only the truth-rig run is meaningful", file=sys.stderr)
tru = f"{work}/truth_rig.db"
shutil.copy(est, tru)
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


def compare(dbfile):
    db = sqlite3.connect(f"file:{dbfile}?mode=ro", uri=True)
    cams = dict(db.execute("SELECT name, id FROM cameras WHERE kind = 'fisheye'").fetchall())
    errors, confusion, total = [], {}, 0
    for name, cam in sorted(cams.items()):
        truth = json.load(open(f"{session}/truth/{seq}/labels2d_{name}.json"))
        for frame in truth["frames"]:
            rows = db.execute(
                "SELECT l.label, l.u_px, l.v_px, l.visibility FROM labels_2d l"
                " JOIN frames f ON f.id = l.frame_id JOIN sequences s ON s.id = f.sequence_id"
                " WHERE s.name = ? AND f.frame_index = ? AND l.camera_id = ? AND l.image_camera_id = ?",
                (seq, frame["frame"], cam, cam)).fetchall()
            for label, u, v, vis in rows:
                tu, tv, tvis = frame["keypoints"][label]
                total += 1
                confusion[(tvis, vis)] = confusion.get((tvis, vis), 0) + 1
                if vis > 0 and tvis > 0:
                    errors.append(math.hypot(u - tu, v - tv))
    errors.sort()
    pct = lambda q: errors[min(len(errors) - 1, int(q * len(errors)))]
    agree = sum(n for (a, b), n in confusion.items() if a == b)
    conf = " ".join(f"{a}->{b}:{n}" for (a, b), n in sorted(confusion.items()))
    return (f"{total} labels, {len(errors)} labelled in both: mean {sum(errors) / len(errors):.3f} px, median "
            f"{pct(0.5):.3f}, p99 {pct(0.99):.3f}, max {errors[-1]:.3f}; visibility agreement "
            f"{100 * agree / total:.2f} % (truth->ours {conf})")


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
        print(f"{what}, occlusion {'on' if occl else 'off'}: {compare(dbfile)}")
