#!/usr/bin/env python3
"""The tracker's 3D joints (egocap track-body) and annotate's mocap joints against
a synth session's truth: mean / max distance over the 17 labels the paper averages
(head excluded), per frame and overall. Distances are the same in the world and in
the head frame (one rigid transform). Usage: compare_body.py labels.db SESSION_DIR SEQ
"""
import json, sqlite3, sys, math
db, session, seq = sys.argv[1], sys.argv[2], sys.argv[3]
truth = json.load(open(f"{session}/truth/{seq}/labels3d.json"))
tf = {f["frame"]: f["points_m"] for f in truth["frames"]}
con = sqlite3.connect(db)
rows = con.execute("select f.frame_index, j.label, j.x_m, j.y_m, j.z_m, j.source from mocap_joints j "
                   "join frames f on f.id = j.frame_id join sequences s on s.id = f.sequence_id "
                   "where s.name = ?", (seq,)).fetchall()
for source in ("tracker", "mocap"):
    errs = {}
    for fi, l, x, y, z, src in rows:
        if not src.startswith(source) or l == 0:
            continue
        errs.setdefault(fi, []).append(math.dist((x, y, z), tf[fi][l]))
    means = [sum(e) / len(e) for e in errs.values()]
    if "-v" in sys.argv:
        for fi in sorted(errs):
            print(f"{source} frame {fi}: mean {1e3 * sum(errs[fi]) / len(errs[fi]):.1f} mm, max {1e3 * max(errs[fi]):.1f} mm")
    if means:
        allv = [v for e in errs.values() for v in e]
        print(f"{seq} {source}: {len(errs)} frames, mean joint error {1e3 * sum(means) / len(means):.1f} mm "
              f"(per-frame worst {1e3 * max(means):.1f} mm, largest single {1e3 * max(allv):.1f} mm)")
