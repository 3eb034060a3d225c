#!/usr/bin/python3
"""Label accuracy of a demo run against the studio's truth.

Usage: compare_labels.py DEMO_OUT [SEQUENCE]
Reads DEMO_OUT/labels.db (the store after `egocap annotate`) and
DEMO_OUT/session/truth/<seq>/labels2d_<camera>.json, and prints, over the
original (not mirrored) labels: pixel error where both label a point, and
COCO visibility agreement. Truth comes from the noise-free body; the store's
labels from the noisy mocap and the estimated rig poses, so the error shows
what a lab would get.

Also a module: compare() and describe() are what annotate/tools/label_error_split.py
reports with.
"""
import json
import math
import sqlite3
import sys


class Comparison:
    """Pixel errors (sorted) over labels both call labelled, and the visibility
    confusion {(truth, ours): count} over every original label."""

    def __init__(self):
        self.errors, self.confusion, self.total = [], {}, 0

    def percentile(self, q):
        return self.errors[min(len(self.errors) - 1, int(q * len(self.errors)))]

    def mean(self):
        return sum(self.errors) / len(self.errors)

    def agreement(self):
        return sum(n for (a, b), n in self.confusion.items() if a == b) / self.total


def compare(db_file, session_dir, seq):
    """Compares the fisheye labels of `seq` in the store `db_file` with
    session_dir/truth/<seq>/labels2d_<camera>.json."""
    db = sqlite3.connect(f"file:{db_file}?mode=ro", uri=True)
    cameras = dict(db.execute("SELECT name, id FROM cameras WHERE kind = 'fisheye'").fetchall())
    c = Comparison()
    for name, cam_id in sorted(cameras.items()):
        with open(f"{session_dir}/truth/{seq}/labels2d_{name}.json") as f:
            truth = json.load(f)
        for frame in truth["frames"]:
            rows = db.execute(
                "SELECT l.label, l.u_px, l.v_px, l.visibility FROM labels_2d l"
                " JOIN frames f ON f.id = l.frame_id JOIN sequences s ON s.id = f.sequence_id"
                " WHERE s.name = ? AND f.frame_index = ? AND l.camera_id = ? AND l.image_camera_id = ?",
                (seq, frame["frame"], cam_id, cam_id)).fetchall()
            for label, u, v, vis in rows:
                tu, tv, tvis = frame["keypoints"][label]
                c.total += 1
                c.confusion[(tvis, vis)] = c.confusion.get((tvis, vis), 0) + 1
                if vis > 0 and tvis > 0:
                    c.errors.append(math.hypot(u - tu, v - tv))
    db.close()
    c.errors.sort()
    return c


def describe(c, digits=2, details=False):
    text = (f"{c.total} labels, {len(c.errors)} labelled in both: mean {c.mean():.{digits}f} px,"
            f" median {c.percentile(0.5):.{digits}f} px, p99 {c.percentile(0.99):.{digits}f} px")
    if details:
        text += f", max {c.errors[-1]:.{digits}f} px"
    text += f"; visibility agreement {100 * c.agreement():.{digits - 1}f} %"
    if details:
        text += " (truth->ours " + " ".join(f"{a}->{b}:{n}" for (a, b), n in sorted(c.confusion.items())) + ")"
    return text


if __name__ == "__main__":
    root = sys.argv[1]
    seq = sys.argv[2] if len(sys.argv) > 2 else "walk"
    result = compare(f"{root}/labels.db", f"{root}/session", seq)
    if not result.errors:
        sys.exit(f"{root}: no labels to compare (did annotate run?)")
    print(f"labels vs truth ({seq}): {describe(result)}")
