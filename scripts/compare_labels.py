#!/usr/bin/python3
"""Label accuracy of a demo run against the studio's truth.

Usage: compare_labels.py DEMO_OUT [SEQUENCE]
Reads DEMO_OUT/labels.db (the store after `egocap annotate`) and
DEMO_OUT/session/truth/<seq>/labels2d_<camera>.json, and prints, over the
original (not mirrored) labels: pixel error where both label a point, and
COCO visibility agreement. Truth comes from the noise-free body; the store's
labels from the noisy mocap and the estimated rig poses, so the error shows
what a lab would get.
"""
import json
import math
import sqlite3
import sys

root = sys.argv[1]
seq = sys.argv[2] if len(sys.argv) > 2 else "walk"
db = sqlite3.connect(f"file:{root}/labels.db?mode=ro", uri=True)
cameras = dict(db.execute("SELECT name, id FROM cameras WHERE kind = 'fisheye'").fetchall())
errors, agree, total = [], 0, 0
for name, cam_id in sorted(cameras.items()):
    truth = json.load(open(f"{root}/session/truth/{seq}/labels2d_{name}.json"))
    for frame in truth["frames"]:
        rows = db.execute(
            "SELECT l.label, l.u_px, l.v_px, l.visibility FROM labels_2d l"
            " JOIN frames f ON f.id = l.frame_id JOIN sequences s ON s.id = f.sequence_id"
            " WHERE s.name = ? AND f.frame_index = ? AND l.camera_id = ? AND l.image_camera_id = ?",
            (seq, frame["frame"], cam_id, cam_id)).fetchall()
        for label, u, v, vis in rows:
            tu, tv, tvis = frame["keypoints"][label]
            total += 1
            agree += vis == tvis
            if vis > 0 and tvis > 0:
                errors.append(math.hypot(u - tu, v - tv))
if not errors:
    sys.exit(f"{root}: no labels to compare (did annotate run?)")
errors.sort()
pct = lambda q: errors[min(len(errors) - 1, int(q * len(errors)))]
print(f"labels vs truth ({seq}, {total} labels, {len(errors)} labelled in both): mean {sum(errors) / len(errors):.2f} px,"
      f" median {pct(0.5):.2f} px, p99 {pct(0.99):.2f} px; visibility agreement {100 * agree / total:.1f} %")
