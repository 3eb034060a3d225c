#!/usr/bin/python3
"""Two label stores of one scene, label by label (a video session against its stills session).

Usage: compare_label_stores.py DB_A DB_B [SEQUENCE]   (SEQUENCE defaults to walk)
Pairs the original (not mirrored) 2D labels of SEQUENCE by frame index, camera
name, label and flags, and prints the count, the mean / median / p99 / max
pixel distance between the pairs both label (visibility > 0), and the share of
labels whose visibility is the same in both. Exits non-zero when a store holds
no label for the sequence or the two share none.
"""
import math
import sqlite3
import sys


def labels(db_file, seq):
    con = sqlite3.connect(f"file:{db_file}?mode=ro", uri=True)
    rows = con.execute(
        "SELECT f.frame_index, c.name, l.label, l.flags, l.u_px, l.v_px, l.visibility FROM labels_2d l"
        " JOIN frames f ON f.id = l.frame_id JOIN sequences s ON s.id = f.sequence_id"
        " JOIN cameras c ON c.id = l.camera_id WHERE s.name = ? AND l.image_camera_id = l.camera_id", (seq,)).fetchall()
    if not rows:
        sys.exit(f"compare_label_stores: {db_file} holds no label for sequence '{seq}' (run egocap annotate first)")
    return {(f, c, lab, fl): (u, v, vis) for f, c, lab, fl, u, v, vis in rows}


def main():
    if len(sys.argv) not in (3, 4):
        sys.exit(__doc__)
    seq = sys.argv[3] if len(sys.argv) == 4 else "walk"
    a, b = labels(sys.argv[1], seq), labels(sys.argv[2], seq)
    shared = [k for k in a if k in b]
    if not shared:
        sys.exit("compare_label_stores: the two stores share no label (another scene?)")
    both = [k for k in shared if a[k][2] > 0 and b[k][2] > 0 and a[k][0] is not None and b[k][0] is not None]
    d = sorted(math.hypot(a[k][0] - b[k][0], a[k][1] - b[k][1]) for k in both)
    same = sum(1 for k in shared if a[k][2] == b[k][2])
    print(f"labels of '{seq}': {len(a)} and {len(b)}, {len(shared)} paired, {len(both)} labelled in both: "
          f"mean {sum(d) / len(d):.3f} px, median {d[len(d) // 2]:.3f} px, p99 {d[min(len(d) - 1, int(0.99 * len(d)))]:.3f} px, "
          f"max {d[-1]:.3f} px; same visibility {100.0 * same / len(shared):.1f} %")


if __name__ == "__main__":
    main()
