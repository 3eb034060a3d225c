#!/usr/bin/python3
"""Baseline for bench/augment.sh: the augment pipeline written the straightforward
way with python3-opencv + numpy (Debian packages; run with /usr/bin/python3).

Same operations on the same inputs as bench_augment's BM_AugmentFiles:
per frame  decode PNG, resize to 640x512 (INTER_AREA), image circle, colour
           difference key normalised by a key plate (normalised convolution at
           1/8 resolution, two widths), morphology + small-component clean-up,
           edge band (6 px), foreground unmixing in the band (a second plate from the
           eroded mask), guided filter (guide: normalised difference) in the band, unmix + despill,
           Retinex shading (self-guided filter of log-luminance), k-means in Lab;
per sample random floor (rotation/scale/offset/mirror/gain, warpAffine),
           recolour of non-skin garments, composite inside the circle, gamma
           LUT, scale about the centre + mirror (warpAffine), encode + write:
           PNG with cv2.imwrite's defaults (OpenCV 4.6: Sub row filter, zlib
           level 1, Z_RLE; the C++ writer, core/png_codec.h, uses the same
           Sub filter with libdeflate level 1: files ~1-4 % larger; passing
           IMWRITE_PNG_COMPRESSION explicitly would switch libpng to
           adaptive filtering, ~2x slower) or JPEG quality 95 (--format jpg;
           the C++ side writes it with cv::imwrite too, core/image_io).
Where the C++ side does less work for the same pixels (the background warped
only over the image circle's box, the scale/mirror skipping the black outside
the circle), it is an optimisation of the same operation, not a different one.
One process; OpenCV uses its own threads (all cores) where it can.
Prints one JSON line: samples, seconds, samples_per_s, decode_s, encode_s.
"""
import argparse
import glob
import json
import math
import os
import time

import cv2
import numpy as np

W, H = 640, 512


def guided_gray(I, p, r, eps):
    k = (2 * r + 1, 2 * r + 1)
    box = lambda x: cv2.boxFilter(x, cv2.CV_32F, k, borderType=cv2.BORDER_REFLECT)
    mi, mp = box(I), box(p)
    a = (box(I * p) - mi * mp) / (box(I * I) - mi * mi + eps)
    b = mp - a * mi
    return box(a) * I + box(b)


def image_circle(img):
    lit = (img.max(axis=2) > 12).astype(np.uint8) * 255
    contours, _ = cv2.findContours(lit, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    c = max(contours, key=cv2.contourArea)
    (cx, cy), r = cv2.minEnclosingCircle(c)
    return cx, cy, r - 1.0


def estimate_plate(f, conf, fallback):
    """Normalised convolution of the pixels in `conf` at 1/8 resolution, two widths."""
    im = np.dstack([f * conf[..., None], conf])
    low = cv2.resize(im, ((W + 7) // 8, (H + 7) // 8), interpolation=cv2.INTER_AREA)
    wide = cv2.GaussianBlur(low, (0, 0), 24.0 / 8)
    narrow = cv2.GaussianBlur(low, (0, 0), 10.0 / 8)
    mean = (f * conf[..., None]).reshape(-1, 3).sum(0) / conf.sum() if conf.sum() > 0 else np.float32(fallback)
    wp = np.where(wide[..., 3:] > 1e-3, wide[..., :3] / np.maximum(wide[..., 3:], 1e-9), mean)
    npl = np.where(narrow[..., 3:] > 1e-4, narrow[..., :3] / np.maximum(narrow[..., 3:], 1e-9), wp)
    s = np.clip(narrow[..., 3:] / 0.2, 0, 1)
    return cv2.resize((s * npl + (1 - s) * wp).astype(np.float32), (W, H), interpolation=cv2.INTER_LINEAR)


def key_frame(img):
    cx, cy, r = image_circle(img)
    circle = np.zeros((H, W), np.uint8)
    cv2.circle(circle, (int(round(cx * 16)), int(round(cy * 16))), int(round(r * 16)), 255, -1, cv2.LINE_8, 4)
    f = img.astype(np.float32)
    b, g, rr = f[..., 0], f[..., 1], f[..., 2]
    d = g - np.maximum(b, rr)
    key = np.array([40, 170, 40], np.float32)
    ratio_min = 0.6 * (key[1] - max(key[0], key[2])) / key[1]
    conf = ((circle > 0) & (g >= 16) & (d >= ratio_min * g)).astype(np.float32)
    plate = estimate_plate(f, conf, key)
    dp = np.maximum(10.0, plate[..., 1] - np.maximum(plate[..., 0], plate[..., 2]))
    alpha = np.clip((0.85 - d / dp) / 0.7, 0, 1) * (circle > 0)
    hard = (alpha >= 0.5).astype(np.uint8) * 255
    hard = cv2.morphologyEx(hard, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3)))
    for hole in (False, True):
        src = cv2.bitwise_and(cv2.bitwise_not(hard), circle) if hole else hard
        n, labels, stats, _ = cv2.connectedComponentsWithStats(src, connectivity=8)
        small = np.where(stats[:, cv2.CC_STAT_AREA] < 40)[0]
        small = small[small > 0]
        if len(small):
            hard[np.isin(labels, small)] = 255 if hole else 0
    # edge band: 6 px either side of the hard mask's edge (KeyOptions::edge_band_px)
    se = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (13, 13))
    band = cv2.subtract(cv2.dilate(hard, se), cv2.erode(hard, se)) > 0
    # foreground unmixing in the band (KeyOptions::unmix_foreground): the local
    # foreground colour from the hard mask eroded past the band (8 px)
    inner = cv2.erode(hard, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (17, 17))) > 0
    fgp = estimate_plate(f, inner.astype(np.float32), (128, 128, 128))
    df = np.minimum(fgp[..., 1] - np.maximum(fgp[..., 0], fgp[..., 2]), dp - 10.0)
    unmixed = np.clip((0.85 - (d - df) / (dp - df)) / 0.7, 0, 1)
    alpha = np.where(band & (circle > 0), unmixed, alpha).astype(np.float32)
    # on the band's pixels: the plane fit I = u*F + v*P in least squares,
    # alpha = 1 - v snapped by 0.06 (KeyOptions::unmix_snap), where
    # sin^2(F, P) > 0.1 (unmix_min_sin2)
    sel = band & (circle > 0)
    fs, ps, xs = fgp[sel], plate[sel], f[sel]
    ff, pp, fpd = (fs * fs).sum(-1), (ps * ps).sum(-1), (fs * ps).sum(-1)
    fi, pi = (fs * xs).sum(-1), (ps * xs).sum(-1)
    det = ff * pp - fpd * fpd
    plane_ok = (det > 0.1 * ff * pp) & (det > 0)
    v = (ff * pi - fpd * fi) / np.where(plane_ok, det, 1.0)
    alpha[sel] = np.where(plane_ok, np.clip((1 - 0.06 - v) / (1 - 2 * 0.06), 0, 1), alpha[sel])
    soft = guided_gray((d / dp).astype(np.float32), alpha, 2, 0.01)
    alpha = np.where(band, np.clip(soft, 0, 1), (hard > 0).astype(np.float32)) * (circle > 0)
    alpha = alpha.astype(np.float32)
    fg = np.clip(f - (1 - alpha[..., None]) * plate, 0, 255 * alpha[..., None])
    fg[..., 1] = np.minimum(fg[..., 1], np.maximum(fg[..., 0], fg[..., 2]))
    fg[alpha <= 0] = 0
    return alpha, fg.astype(np.float32), circle


def decompose(fg, alpha):
    fgm = alpha >= 0.5
    a = np.maximum(alpha, 1e-6)[..., None]
    unp = fg / a
    y = np.maximum(1.0, 0.114 * unp[..., 0] + 0.587 * unp[..., 1] + 0.299 * unp[..., 2])
    logy = np.where(fgm, np.log(y), np.log(y[fgm]).mean() if fgm.any() else 0).astype(np.float32)
    shading = np.exp(guided_gray(logy, logy, 6, 0.002)) * fgm
    lab = cv2.cvtColor(np.clip(unp / 255.0, 0, 1).astype(np.float32), cv2.COLOR_BGR2Lab)
    feats = lab[fgm] * np.array([0.5, 1, 1], np.float32)
    stride = max(1, len(feats) // 6000)
    cv2.setRNGSeed(1)
    _, _, centres = cv2.kmeans(feats[::stride].copy(), 5, None,
                               (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.05), 2, cv2.KMEANS_PP_CENTERS)
    dist = ((feats[:, None, :] - centres[None, :, :]) ** 2).sum(-1)
    garment = np.zeros(alpha.shape, np.uint8)
    garment[fgm] = dist.argmin(1) + 1
    info = {}
    refl = np.where(fgm, y / np.maximum(shading, 1e-6), 0)
    for gid in range(1, 6):
        m = garment == gid
        if not m.any():
            continue
        L, A, B = lab[m].mean(0)
        chroma, hue = math.hypot(A, B), math.degrees(math.atan2(B, A))
        skin = 25 <= L <= 92 and 6 <= chroma <= 48 and 15 <= hue <= 80
        mean_r = refl[m].mean()
        info[gid] = dict(skin=skin, mean_r=mean_r, p98=np.percentile(y[m], 98))
    log_rel = np.zeros_like(y)
    for gid, gi in info.items():
        m = garment == gid
        log_rel[m] = np.log(refl[m] / gi['mean_r'])
    return dict(shading=shading.astype(np.float32), garment=garment, info=info, log_rel=log_rel, fgm=fgm)


def hsv_unit_bgr(h, s):
    px = np.array([[[h, s, 1.0]]], np.float32)
    return cv2.cvtColor(px, cv2.COLOR_HSV2BGR)[0, 0]


def render(alpha, fg, circle, dec, canvas, rng):
    side = canvas.shape[0]
    # background placement
    ang = rng.uniform(0, 2 * math.pi)
    scale = rng.uniform(1.0, 1.5)
    reach = max(0.0, 0.5 * (side - 1) * scale - 0.5 * math.hypot(W, H) - 1)
    rr, phi = reach * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
    mirror = rng.uniform() < 0.5
    gain = rng.uniform(0.7, 1.3)
    tint = rng.uniform(0.92, 1.08, 3)
    c = (side - 1) * 0.5
    cs, sn, m = math.cos(ang) * scale, math.sin(ang) * scale, (-1.0 if mirror else 1.0)
    M = np.array([[cs * m, -sn, 0], [sn * m, cs, 0]], np.float64)
    M[0, 2] = (W - 1) * 0.5 + rr * math.cos(phi) - (M[0, 0] * c + M[0, 1] * c)
    M[1, 2] = (H - 1) * 0.5 + rr * math.sin(phi) - (M[1, 0] * c + M[1, 1] * c)
    bg = cv2.warpAffine(canvas, M, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    bg = cv2.multiply(bg, (gain * tint[0], gain * tint[1], gain * tint[2], 0))
    # recolour
    out_fg = fg.copy()
    for gid, gi in dec['info'].items():
        enabled = rng.uniform() < 0.7
        hue, sat = rng.uniform(0, 360), rng.uniform(0.15, 0.8)
        bright = math.exp(rng.uniform(math.log(0.6), math.log(1.5)))
        beta = rng.uniform(0.5, 1.0)
        if not enabled or gi['skin']:
            continue
        col = hsv_unit_bgr(hue, sat)
        chat = col / (0.114 * col[0] + 0.587 * col[1] + 0.299 * col[2])
        peak = bright * gi['p98']
        w = 1.0 if chat.max() <= 1 else float(np.clip((255 / peak - 1) / (chat.max() - 1), 0, 1))
        target = w * chat + (1 - w)
        msk = (dec['garment'] == gid) & (alpha >= 0.5)
        v = alpha[msk] * bright * gi['mean_r'] * dec['shading'][msk] * np.exp(beta * dec['log_rel'][msk])
        out_fg[msk] = np.minimum(255 * alpha[msk][:, None], v[:, None] * target[None, :])
    # composite, gamma
    comp = out_fg + (1 - alpha[..., None]) * bg.astype(np.float32)
    comp = np.clip(comp + 0.5, 0, 255).astype(np.uint8)
    comp[circle == 0] = 0
    gamma = math.exp(rng.uniform(math.log(0.5), math.log(2.0)))
    lut = np.clip(255.0 * (np.arange(256) / 255.0) ** gamma + 0.5, 0, 255).astype(np.uint8)
    comp = cv2.LUT(comp, lut)
    # geometry
    s = rng.uniform(0.85, 1.15)
    flip = rng.uniform() < 0.5
    cx, cy = (W - 1) * 0.5, (H - 1) * 0.5
    mm = -1.0 if flip else 1.0
    A = np.array([[mm * s, 0, cx - mm * s * cx], [0, s, cy - s * cy]], np.float64)
    return cv2.warpAffine(comp, A, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--inputs', required=True)
    ap.add_argument('--out', required=True)
    ap.add_argument('--per-frame', type=int, default=4)
    ap.add_argument('--passes', type=int, default=1)
    ap.add_argument('--format', choices=['png', 'jpg'], default='png')
    ap.add_argument('--warmup', type=int, default=0, help='untimed passes first (as bench_augment does one)')
    args = ap.parse_args()
    frames = sorted(glob.glob(os.path.join(args.inputs, 'frames', '*.png')))
    canvases = [cv2.imread(p) for p in sorted(glob.glob(os.path.join(args.inputs, 'backgrounds', '*.png')))]
    os.makedirs(args.out, exist_ok=True)
    rng = np.random.default_rng(1)
    params = [] if args.format == 'png' else [cv2.IMWRITE_JPEG_QUALITY, 95]
    for _ in range(args.warmup):
        for i, path in enumerate(frames):
            img = cv2.resize(cv2.imread(path, cv2.IMREAD_COLOR), (W, H), interpolation=cv2.INTER_AREA)
            alpha, fg, circle = key_frame(img)
            dec = decompose(fg, alpha)
            for k in range(args.per_frame):
                out = render(alpha, fg, circle, dec, canvases[rng.integers(len(canvases))], rng)
                cv2.imwrite(os.path.join(args.out, '%06d_%d.%s' % (i, k, args.format)), out, params)
    decode_s = encode_s = decode_cpu = encode_cpu = 0.0
    t0 = time.perf_counter()
    cpu0 = time.process_time()  # user + system of the process, all threads
    n = 0
    for _ in range(args.passes):
        for i, path in enumerate(frames):
            t, c = time.perf_counter(), time.process_time()
            img = cv2.imread(path, cv2.IMREAD_COLOR)
            decode_s += time.perf_counter() - t
            decode_cpu += time.process_time() - c
            img = cv2.resize(img, (W, H), interpolation=cv2.INTER_AREA)
            alpha, fg, circle = key_frame(img)
            dec = decompose(fg, alpha)
            for k in range(args.per_frame):
                out = render(alpha, fg, circle, dec, canvases[rng.integers(len(canvases))], rng)
                t, c = time.perf_counter(), time.process_time()
                cv2.imwrite(os.path.join(args.out, '%06d_%d.%s' % (i, k, args.format)), out, params)
                encode_s += time.perf_counter() - t
                encode_cpu += time.process_time() - c
                n += 1
    secs = time.perf_counter() - t0
    cpu = time.process_time() - cpu0
    print(json.dumps(dict(samples=n, seconds=secs, samples_per_s=n / secs, cpu_ms_per_sample=1e3 * cpu / n,
                          decode_s=decode_s, encode_s=encode_s,
                          decode_cpu_ms=1e3 * decode_cpu / n, encode_cpu_ms=1e3 * encode_cpu / n,
                          decode_share=decode_s / secs, encode_share=encode_s / secs)))


if __name__ == '__main__':
    main()
