#!/usr/bin/python3
"""The static ring of `egocap calibrate studio` against the studio's truth.

Usage: compare_studio.py SESSION_DIR [REPORT] [--json]
REPORT defaults to SESSION_DIR/calibration/static/calibrated/studio_calibration.json.
Per camera: the error of its centre (mm) and of its rotation (degrees) in the
world that the take's reference board sets, the same after the best rigid
alignment of the estimated ring onto the true one (Kabsch on the centres: the
ring's own shape, whatever its anchoring), the focal and principal-point
errors (px), and the projection error over the capture volume: points on a
grid within 1.5 m of the volume's axis, 0-2 m high, projected through the
estimated and the true camera (median and max px, points in front of both).
With --json prints one JSON object instead of the table.
"""
import json
import math
import sys

import numpy as np


def quat_to_matrix(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def rigid(j):
    return quat_to_matrix(j["rotation_wxyz"]), np.array(j["translation_m"], dtype=float)


def angle_deg(R):
    return math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0))))


def project(cam, R, t, X):
    """OpenCV's pinhole with k1 k2 p1 p2 k3 (the published formula), X: N x 3 world points."""
    P = X @ R.T + t
    z = P[:, 2]
    x, y = P[:, 0] / z, P[:, 1] / z
    k1, k2, p1, p2, k3 = (list(cam.get("distortion", [])) + [0.0] * 8)[:5]
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.stack([cam["fx"] * xd + cam["cx"], cam["fy"] * yd + cam["cy"]], axis=1), z


def main(argv):
    as_json = "--json" in argv
    args = [a for a in argv[1:] if a != "--json"]
    if not args:
        print(__doc__, file=sys.stderr)
        return 2
    session = args[0]
    report_path = args[1] if len(args) > 1 else f"{session}/calibration/static/calibrated/studio_calibration.json"
    report = json.load(open(report_path))
    truth = {c["name"]: c for c in json.load(open(f"{session}/truth/studio.json"))["static_cameras"]}
    est = {c["name"]: c for c in report["cameras"]}
    names = [n for n in est if n in truth]
    centres_true, centres_est, rows = [], [], []
    for n in names:
        Rt, tt = rigid(truth[n]["cam_from_world"])
        Re, te = rigid(est[n]["cam_from_world"])
        centres_true.append(-Rt.T @ tt)
        centres_est.append(-Re.T @ te)
    A, B = np.array(centres_est), np.array(centres_true)
    # Kabsch: B ~ Q A + s, no scale (the board sets it).
    ca, cb = A.mean(0), B.mean(0)
    U, _, Vt = np.linalg.svd((A - ca).T @ (B - cb))
    D = np.diag([1, 1, np.sign(np.linalg.det(Vt.T @ U.T))])
    Q = Vt.T @ D @ U.T
    s = cb - Q @ ca
    g = np.mgrid[-1.5:1.5:0.25, -1.5:1.5:0.25, 0.0:2.01:0.25].reshape(3, -1).T
    grid = g[np.hypot(g[:, 0], g[:, 1]) <= 1.5]
    for k, n in enumerate(names):
        Rt, tt = rigid(truth[n]["cam_from_world"])
        Re, te = rigid(est[n]["cam_from_world"])
        ct, ce = centres_true[k], centres_est[k]
        cal_t, cal_e = truth[n]["calibration"], est[n]["calibration"]
        ut, zt = project(cal_t, Rt, tt, grid)
        ue, ze = project(cal_e, Re, te, grid)
        inside = (zt > 0) & (ze > 0) & (ut[:, 0] >= 0) & (ut[:, 0] < cal_t["width"]) & (ut[:, 1] >= 0) & \
            (ut[:, 1] < cal_t["height"])
        d = np.linalg.norm(ut[inside] - ue[inside], axis=1) if inside.any() else np.array([float("nan")])
        rows.append({
            "camera": n,
            "centre_mm": 1e3 * float(np.linalg.norm(ce - ct)),
            "rotation_deg": angle_deg(Re @ Rt.T),
            "aligned_centre_mm": 1e3 * float(np.linalg.norm(Q @ ce + s - ct)),
            "aligned_rotation_deg": angle_deg(Re @ Q.T @ Rt.T),
            "fx_px": cal_e["fx"] - cal_t["fx"], "fy_px": cal_e["fy"] - cal_t["fy"],
            "cx_px": cal_e["cx"] - cal_t["cx"], "cy_px": cal_e["cy"] - cal_t["cy"],
            "volume_median_px": float(np.median(d)), "volume_max_px": float(np.max(d)),
            "rms_px": est[n]["rms_px"], "views_used": est[n]["views_used"],
            "sigma_translation_mm": est[n].get("sigma_translation_mm", float("nan")),
            "sigma_rotation_deg": est[n].get("sigma_rotation_deg", float("nan")),
        })
    worst = {k: max(abs(r[k]) for r in rows) for k in
             ("centre_mm", "rotation_deg", "aligned_centre_mm", "aligned_rotation_deg", "volume_median_px",
              "volume_max_px")}
    summary = {"cameras": rows, "max": worst, "rms_px": report["rms_px"], "outlier_views": report["outlier_views"],
               "alignment_deg": angle_deg(Q), "alignment_mm": 1e3 * float(np.linalg.norm(s))}
    if as_json:
        print(json.dumps(summary))
        return 0
    print(f"{'camera':8} {'centre mm':>9} {'rot deg':>8} {'al. mm':>7} {'al. deg':>8} {'fx':>7} {'fy':>7} "
          f"{'cx':>7} {'cy':>7} {'vol med':>7} {'vol max':>7} {'rms px':>6} {'views':>5} {'sig mm':>6}")
    for r in rows:
        print(f"{r['camera']:8} {r['centre_mm']:9.3f} {r['rotation_deg']:8.4f} {r['aligned_centre_mm']:7.3f} "
              f"{r['aligned_rotation_deg']:8.4f} {r['fx_px']:7.3f} {r['fy_px']:7.3f} {r['cx_px']:7.3f} "
              f"{r['cy_px']:7.3f} {r['volume_median_px']:7.3f} {r['volume_max_px']:7.3f} {r['rms_px']:6.3f} "
              f"{r['views_used']:5d} {r['sigma_translation_mm']:6.3f}")
    print("max: " + ", ".join(f"{k} {v:.4f}" for k, v in worst.items()))
    print(f"rms_px {report['rms_px']:.4f}, outlier views {report['outlier_views']}, "
          f"ring alignment {summary['alignment_deg']:.4f} deg / {summary['alignment_mm']:.3f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
