#!/usr/bin/python3
"""Independent checks of egocap's exports (issue 26), written from the formats'
published descriptions, not from the workbench's code:

  world2cam   Scaramuzza's OCamCalib (ocam_functions.c, world2cam): a point
              (x, y, z) of OCamCalib's frame, n = |(x, y)|, theta = atan(z / n),
              rho = sum invpol[i] theta^i, (x, y) * rho / n -> row = c x + d y + xc,
              col = e x + y + yc; OCamCalib's frame from OpenCV's camera frame:
              x_oc = Y, y_oc = X, z_oc = -Z; pixel (u, v) = (col, row).
  COCO RLE    column-major runs starting with 0s; the compressed counts string
              holds 5-bit groups + 48 with a continuation bit 0x20 and a sign
              bit 0x10, run i > 2 stored as the difference to run i - 2.
  YOLO-pose   Ultralytics' docs: one text file per image (images/ -> labels/,
              .txt), one row per object: class x y w h then px py visibility per
              keypoint, all coordinates normalised to [0, 1]; data.yaml with
              kpt_shape and flip_idx.
  WebDataset  tar members grouped by key = basename up to the first dot,
              a sample's members consecutive.
  HDF5        read with h5py; compared with the SQLite store read with sqlite3.

Usage (each prints one JSON object of figures; exit 1 on a failed check):
  check_exports.py coco COCO_DIR [--truth SESSION/truth]
  check_exports.py yolo YOLO_DIR [--links-may-dangle]
  check_exports.py hdf5 H5_DIR --db labels.db
  check_exports.py shards SHARD_DIR [--coco COCO_DIR]
"""

import argparse
import glob
import io
import json
import math
import os
import sqlite3
import sys
import tarfile

import numpy as np


class CheckFailed(Exception):
    pass


def require(cond, what):
    if not cond:
        raise CheckFailed(what)


# ----------------------------------------------------------------- geometry
def world2cam(model, p):
    """OpenCV camera-frame point -> (u, v) through an OCamCalib model (JSON form)."""
    X, Y, Z = p
    x, y, z = Y, X, -Z  # OCamCalib's frame
    n = math.sqrt(x * x + y * y)
    if n == 0:
        return model["center_col"], model["center_row"]
    theta = math.atan(z / n)
    rho = 0.0
    t = 1.0
    for a in model["invpol"]:
        rho += a * t
        t *= theta
    xs, ys = x / n * rho, y / n * rho
    aff = model["affine"]
    row = aff["c"] * xs + aff["d"] * ys + model["center_row"]
    col = aff["e"] * xs + ys + model["center_col"]
    return col, row


def quat_matrix(wxyz):
    w, x, y, z = wxyz
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def rigid(j):
    """{"rotation_wxyz", "translation_m"} -> 4x4."""
    m = np.eye(4)
    m[:3, :3] = quat_matrix(j["rotation_wxyz"])
    m[:3, 3] = j["translation_m"]
    return m


def apply(m, pts):
    pts = np.asarray(pts, dtype=float).reshape(-1, 3)
    return pts @ m[:3, :3].T + m[:3, 3]


def name_flip(names):
    """The left/right map from the label names themselves."""
    def partner(n):
        if n.startswith("left_"):
            return "right_" + n[5:]
        if n.startswith("right_"):
            return "left_" + n[6:]
        return n
    return [names.index(partner(n)) for n in names]


# ----------------------------------------------------------------- COCO RLE
def rle_decode_counts(s):
    runs = []
    i = 0
    while i < len(s):
        x = 0
        k = 0
        more = True
        while more:
            c = ord(s[i]) - 48
            x |= (c & 0x1F) << (5 * k)
            more = bool(c & 0x20)
            i += 1
            k += 1
            if not more and (c & 0x10):
                x |= -1 << (5 * k)
        if len(runs) > 2:
            x += runs[-2]
        runs.append(x)
    return runs


def rle_mask(seg):
    h, w = seg["size"]
    runs = rle_decode_counts(seg["counts"])
    flat = np.zeros(h * w, dtype=np.uint8)
    pos = 0
    val = 0
    for r in runs:
        flat[pos:pos + r] = val
        pos += r
        val ^= 1
    require(pos == h * w, f"RLE runs sum to {pos}, expected {h * w}")
    return flat.reshape((w, h)).T  # column-major


# ----------------------------------------------------------------- COCO
def check_coco(args):
    import cv2
    figures = {"files": 0, "records": 0, "records_with_3d": 0, "mirrored_records_with_3d": 0,
               "points": 0, "max_reprojection_px": 0.0, "max_head_frame_m": 0.0,
               "masks": 0, "masks_checked_against_png": 0, "max_mask_area_diff_px": 0,
               "mask_pixels": 0}
    source_masks = {}  # (session, sequence, frame, camera, image camera) -> the record's mask
    # The records' files first, then the augmented samples' (whose masks are compared with their sources').
    paths = sorted(glob.glob(os.path.join(args.dir, "*.json")), key=lambda p: (p.endswith("_augmented.json"), p))
    for path in paths:
        d = json.load(open(path))
        figures["files"] += 1
        augmented = path.endswith("_augmented.json")
        # What a COCO loader indexes (pycocotools' createIndex): ids unique, references resolve.
        imgs = {im["id"]: im for im in d["images"]}
        require(len(imgs) == len(d["images"]), f"{path}: duplicate image ids")
        cats = {c["id"]: c for c in d["categories"]}
        ann_ids = set()
        cams = {c["id"]: c for c in d.get("cameras", [])}
        names = cats[1]["keypoints"]
        for a in d["annotations"]:
            require(a["id"] >= 1 and a["id"] not in ann_ids, f"{path}: annotation id {a['id']}")
            ann_ids.add(a["id"])
            require(a["image_id"] in imgs and a["category_id"] in cats, f"{path}: annotation {a['id']} dangles")
            im = imgs[a["image_id"]]
            kp = a["keypoints"]
            require(len(kp) == 3 * len(names), f"{path}: annotation {a['id']}: {len(kp)} keypoint numbers")
            figures["records"] += 1
            if a.get("keypoints_3d") is not None:
                cam = cams[im["camera_id"]]
                require(cam["mirrored"] == im["egocap"]["mirrored"], f"{path}: image {im['id']}: camera mirroring")
                j3 = np.array(a["keypoints_3d"]).reshape(-1, 3)
                figures["records_with_3d"] += 1
                figures["mirrored_records_with_3d"] += int(cam["mirrored"])
                for l in range(len(names)):
                    if kp[3 * l + 2] == 0:
                        continue
                    u, v = world2cam(cam["model"], j3[l])
                    err = math.hypot(u - kp[3 * l], v - kp[3 * l + 1])
                    figures["max_reprojection_px"] = max(figures["max_reprojection_px"], err)
                    figures["points"] += 1
                head = np.array(a["keypoints_3d_head"]).reshape(-1, 3)
                want = apply(rigid(cam["rig_from_camera"]), j3)
                figures["max_head_frame_m"] = max(figures["max_head_frame_m"], float(np.abs(head - want).max()))
            if "segmentation" in a:
                m = rle_mask(a["segmentation"])
                require(list(m.shape) == [im["height"], im["width"]], f"{path}: image {im['id']}: mask size")
                e = im["egocap"]
                key = (e["session"], e["sequence"], e["frame_index"], e["camera"], e["image_camera"])
                if not augmented:
                    source_masks[key] = m
                elif key in source_masks:
                    # The sample's mask against its source's, moved as the sample's documented
                    # geometry says: resized to the sample's size, scaled about the centre, mirrored.
                    sm = im["egocap"]["sample"]
                    h, w = m.shape
                    src = source_masks[key]
                    sx, sy = w / src.shape[1], h / src.shape[0]
                    k = sm["scale"]
                    cx, cy = (w - 1) / 2, (h - 1) / 2
                    # pixel centre x_s of the source -> (x_s + 0.5) sx - 0.5 at the sample size, then about the centre
                    A = np.array([[k * sx, 0, k * (0.5 * sx - 0.5 - cx) + cx], [0, k * sy, k * (0.5 * sy - 0.5 - cy) + cy]])
                    if sm["mirror"]:
                        A[0] = -A[0]
                        A[0, 2] += w - 1
                    moved = cv2.warpAffine(src.astype(np.uint8) * 255, A, (w, h), flags=cv2.INTER_LINEAR) >= 128
                    iou = float((moved & (m > 0)).sum() / max(1, (moved | (m > 0)).sum()))
                    figures["augmented_masks_vs_source"] = figures.get("augmented_masks_vs_source", 0) + 1
                    figures["min_augmented_mask_iou_vs_source"] = min(figures.get("min_augmented_mask_iou_vs_source", 1.0), iou)
                area = int(m.sum())
                figures["masks"] += 1
                figures["mask_pixels"] += area
                figures["max_mask_area_diff_px"] = max(figures["max_mask_area_diff_px"], abs(area - a["area"]))
                if "mask_file" in im:
                    png = cv2.imread(os.path.join(os.path.dirname(path), im["mask_file"]), cv2.IMREAD_UNCHANGED)
                    require(png is not None, f"{im['mask_file']}: does not read")
                    require(np.array_equal(png > 0, m > 0), f"{im['mask_file']}: differs from the RLE")
                    figures["masks_checked_against_png"] += 1
                if args.truth and not augmented:  # synth's truth/<sequence>/alpha_<image camera>/<frame>.png, 8-bit
                    e = im["egocap"]
                    t = cv2.imread(os.path.join(args.truth, e["sequence"], "alpha_" + e["image_camera"],
                                                "%06d.png" % e["frame_index"]), cv2.IMREAD_UNCHANGED)
                    require(t is not None, f"no truth alpha for image {im['id']}")
                    t = t >= 128
                    if e["mirrored"]:
                        t = t[:, ::-1]
                    iou = float((t & (m > 0)).sum() / max(1, (t | (m > 0)).sum()))
                    figures["min_mask_iou_vs_truth"] = min(figures.get("min_mask_iou_vs_truth", 1.0), iou)
                x, y, w, h = a["bbox"]
                ys, xs = np.nonzero(m)
                if len(xs):
                    require(x <= xs.min() + 1e-9 and x + w >= xs.max() - 1e-9, f"{path}: bbox misses the mask")
    return figures


# ----------------------------------------------------------------- YOLO
def parse_yolo_pose_line(line, nkpt):
    """One row of the documented format: class x y w h, then px py v per keypoint."""
    tok = line.split()
    require(len(tok) == 5 + 3 * nkpt, f"{len(tok)} fields, expected {5 + 3 * nkpt}")
    require(tok[0].isdigit(), f"class index '{tok[0]}' is not an integer")
    vals = [float(t) for t in tok[1:]]
    box = vals[:4]
    kpts = [(vals[4 + 3 * i], vals[5 + 3 * i], vals[6 + 3 * i]) for i in range(nkpt)]
    for v in box + [c for k in kpts for c in k[:2]]:
        require(0.0 <= v <= 1.0, f"normalised value {v} outside [0, 1]")
    for k in kpts:
        require(k[2] in (0.0, 1.0, 2.0), f"visibility {k[2]}")
        if k[2] == 0:
            require(k[0] == 0 and k[1] == 0, "an unlabelled keypoint with coordinates")
    return int(tok[0]), box, kpts


def check_yolo(args):
    import yaml
    data = yaml.safe_load(open(os.path.join(args.dir, "data.yaml")))
    require(data["kpt_shape"] == [18, 3], f"kpt_shape {data['kpt_shape']}")
    flip = data["flip_idx"]
    require(sorted(flip) == list(range(18)) and all(flip[flip[i]] == i for i in range(18)), "flip_idx is not an involution")
    names = None
    for line in open(os.path.join(args.dir, "data.yaml")):
        if line.startswith("# Keypoints (this order):"):
            names = [n.strip() for n in line.split(":", 1)[1].split(",")]
    require(names and len(names) == 18, "data.yaml names no keypoints")
    require(flip == name_flip(names), "flip_idx differs from the left/right map of the names")
    require(data["names"] == {0: "person"}, f"names {data['names']}")
    figures = {"label_files": 0, "lines": 0, "keypoints_in_boxes": 0, "mirror_pairs": 0,
               "max_mirror_diff": 0.0, "train": 0, "val": 0}
    for split in ("train", "val"):
        labels = {}
        image_dir = os.path.join(args.dir, data[split])
        by_stem = {}
        for name in os.listdir(image_dir):
            by_stem.setdefault(name.split(".", 1)[0], []).append(os.path.join(image_dir, name))
        for path in sorted(glob.glob(os.path.join(args.dir, "labels", split, "*.txt"))):
            stem = os.path.basename(path)[:-4]
            images = by_stem.get(stem, [])
            require(len(images) == 1 and (args.links_may_dangle or os.path.exists(os.path.realpath(images[0]))),
                    f"{path}: no image")
            lines = [l for l in open(path).read().splitlines() if l.strip()]
            require(len(lines) == 1, f"{path}: {len(lines)} persons")
            try:
                cls, box, kpts = parse_yolo_pose_line(lines[0], 18)
            except CheckFailed as e:
                raise CheckFailed(f"{path}: {e}")
            require(cls == 0, f"{path}: class {cls}")
            cx, cy, w, h = box
            for x, y, v in kpts:
                if v > 0:
                    require(cx - w / 2 - 1e-6 <= x <= cx + w / 2 + 1e-6 and cy - h / 2 - 1e-6 <= y <= cy + h / 2 + 1e-6,
                            f"{path}: keypoint ({x}, {y}) outside its box {box}")
                    figures["keypoints_in_boxes"] += 1
            labels[stem] = kpts
            figures["label_files"] += 1
            figures["lines"] += 1
            figures[split] += 1
        # Mirrored records against their sources: x' = 1 - x of keypoint flip_idx[l].
        for stem, kpts in labels.items():
            parts = stem.split("__")
            if "_from_" not in parts[2]:
                continue
            src = "__".join(parts[:2] + [parts[2].split("_from_")[1]] + parts[3:])
            if src not in labels:
                continue
            o = labels[src]
            for l in range(18):
                x, y, v = kpts[l]
                ox, oy, ov = o[flip[l]]
                require(v == ov, f"{stem}: visibility of keypoint {l}")
                if v > 0:
                    figures["max_mirror_diff"] = max(figures["max_mirror_diff"], abs(x - (1 - ox)), abs(y - oy))
            figures["mirror_pairs"] += 1
    return figures


# ----------------------------------------------------------------- HDF5
def store_records(db):
    """The store's labelled images, grouped as the export groups them."""
    c = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    rows = c.execute(
        "SELECT se.name, q.name, f.id, f.frame_index, l.camera_id, l.image_camera_id, l.label, l.u_px, l.v_px, "
        "l.visibility, fi.image_path FROM labels_2d l JOIN frames f ON f.id = l.frame_id "
        "JOIN sequences q ON q.id = f.sequence_id JOIN sessions se ON se.id = q.session_id "
        "JOIN frame_images fi ON fi.frame_id = l.frame_id AND fi.camera_id = l.image_camera_id "
        "WHERE fi.status = 'ok' ORDER BY se.name, q.name, f.frame_index, l.camera_id, l.image_camera_id, l.label").fetchall()
    recs = {}
    for se, q, fid, fi, cam, icam, lab, u, v, vis, path in rows:
        r = recs.setdefault((se, q, fi, cam, icam), {"frame_id": fid, "kp": np.full((18, 2), np.nan),
                                                    "vis": np.zeros(18, int), "path": path})
        r["vis"][lab] = vis
        if vis > 0:
            r["kp"][lab] = (u, v)
    cams = {i: (json.loads(rc) if rc else None) for i, rc in c.execute("SELECT id, rig_from_camera_json FROM cameras")}
    poses = {}
    for fid, qw, qx, qy, qz, tx, ty, tz, st in c.execute(
            "SELECT frame_id, qw, qx, qy, qz, tx_m, ty_m, tz_m, status FROM rig_poses"):
        if st != "missing" and qw is not None:
            poses[fid] = rigid({"rotation_wxyz": [qw, qx, qy, qz], "translation_m": [tx, ty, tz]})
    joints = {}
    for fid, src, lab, x, y, z in c.execute("SELECT frame_id, source, label, x_m, y_m, z_m FROM mocap_joints ORDER BY frame_id, source, label"):
        d = joints.setdefault(fid, {})
        d.setdefault(src, np.zeros((18, 3)))[lab] = (x, y, z)
    return recs, cams, poses, joints


def check_hdf5(args):
    import h5py
    recs, cams, poses, joints = store_records(args.db)
    figures = {"files": 0, "records": 0, "records_with_3d": 0, "max_2d_diff_px": 0.0, "max_3d_diff_m": 0.0,
               "max_pose_diff": 0.0, "chunk_records": None}
    seen = set()
    for path in sorted(glob.glob(os.path.join(args.dir, "*.h5"))):
        with h5py.File(path, "r") as f:
            figures["files"] += 1
            se, q = f.attrs["session"], f.attrs["sequence"]
            if isinstance(se, bytes):
                se, q = se.decode(), q.decode()
            names = json.loads(f.attrs["label_names"])
            flip = json.loads(f.attrs["flip_idx"])
            require(flip == name_flip(names), f"{path}: flip_idx")
            cameras = json.loads(f.attrs["cameras_json"])
            figures["chunk_records"] = f["keypoints_2d"].chunks[0]
            want = [(k, r) for k, r in recs.items() if k[0] == se and k[1] == q]
            n = f["frame_index"].shape[0]
            require(n == len(want), f"{path}: {n} records, the store has {len(want)}")
            kp, vis, fi = f["keypoints_2d"][:], f["visibility"][:], f["frame_index"][:]
            jc, jh, hj, pose = f["joints_3d_camera"][:], f["joints_3d_head"][:], f["has_joints"][:], f["world_from_rig"][:]
            cam_index, mirrored, paths = f["camera_index"][:], f["mirrored"][:], f["image_path"][:]
            for i, (key, r) in enumerate(want):
                seen.add(key)
                _, _, frame_index, cam, icam = key
                require(fi[i] == frame_index, f"{path}: record {i}: frame {fi[i]} != {frame_index}")
                require(bool(mirrored[i]) == (cam != icam), f"{path}: record {i}: mirrored")
                p = paths[i].decode() if isinstance(paths[i], bytes) else paths[i]
                require(p == r["path"], f"{path}: record {i}: image_path {p} != {r['path']}")
                require(np.array_equal(vis[i], r["vis"]), f"{path}: record {i}: visibility")
                lab = r["vis"] > 0
                require(np.isnan(kp[i][~lab]).all(), f"{path}: record {i}: unlabelled keypoints not NaN")
                if lab.any():
                    figures["max_2d_diff_px"] = max(figures["max_2d_diff_px"], float(np.abs(kp[i][lab] - r["kp"][lab]).max()))
                # 3D from the store's own rows: world -> image camera, mirrored by x -> -x with the names' flip.
                fid = r["frame_id"]
                # annotate's source ("mocap:<file>") first: the one the labels come from
                src = sorted(joints.get(fid, {}).keys(), key=lambda n: (not n.startswith("mocap:"), n))
                have = bool(src) and fid in poses and cams.get(icam) is not None and cams.get(cam) is not None
                require(bool(hj[i]) == have, f"{path}: record {i}: has_joints {hj[i]}, the store says {have}")
                if fid in poses:
                    figures["max_pose_diff"] = max(figures["max_pose_diff"], float(np.abs(pose[i] - poses[fid]).max()))
                else:
                    require(np.isnan(pose[i]).all(), f"{path}: record {i}: a pose without one in the store")
                if not have:
                    continue
                world = joints[fid][src[0]]
                cam_from_world = np.linalg.inv(poses[fid] @ rigid(cams[icam]))
                x = apply(cam_from_world, world)
                if cam != icam:
                    x = x[flip] * np.array([-1.0, 1.0, 1.0])
                head = apply(rigid(cams[cam]), x)
                figures["max_3d_diff_m"] = max(figures["max_3d_diff_m"], float(np.abs(jc[i] - x).max()),
                                               float(np.abs(jh[i] - head).max()))
                c = cameras[cam_index[i]]
                require(c["mirrored"] == bool(mirrored[i]), f"{path}: record {i}: camera {c['name']}")
                figures["records_with_3d"] += 1
            figures["records"] += n
    require(seen == set(recs), f"the store has {len(set(recs) - seen)} records no HDF5 file holds")
    return figures


# ----------------------------------------------------------------- shards
def check_shards(args):
    import cv2
    import jsonschema
    schema = json.load(open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "schemas",
                                         "shard-sample.schema.json")))
    validator = jsonschema.Draft7Validator(schema)
    figures = {"shards": 0, "samples": 0, "members": 0, "bytes": 0, "max_reprojection_px": 0.0, "points": 0,
               "mirrored_samples": 0, "masks": 0}
    keys = set()
    tuples = []
    for path in sorted(glob.glob(os.path.join(args.dir, "*.tar"))):
        figures["shards"] += 1
        figures["bytes"] += os.path.getsize(path)
        index = json.load(open(path + ".json"))
        in_shard = []
        with tarfile.open(path) as t:
            current, group = None, {}
            def close_group():
                if current is None:
                    return
                require(current not in keys, f"{path}: sample {current} appears twice")
                keys.add(current)
                in_shard.append(current)
                require("json" in group, f"{path}: sample {current} has no .json")
                rec = json.loads(group["json"])
                errors = sorted(validator.iter_errors(rec), key=lambda e: list(e.path))
                require(not errors, f"{path}: sample {current}: {errors[0].message if errors else ''}")
                require(rec["key"] == current, f"{path}: sample {current}: key {rec['key']}")
                img = group.get(rec["image"])
                require(img is not None, f"{path}: sample {current} has no .{rec['image']}")
                im = cv2.imdecode(np.frombuffer(img, np.uint8), cv2.IMREAD_UNCHANGED)
                require(im is not None and im.shape[1] == rec["width"] and im.shape[0] == rec["height"],
                        f"{path}: sample {current}: image does not decode to {rec['width']}x{rec['height']}")
                if "mask.png" in group:
                    m = cv2.imdecode(np.frombuffer(group["mask.png"], np.uint8), cv2.IMREAD_UNCHANGED)
                    require(m.shape == im.shape[:2], f"{path}: sample {current}: mask size")
                    figures["masks"] += 1
                e = rec["egocap"]
                tuples.append((e["session"], e["sequence"], e["frame_index"], e["camera"], e["image_camera"]))
                figures["mirrored_samples"] += int(e["mirrored"])
                if rec["keypoints_3d"] is not None:
                    j3 = np.array(rec["keypoints_3d"]).reshape(-1, 3)
                    kp = rec["keypoints"]
                    for l in range(18):
                        if kp[3 * l + 2]:
                            u, v = world2cam(rec["camera"]["model"], j3[l])
                            figures["max_reprojection_px"] = max(figures["max_reprojection_px"],
                                                                 math.hypot(u - kp[3 * l], v - kp[3 * l + 1]))
                            figures["points"] += 1
                figures["samples"] += 1
            for m in t:
                require(m.isfile(), f"{path}: member {m.name} is not a file")
                base = os.path.basename(m.name)
                key, ext = base.split(".", 1)
                if key != current:
                    close_group()
                    current, group = key, {}
                require(ext not in group, f"{path}: {m.name} twice")
                group[ext] = t.extractfile(m).read()
                figures["members"] += 1
            close_group()
        require(index["keys"] == in_shard, f"{path}: its index lists other keys")
    if args.coco:
        want = []
        for p in sorted(glob.glob(os.path.join(args.coco, "*.json"))):
            for im in json.load(open(p))["images"]:
                e = im["egocap"]
                want.append((e["session"], e["sequence"], e["frame_index"], e["camera"], e["image_camera"]))
        require(sorted(want) == sorted(tuples), f"the shards hold {len(tuples)} samples, the COCO files {len(want)} images")
        figures["coco_images_matched"] = len(want)
    return figures


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("kind", choices=["coco", "yolo", "hdf5", "shards"])
    ap.add_argument("dir")
    ap.add_argument("--db")
    ap.add_argument("--coco")
    ap.add_argument("--links-may-dangle", action="store_true",
                    help="yolo: image links need not resolve (bench/exports.sh: the benchmark's images are paths only)")
    ap.add_argument("--truth", help="coco: a synth session's truth/ folder, to compare the masks with its alpha")
    args = ap.parse_args()
    try:
        figures = {"coco": check_coco, "yolo": check_yolo, "hdf5": check_hdf5, "shards": check_shards}[args.kind](args)
    except CheckFailed as e:
        print(f"check_exports {args.kind}: FAILED: {e}", file=sys.stderr)
        return 1
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
