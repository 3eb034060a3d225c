#!/usr/bin/python3
"""How long `egocap view` takes to serve a frame view (issue 21: "a 1280x1024
frame view loads in under 200 ms on this machine"), measured over loopback
the way the page loads it: the frame's JSON, then its 10 images (8 studio
views asked 320 px wide, 2 fisheye views 640 px wide, as viewer/web/app.js
asks) over 6 parallel connections (a browser's per-host limit), then the 8
views' board detections likewise. Cases, each repeated and reported as
median / min / max:
  unseen a frame never shown before, in a fresh `egocap view --no-prefetch`
         that has shown another frame (a jump on the timeline): every image
         decoded from its PNG, scaled and encoded, every detection computed;
         also the server's CPU time for it, which depends less on what else
         the machine runs (on 2 idle cores the wall time is about half);
  first  the first frame view after the server started: the same plus the
         session's one-time set-up (the board and the detector are loaded);
  warm   the same frame again from the same server (the LRU cache);
  next   with prefetch (the default): frame k viewed, 0.5 s (a key press
         later), then frame k+1 timed — the → case.
Usage: bench/viewer_load.py EGOCAP DB [REPS]
"""
import concurrent.futures
import http.client
import json
import os
import re
import statistics
import subprocess
import sys
import time
import urllib.parse


def get(port, path):
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    c.request("GET", path)
    r = c.getresponse()
    body = r.read()
    c.close()
    if r.status != 200:
        raise RuntimeError(f"{path}: HTTP {r.status} {body[:200]!r}")
    return body


def start(egocap, db, *extra):
    p = subprocess.Popen([egocap, "-q", "view", "--db", db, "--port", "0", *extra],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    line = p.stdout.readline()
    m = re.search(r"http://127\.0\.0\.1:(\d+)/", line)
    if not m:
        p.kill()
        raise RuntimeError(f"egocap view said: {line}")
    return p, int(m.group(1))


def stop(p):
    p.terminate()
    p.wait(timeout=10)


def load_frame(port, frame_path, pool, pid=None, cpu=None):
    """Seconds to the frame's JSON + images, and to its detections after that;
    with `pid`, appends the server's CPU seconds for the JSON + images to `cpu`."""
    c0 = cpu_s(pid) if pid else 0
    t0 = time.perf_counter()
    frame = json.loads(get(port, frame_path))
    images = [v["image"] for v in frame["static_views"] + frame["fisheye_views"] if v["image"]]
    list(pool.map(lambda u: get(port, u), images))
    t_images = time.perf_counter() - t0
    if pid:
        cpu.append(cpu_s(pid) - c0)
    det = [v["detections"] for v in frame["static_views"] if v.get("detections")]
    list(pool.map(lambda u: get(port, u), det))
    return t_images, time.perf_counter() - t0, len(images), len(det)


def cpu_s(pid):
    """User + system CPU seconds of a process so far (/proc/PID/stat)."""
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def summary(name, xs):
    ms = [1000 * x for x in xs]
    return f"{name:38s} median {statistics.median(ms):7.1f} ms  (min {min(ms):6.1f}, max {max(ms):6.1f}, n={len(ms)})"


def main():
    egocap, db = sys.argv[1], sys.argv[2]
    reps = int(sys.argv[3]) if len(sys.argv) > 3 else 9
    p, port = start(egocap, db, "--no-prefetch")
    sessions = json.loads(get(port, "/api/sessions"))
    seq = next(q for s in sessions for q in s["sequences"] if q["kind"] == "capture" and q["frames_in_store"] > 1)
    base = f"/api/session/{urllib.parse.quote(seq['session'])}/sequence/{urllib.parse.quote(seq['sequence'])}"
    indices = [f["index"] for f in json.loads(get(port, base))["frames"]]
    first = json.loads(get(port, f"{base}/frame/{indices[0]}"))
    stop(p)
    sizes = {(v["width"], v["height"]) for v in first["static_views"] + first["fisheye_views"]}
    print(f"store {db}: session {seq['session']}, sequence {seq['sequence']}, {len(indices)} frames; "
          f"image sizes {sorted(sizes)}; load {open('/proc/loadavg').read().split()[:3]}")
    pool = concurrent.futures.ThreadPoolExecutor(6)
    cold_images, cold_all, warm_images, next_images, next_all, cold_cpu, cold_cpu_images = [], [], [], [], [], [], []
    counts = None
    unseen_images, unseen_all, unseen_cpu = [], [], []
    for r in range(reps):
        # A frame never shown, in a server that has shown another one (its
        # session's board and detector are loaded): a jump on the timeline.
        p, port = start(egocap, db, "--no-prefetch")
        load_frame(port, f"{base}/frame/{indices[0]}", pool)
        ti, ta, _, _ = load_frame(port, f"{base}/frame/{indices[1 + r % (len(indices) - 1)]}", pool, p.pid, unseen_cpu)
        unseen_images.append(ti)
        unseen_all.append(ta)
        stop(p)
    for r in range(reps):
        p, port = start(egocap, db, "--no-prefetch")
        path = f"{base}/frame/{indices[r % len(indices)]}"
        c0 = cpu_s(p.pid)
        ti, ta, ni, nd = load_frame(port, path, pool, p.pid, cold_cpu_images)
        cold_cpu.append(cpu_s(p.pid) - c0)
        counts = (ni, nd)
        cold_images.append(ti)
        cold_all.append(ta)
        warm_images.append(load_frame(port, path, pool)[0])
        stop(p)
    p, port = start(egocap, db)
    time.sleep(2)  # the start's own prefetch of frame 0
    for r in range(reps):
        k = r % (len(indices) - 1)
        load_frame(port, f"{base}/frame/{indices[k]}", pool)
        time.sleep(0.5)
        ti, ta, _, _ = load_frame(port, f"{base}/frame/{indices[k + 1]}", pool)
        next_images.append(ti)
        next_all.append(ta)
        # forget frame k + 1 for the next round: a fresh server
        stop(p)
        p, port = start(egocap, db)
        time.sleep(2)
    stop(p)
    print(f"a frame view: its JSON + {counts[0]} images; overlays complete: + {counts[1]} detections")
    print(summary("unseen frame: JSON + images", unseen_images))
    print(summary("unseen frame: + detections", unseen_all))
    print(summary("unseen frame: server CPU, JSON+images", unseen_cpu))
    print(summary("first view after start: JSON+images", cold_images))
    print(summary("first view after start: + detections", cold_all))
    print(summary("first view: server CPU, JSON + images", cold_cpu_images))
    print(summary("first view: server CPU, + detections", cold_cpu))
    print(summary("warm (cached): JSON + images", warm_images))
    print(summary("next frame (→, prefetched)", next_images))
    print(summary("next frame, + detections", next_all))


if __name__ == "__main__":
    main()
