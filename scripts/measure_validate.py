#!/usr/bin/python3
"""Detection and false-alarm rates of `egocap validate` (issue 19) on
annotated label stores, faults put into copies of them at known frames.

Usage: measure_validate.py STORE.db [STORE.db ...]
  (EGOCAP=path/to/egocap; default build/cli/egocap)

Each store is an annotated sequence (after track-rig and annotate, e.g. the
labels.db of scripts/measure_blind.sh). Per store:
  clean      validate as it is: the frames flagged (every check);
  then, per fault kind and size, a copy with the fault at K frames spread over
  the sequence (at least 9 apart, away from its ends), validated with
  --no-images; a fault counts as detected when ITS check flags ITS frame,
  and every other frame flagged by any check, outside ± 3 frames of a fault,
  is a false alarm.
Faults (written into the store's rows, as the stage before would have):
  rig_mm / rig_deg   the frame's rig pose moved (random direction) / turned (random axis);
  spike_cm           one label (random, not the head) moved in a random direction;
  zeroed             one label at the studio's origin (a dropout written as 0 0 0);
  frozen             one label holding the previous frame's position for 3 frames
                     (the fault frames are the 2nd and 3rd);
  swap               the left and right labels exchanged at that frame.
The last column: the faults tracker_agreement flags too (0 unless track-body
ran on the store: its joints are the images' evidence, left as they were).
The clock offset and the image checks are measured through the product's
chain in tests/e2e/validate_faults_test.cpp, not here (an offset needs annotate
to run again).
"""
import json
import math
import os
import random
import shutil
import sqlite3
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
EGOCAP = os.environ.get("EGOCAP", os.path.join(HERE, "..", "build", "cli", "egocap"))
K = 20
FLIP = [0, 1, 6, 7, 8, 9, 2, 3, 4, 5, 14, 15, 16, 17, 10, 11, 12, 13]
CHECK = {"rig_mm": "rig_glitch", "rig_deg": "rig_glitch", "spike_cm": "mocap_joint", "zeroed": "mocap_joint",
         "frozen": "mocap_joint", "swap": "left_right_swap"}
CASES = [("rig_mm", 3), ("rig_mm", 5), ("rig_mm", 8), ("rig_mm", 10), ("rig_deg", 0.5), ("rig_deg", 1), ("rig_deg", 2),
         ("spike_cm", 3), ("spike_cm", 6), ("spike_cm", 10), ("spike_cm", 20), ("zeroed", 0), ("frozen", 0), ("swap", 0)]


def validate(db):
    out = db + ".json"
    subprocess.run([EGOCAP, "-q", "validate", "--db", db, "--no-images", "--json", out], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    with open(out) as f:
        seq = json.load(f)["sequences"][0]
    flagged = {}
    for v in seq["flagged"]:
        flagged.setdefault(v["frame"], set()).add(v["check"])
    return seq["frames_scored"], flagged


def unit(rng):
    while True:
        v = [rng.gauss(0, 1) for _ in range(3)]
        n = math.sqrt(sum(x * x for x in v))
        if n > 1e-6:
            return [x / n for x in v]


def qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)


def inject(db, kind, size, frames, rng):
    c = sqlite3.connect(db)
    ids = dict(c.execute("SELECT frame_index, id FROM frames WHERE sequence_id = "
                         "(SELECT id FROM sequences WHERE kind = 'capture' ORDER BY id LIMIT 1)").fetchall())
    fault_frames = []
    for f in frames:
        fid = ids[f]
        if kind in ("rig_mm", "rig_deg"):
            row = c.execute("SELECT qw, qx, qy, qz, tx_m, ty_m, tz_m FROM rig_poses WHERE frame_id = ?", (fid,)).fetchone()
            q, t = row[:4], list(row[4:])
            if kind == "rig_mm":
                d = unit(rng)
                t = [t[i] + 1e-3 * size * d[i] for i in range(3)]
            else:
                a = unit(rng)
                h = math.radians(size) / 2
                q = qmul(q, (math.cos(h), a[0] * math.sin(h), a[1] * math.sin(h), a[2] * math.sin(h)))
            c.execute("UPDATE rig_poses SET qw=?, qx=?, qy=?, qz=?, tx_m=?, ty_m=?, tz_m=? WHERE frame_id=?",
                      (*q, *t, fid))
            fault_frames.append(f)
        elif kind in ("spike_cm", "zeroed"):
            label = rng.randrange(1, 18)
            x, y, z = c.execute("SELECT x_m, y_m, z_m FROM mocap_joints WHERE frame_id=? AND label=? AND source LIKE "
                                "'mocap:%'", (fid, label)).fetchone()
            if kind == "spike_cm":
                d = unit(rng)
                x, y, z = x + 0.01 * size * d[0], y + 0.01 * size * d[1], z + 0.01 * size * d[2]
            else:
                x, y, z = 0.0, 0.0, 0.0
            c.execute("UPDATE mocap_joints SET x_m=?, y_m=?, z_m=? WHERE frame_id=? AND label=? AND source LIKE 'mocap:%'",
                      (x, y, z, fid, label))
            fault_frames.append(f)
        elif kind == "frozen":
            label = rng.randrange(1, 18)
            held = c.execute("SELECT x_m, y_m, z_m FROM mocap_joints WHERE frame_id=? AND label=? AND source LIKE "
                             "'mocap:%'", (fid, label)).fetchone()
            for g in (f + 1, f + 2):
                c.execute("UPDATE mocap_joints SET x_m=?, y_m=?, z_m=? WHERE frame_id=? AND label=? AND source LIKE "
                          "'mocap:%'", (*held, ids[g], label))
                fault_frames.append(g)
        elif kind == "swap":
            rows = c.execute("SELECT label, x_m, y_m, z_m FROM mocap_joints WHERE frame_id=? AND source LIKE 'mocap:%'",
                             (fid,)).fetchall()
            pos = {r[0]: r[1:] for r in rows}
            for label, p in pos.items():
                c.execute("UPDATE mocap_joints SET x_m=?, y_m=?, z_m=? WHERE frame_id=? AND label=? AND source LIKE "
                          "'mocap:%'", (*pos[FLIP[label]], fid, label))
            fault_frames.append(f)
    c.commit()
    c.close()
    return fault_frames


def main():
    stores = sys.argv[1:]
    if not stores:
        sys.exit(__doc__)
    work = tempfile.mkdtemp(prefix="measure_validate_")
    totals = {}
    clean_flagged = clean_scored = 0
    try:
        for s_index, store in enumerate(stores):
            base = os.path.join(work, f"s{s_index}.db")
            shutil.copy(store, base)
            scored, flagged = validate(base)
            clean_scored += scored
            clean_flagged += len(flagged)
            print(f"{store}: clean, {len(flagged)} of {scored} frames flagged "
                  f"{sorted((f, sorted(c)) for f, c in flagged.items())[:5]}")
            n_frames = scored
            for kind, size in CASES:
                rng = random.Random(f"{s_index}-{kind}-{size}")
                spacing = (n_frames - 24) // K
                frames = [12 + i * spacing + rng.randrange(0, max(1, spacing - 8)) for i in range(K)]
                db = os.path.join(work, f"s{s_index}-{kind}-{size}.db")
                shutil.copy(base, db)
                fault_frames = inject(db, kind, size, frames, rng)
                _, flagged = validate(db)
                hit = sum(1 for f in fault_frames if CHECK[kind] in flagged.get(f, ()))
                by_tracker = sum(1 for f in fault_frames if "tracker_agreement" in flagged.get(f, ()))
                near = set()
                for f in fault_frames:
                    near.update(range(f - 3, f + 4))
                false = sum(1 for f in flagged if f not in near)
                t = totals.setdefault((kind, size), [0, 0, 0, 0, 0])
                t[0] += hit
                t[1] += len(fault_frames)
                t[2] += false
                t[3] += scored - len(near & set(range(scored)))
                t[4] += by_tracker
    finally:
        shutil.rmtree(work)
    print(f"\nclean: {clean_flagged} of {clean_scored} frames flagged ({100.0 * clean_flagged / clean_scored:.2f} %)")
    print(f"{'fault':<12} {'size':>6}  {'detected':>14}  {'false alarms':>18}  {'tracker_agreement':>18}")
    for (kind, size), (hit, n, false, others, by_tracker) in totals.items():
        unit_name = {"rig_mm": "mm", "rig_deg": "deg", "spike_cm": "cm"}.get(kind, "")
        print(f"{kind:<12} {size:>4}{unit_name:<3} {hit:>4}/{n:<4} {100.0 * hit / n:5.1f} %  "
              f"{false:>4}/{others:<5} {100.0 * false / max(1, others):5.2f} %  "
              f"{by_tracker:>4}/{n:<4} {100.0 * by_tracker / n:5.1f} %")


if __name__ == "__main__":
    main()
