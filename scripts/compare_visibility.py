#!/usr/bin/python3
"""annotate's visibility against a synth session's truth visibility, per label and camera.

Usage: compare_visibility.py LABELS_DB SESSION_DIR [SEQUENCE]

Reads the store after `egocap annotate` and SESSION_DIR/truth/<seq>/labels2d_<camera>.json.
Every record is compared: the originals of each fisheye camera, and the mirrored
records (camera_id = the camera they are mirrored onto, image_camera_id = the
camera whose image they come from; label l of a mirrored record is label
kLabelFlip[l] of the source camera's truth, annotate/labels.h mirror_labels).
Counted: records whose truth label lies inside the lens (truth visibility 1 or 2)
and that annotate labels too (1 or 2); those annotate leaves at 0 are reported
apart. "Stable": the truth's class does not change when every occluder grows or
shrinks by 1 cm (labels2d visibility_occluders_grown_1cm / _shrunk_1cm, written
by `egocap synth --body surface`); a session without them has no stable column.
"""
import json
import sqlite3
import sys

LABELS = ["head", "neck", "right_shoulder", "right_elbow", "right_wrist", "right_hand",
          "left_shoulder", "left_elbow", "left_wrist", "left_hand", "right_hip", "right_knee",
          "right_ankle", "right_foot", "left_hip", "left_knee", "left_ankle", "left_foot"]
FLIP = [0, 1, 6, 7, 8, 9, 2, 3, 4, 5, 14, 15, 16, 17, 10, 11, 12, 13]


class Tally:
    def __init__(self):
        self.n = self.agree = 0
        self.n_stable = self.agree_stable = 0
        self.annotate_zero = 0
        self.confusion = {}  # (truth, ours) -> count

    def add(self, truth, ours, stable):
        if ours == 0:
            self.annotate_zero += 1
            return
        self.n += 1
        self.agree += truth == ours
        self.confusion[(truth, ours)] = self.confusion.get((truth, ours), 0) + 1
        if stable is not None and stable:
            self.n_stable += 1
            self.agree_stable += truth == ours

    def merge(self, other):
        self.n += other.n
        self.agree += other.agree
        self.n_stable += other.n_stable
        self.agree_stable += other.agree_stable
        self.annotate_zero += other.annotate_zero
        for k, v in other.confusion.items():
            self.confusion[k] = self.confusion.get(k, 0) + v


def pct(a, n):
    return f"{100.0 * a / n:5.1f}" if n else "    -"


def compare(db_file, session_dir, seq):
    """{group name: [Tally per label]}, groups: each camera's originals and each mirrored pair."""
    db = sqlite3.connect(f"file:{db_file}?mode=ro", uri=True)
    cameras = dict(db.execute("SELECT id, name FROM cameras WHERE kind = 'fisheye'").fetchall())
    truth = {}
    for cam_id, name in cameras.items():
        with open(f"{session_dir}/truth/{seq}/labels2d_{name}.json") as f:
            truth[cam_id] = {fr["frame"]: fr for fr in json.load(f)["frames"]}
    rows = db.execute(
        "SELECT f.frame_index, l.camera_id, l.image_camera_id, l.label, l.visibility FROM labels_2d l"
        " JOIN frames f ON f.id = l.frame_id JOIN sequences s ON s.id = f.sequence_id WHERE s.name = ?",
        (seq,)).fetchall()
    db.close()
    groups = {}
    for frame, cam, image_cam, label, vis in rows:
        mirrored = cam != image_cam
        name = f"{cameras[cam]} (mirrored from {cameras[image_cam]})" if mirrored else cameras[cam]
        tallies = groups.setdefault(name, [Tally() for _ in LABELS])
        fr = truth[image_cam].get(frame)
        if fr is None:
            continue
        src = FLIP[label] if mirrored else label
        tvis = fr["keypoints"][src][2]
        if tvis == 0:
            continue
        stable = None
        if "visibility_occluders_grown_1cm" in fr:
            stable = (fr["visibility_occluders_grown_1cm"][src] == tvis and
                      fr["visibility_occluders_shrunk_1cm"][src] == tvis)
        tallies[label].add(tvis, vis, stable)
    return groups


def report(groups, title):
    print(title)
    names = sorted(groups)
    head = f"{'label':16s}" + "".join(f" | {n[:34]:>34s}" for n in names)
    print(head)
    print(f"{'':16s}" + "".join(f" | {'agree %   (n)  stable %   (n)':>34s}" for _ in names))
    for l, label in enumerate(LABELS):
        line = f"{label:16s}"
        for n in names:
            t = groups[n][l]
            line += f" | {pct(t.agree, t.n)} {t.n:5d}     {pct(t.agree_stable, t.n_stable)} {t.n_stable:5d}  "
        print(line)
    total = Tally()
    for n in names:
        cam = Tally()
        for t in groups[n]:
            cam.merge(t)
        total.merge(cam)
        conf = " ".join(f"{a}->{b}:{c}" for (a, b), c in sorted(cam.confusion.items()))
        print(f"{n}: agreement {pct(cam.agree, cam.n)} % of {cam.n}, 1 cm-stable {pct(cam.agree_stable, cam.n_stable)}"
              f" % of {cam.n_stable}; truth->annotate {conf}; annotate 0 where truth in lens: {cam.annotate_zero}")
    conf = " ".join(f"{a}->{b}:{c}" for (a, b), c in sorted(total.confusion.items()))
    print(f"ALL: agreement {pct(total.agree, total.n)} % of {total.n}, 1 cm-stable {pct(total.agree_stable, total.n_stable)}"
          f" % of {total.n_stable}; truth->annotate {conf}; annotate 0 where truth in lens: {total.annotate_zero}")
    return total


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    seq = sys.argv[3] if len(sys.argv) > 3 else "walk"
    g = compare(sys.argv[1], sys.argv[2], seq)
    if not g:
        sys.exit(f"{sys.argv[1]}: no labels of sequence {seq} (did annotate run?)")
    report(g, f"visibility: {sys.argv[1]} vs {sys.argv[2]}/truth ({seq})")
