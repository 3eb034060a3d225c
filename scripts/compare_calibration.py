#!/usr/bin/python3
"""The fisheye lenses and the rig of a blind calibration against the studio's truth.

Usage: compare_calibration.py SESSION_DIR CALIBRATION_DIR
CALIBRATION_DIR as scripts/demo.sh writes it: fisheye_<side>.json (`calibrate
fisheye --json`, the workbench camera JSON) and rig/board_from_<camera>.json
(`calibrate rig --out`). Per fisheye camera: the pixel distance between the
true lens (SESSION_DIR/truth/studio.json) and the calibrated one over
directions up to the smaller of their valid fields of view (OCamCalib's
world2cam, written here from the published formulas: theta = atan(z / |(x,
y)|), rho = invpol(theta), then the affine map and the centre), median and
max; and the board->fisheye transform's rotation (degrees) and translation
(mm) errors against truth/board_from_<camera>.json. A missing file is skipped
with a note.
"""
import json
import math
import os
import sys


def world2cam(lens, X, Y, Z):
    """OpenCV-frame point -> (u, v); OCamCalib's own frame is x_oc = Y, y_oc = X, z_oc = -Z."""
    x, y, z = Y, X, -Z
    n = math.hypot(x, y)
    if n == 0:
        return lens["center_col"], lens["center_row"]
    theta = math.atan(z / n)
    rho = sum(c * theta ** k for k, c in enumerate(lens["invpol"]))
    xs, ys = x / n * rho, y / n * rho
    a = lens["affine"]
    row = a["c"] * xs + a["d"] * ys + lens["center_row"]
    col = a["e"] * xs + ys + lens["center_col"]
    return col, row


def quat_angle_deg(a, b):
    dot = abs(sum(x * y for x, y in zip(a, b)))
    return math.degrees(2.0 * math.acos(min(1.0, dot)))


def main(argv):
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    session, calib = argv[1], argv[2]
    truth = json.load(open(f"{session}/truth/studio.json"))
    for cam in truth["fisheye_cameras"]:
        name = cam["name"]
        path = f"{calib}/{name}.json"
        if os.path.exists(path):
            est = json.load(open(path))
            est = est.get("model", est) if "pol" not in est else est
            true_lens = cam["calibration"]
            max_angle = min(true_lens["max_angle_rad"], est.get("max_angle_rad", true_lens["max_angle_rad"]))
            d = []
            for i in range(1, 40):
                off = max_angle * i / 40.0
                for k in range(36):
                    az = 2 * math.pi * k / 36
                    X, Y, Z = math.sin(off) * math.cos(az), math.sin(off) * math.sin(az), math.cos(off)
                    ut, vt = world2cam(true_lens, X, Y, Z)
                    ue, ve = world2cam(est, X, Y, Z)
                    d.append(math.hypot(ut - ue, vt - ve))
            d.sort()
            print(f"{name}: lens vs truth over {math.degrees(2 * max_angle):.0f} deg: median {d[len(d) // 2]:.3f} px, "
                  f"p95 {d[int(0.95 * len(d))]:.3f} px, max {d[-1]:.3f} px")
        else:
            print(f"{name}: no {path}, lens not compared")
        rig_path = f"{calib}/rig/board_from_{name}.json"
        if os.path.exists(rig_path):
            e = json.load(open(rig_path))
            t = json.load(open(f"{session}/truth/board_from_{name}.json"))
            dt = 1e3 * math.dist(e["translation_m"], t["translation_m"])
            print(f"{name}: board->fisheye vs truth: {quat_angle_deg(e['rotation_wxyz'], t['rotation_wxyz']):.4f} deg, "
                  f"{dt:.3f} mm")
        else:
            print(f"{name}: no {rig_path}, rig not compared")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
