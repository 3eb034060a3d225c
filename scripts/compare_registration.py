#!/usr/bin/python3
"""The mocap registration of `egocap register-mocap` against the studio's truth.

Usage: compare_registration.py DB SESSION_DIR [SEQUENCE]   (default: walk)
Reads the mocap_registrations row of SEQUENCE from the store DB and
SESSION_DIR/truth/mocap.json (mocap_offset_s, world_from_mocap: written by
`egocap synth`), and prints the offset error (ms), the rotation error of
world_from_mocap (degrees), its translation error (mm), the scale, and the
alignment error where it matters, at the subject: the largest distance
between a true 3D label of SESSION_DIR/truth/<seq>/labels3d.json and the
same mocap point placed by the estimated world instead of the true one.
Each figure is printed with the registration's own 1-sigma. Exits non-zero
when the store holds no registration for the sequence.
"""
import json
import math
import sqlite3
import sys

from rigid import quat_angle_deg, rotate


def compare(db_file, session_dir, seq):
    con = sqlite3.connect(f"file:{db_file}?mode=ro", uri=True)
    row = con.execute(
        "SELECT r.offset_s, r.qw, r.qx, r.qy, r.qz, r.tx_m, r.ty_m, r.tz_m, r.scale, r.sigma_offset_s, "
        "r.sigma_rotation_rad, r.sigma_translation_m, r.rms_m, r.samples_used FROM mocap_registrations r "
        "JOIN sequences s ON s.id = r.sequence_id WHERE s.name = ?", (seq,)).fetchone()
    if row is None:
        return None
    offset, qw, qx, qy, qz, tx, ty, tz, scale, s_off, s_rot, s_t, rms, frames = row
    with open(f"{session_dir}/truth/mocap.json") as f:
        truth = json.load(f)["sequences"][seq]
    tq = tuple(truth["world_from_mocap"]["rotation_wxyz"])
    tt = tuple(truth["world_from_mocap"]["translation_m"])
    eq, et = (qw, qx, qy, qz), (tx, ty, tz)
    # A true world point x came from the mocap point m = Rt^-1 (x - tt); the
    # estimate places m at scale * Re m + te.
    worst = 0.0
    with open(f"{session_dir}/truth/{seq}/labels3d.json") as f:
        for frame in json.load(f)["frames"]:
            for x in frame["points_m"]:
                m = rotate((tq[0], -tq[1], -tq[2], -tq[3]), tuple(a - b for a, b in zip(x, tt)))
                y = tuple(scale * a + b for a, b in zip(rotate(eq, m), et))
                worst = max(worst, math.dist(x, y))
    return {
        "offset_error_ms": 1e3 * (offset - truth["mocap_offset_s"]),
        "sigma_offset_ms": 1e3 * s_off if s_off is not None else float("nan"),
        "rotation_error_deg": quat_angle_deg(eq, tq),
        "sigma_rotation_deg": math.degrees(s_rot) if s_rot is not None else float("nan"),
        "translation_error_mm": 1e3 * math.dist(et, tt),
        "sigma_translation_mm": 1e3 * s_t if s_t is not None else float("nan"),
        "scale": scale,
        "worst_label_shift_mm": 1e3 * worst,
        "rms_mm": 1e3 * rms,
        "frames": frames,
    }


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    seq = sys.argv[3] if len(sys.argv) > 3 else "walk"
    r = compare(sys.argv[1], sys.argv[2], seq)
    if r is None:
        sys.exit(f"{sys.argv[1]}: no mocap registration for sequence '{seq}' (run egocap register-mocap)")
    print(f"mocap registration of '{seq}' against the truth ({r['frames']} mocap samples, head RMS {r['rms_mm']:.2f} mm):")
    print(f"  offset error       {r['offset_error_ms']:+8.3f} ms   (sigma {r['sigma_offset_ms']:.3f} ms)")
    print(f"  rotation error     {r['rotation_error_deg']:8.4f} deg  (sigma {r['sigma_rotation_deg']:.4f} deg)")
    print(f"  translation error  {r['translation_error_mm']:8.3f} mm   (sigma {r['sigma_translation_mm']:.3f} mm)")
    print(f"  scale              {r['scale']:.6f}")
    print(f"  worst label moved  {r['worst_label_shift_mm']:8.3f} mm   (a true 3D label placed by the estimated world)")
    print("JSON " + json.dumps(r))


if __name__ == "__main__":
    main()
