#!/usr/bin/python3
"""Rig-pose accuracy of `egocap track-rig` against the studio's truth.

Usage: compare_rig.py DB SESSION_DIR [SEQUENCE]   (SEQUENCE defaults to walk)
Reads the rig_poses rows of SEQUENCE from the store DB and
SESSION_DIR/truth/<seq>/rig_poses.json (world_from_rig per frame, written by
`egocap synth`), and prints, per status (ok = several views, single_view,
interpolated), the number of frames and the median / 95th percentile / max of
the translation error (mm) and of the rotation error (degrees, the angle of
truth^-1 * estimate). Missing frames are counted. Exits non-zero when the
store holds no pose for the sequence.

The rig frame is a convention (calibrate rig, without a rig file, puts its
origin midway between the fisheye cameras, with the board's axes; synth's has
other axes): each estimate is taken into the true rig frame through the board,
which both share, world_from_rig_est * rig_from_board_est * board_from_rig_true
(rig_from_board_est from the rig file SESSION_DIR/session.json names, identity
without one; the true one from truth/rig.json).
"""
import json
import math
import sqlite3
import sys

from rigid import compose, from_json, inverse, quat_angle_deg


def rig_from_board(rig_file):
    with open(rig_file) as f:
        return from_json(json.load(f)["rig_from_board"])


def estimate_to_true_rig(session_dir):
    """rig_from_board_est * board_from_rig_true: a stored rig pose into the true rig frame."""
    with open(f"{session_dir}/session.json") as f:
        manifest = json.load(f)
    est = ((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    if "rig" in manifest:
        path = manifest["rig"]
        est = rig_from_board(path if path.startswith("/") else f"{session_dir}/{path}")
    return compose(est, inverse(rig_from_board(f"{session_dir}/truth/rig.json")))


def quantile(values, q):
    v = sorted(values)
    if not v:
        return float("nan")
    pos = q * (len(v) - 1)
    i = int(pos)
    f = pos - i
    return v[i] * (1 - f) + v[i + 1] * f if i + 1 < len(v) else v[i]


def compare(db_file, session_dir, seq):
    """{status: [(frame, t_mm, r_deg)]} and the number of missing frames."""
    with open(f"{session_dir}/truth/{seq}/rig_poses.json") as f:
        truth = {fr["frame"]: fr["world_from_rig"] for fr in json.load(f)["frames"]}
    con = sqlite3.connect(f"file:{db_file}?mode=ro", uri=True)
    rows = con.execute(
        "SELECT f.frame_index, r.status, r.qw, r.qx, r.qy, r.qz, r.tx_m, r.ty_m, r.tz_m FROM rig_poses r"
        " JOIN frames f ON f.id = r.frame_id JOIN sequences s ON s.id = f.sequence_id"
        " WHERE s.name = ? ORDER BY f.frame_index", (seq,)).fetchall()
    if not rows:
        sys.exit(f"compare_rig: {db_file} holds no rig pose for sequence '{seq}' (run egocap track-rig first)")
    to_true_rig = estimate_to_true_rig(session_dir)
    by_status, missing = {}, 0
    for frame, status, qw, qx, qy, qz, tx, ty, tz in rows:
        if status == "missing":
            missing += 1
            continue
        if frame not in truth:
            sys.exit(f"compare_rig: frame {frame} of '{seq}' is not in {session_dir}/truth/{seq}/rig_poses.json")
        t = truth[frame]
        q, p = compose(((qw, qx, qy, qz), (tx, ty, tz)), to_true_rig)
        t_mm = 1e3 * math.dist(p, t["translation_m"])
        r_deg = quat_angle_deg(q, t["rotation_wxyz"])
        by_status.setdefault(status, []).append((frame, t_mm, r_deg))
    return by_status, missing


def main():
    if len(sys.argv) not in (3, 4):
        sys.exit(__doc__)
    db, session = sys.argv[1], sys.argv[2]
    seq = sys.argv[3] if len(sys.argv) == 4 else "walk"
    by_status, missing = compare(db, session, seq)
    print(f"rig poses of '{seq}' vs truth ({missing} frames missing)")
    for status in ("ok", "single_view", "interpolated"):
        e = by_status.get(status, [])
        if not e:
            continue
        t = [x[1] for x in e]
        r = [x[2] for x in e]
        print(f"  {status:12s} {len(e):4d} frames  translation median {quantile(t, .5):.3f} mm, p95 {quantile(t, .95):.3f},"
              f" max {max(t):.3f}   rotation median {quantile(r, .5):.4f} deg, p95 {quantile(r, .95):.4f},"
              f" max {max(r):.4f}")


if __name__ == "__main__":
    main()
