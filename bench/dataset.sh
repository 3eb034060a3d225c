#!/usr/bin/env bash
# The whole chain as one figure (issue 24): a synth session (untimed), then
#   ingest -> track-rig -> register-mocap -> annotate -> augment (2 samples per
#   labelled fisheye image, JPEG) -> export coco --augmented --encode jpg,
# each stage timed by GNU time: wall and CPU (user + system) per rig frame,
# peak RSS; then the projection to 50 000 rig frames (100 000 fisheye images)
# and the decode floor: decoding the frame's 8 static and 2 fisheye views
# with OpenCV (python3-opencv, one process, as a lab's own script would).
#
#   bench/dataset.sh [FRAMES] [video|images] [WORK_DIR]
# Defaults: 300 frames, video, a fresh temporary folder (removed at the end;
# a WORK_DIR given is kept, and a session already in it is reused, so the
# untimed synth can run beforehand: WORK_DIR/session).
# EGOCAP=path/to/egocap picks the binary (default: build/cli/egocap).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
frames=${1:-300} kind=${2:-video} work=${3:-}
# The frames and mirrored views export coco writes itself: JPEG like the
# samples (ENCODE=png for lossless PNGs, ~3x the export's time on video).
encode=${ENCODE:-jpg}
egocap=${EGOCAP:-"$here/build/cli/egocap"}
[ -x "$egocap" ] || { echo "dataset.sh: $egocap: build the workbench first (scripts/setup.sh build)" >&2; exit 2; }
case "$kind" in video | images) ;; *) echo "dataset.sh: expected video or images, got '$kind'" >&2; exit 2 ;; esac
if [ -z "$work" ]; then
  work=$(mktemp -d)
  trap 'rm -rf "$work"' EXIT
fi
mkdir -p "$work"
session="$work/session" db="$work/labels.db"
if [ ! -f "$session/session.json" ]; then
  echo "synth: $frames walk frames, $kind, 1280x1024 (untimed) ..."
  video_flag=
  [ "$kind" = video ] && video_flag=--video
  "$egocap" -q synth --out "$session" --frames "$frames" --calib-frames 0 --sequences capture --seed 1 --threads 2 \
    $video_flag > "$work/synth.log"
fi
rm -rf "$db" "$db-wal" "$db-shm" "$work/samples" "$work/coco"
stages=()
run_stage() {
  local name=$1
  shift
  stages+=("$name")
  if ! /usr/bin/time -f "%e %U %S %M" -o "$work/$name.time" "$@" > "$work/$name.log" 2>&1; then
    echo "dataset.sh: stage $name failed:" >&2
    tail -20 "$work/$name.log" >&2
    exit 1
  fi
}
run_stage ingest "$egocap" -q ingest "$session" --db "$db"
run_stage track-rig "$egocap" -q track-rig --db "$db"
run_stage register-mocap "$egocap" -q register-mocap --db "$db" --mapping captury --units mm
run_stage annotate "$egocap" -q annotate --db "$db" --mapping captury --units mm --mocap-registration require
run_stage augment "$egocap" -q augment --db "$db" --out "$work/samples" --per-frame 2 --format jpg --threads 2
run_stage export "$egocap" -q export coco --db "$db" --out "$work/coco" --augmented --encode "$encode"
samples=$(find "$work/samples" -name '*.jpg' | wc -l)

# The decode floor: every view of every frame once, one process.
/usr/bin/python3 - "$session" "$kind" "$work/decode.json" <<'PY'
import glob, json, os, sys, time
import cv2
session, kind, out = sys.argv[1:4]
cv2.setNumThreads(1)
seq = os.path.join(session, "sequences", "walk")
views = {"static": sorted(glob.glob(os.path.join(seq, "static", "*"))),
         "fisheye": sorted(glob.glob(os.path.join(seq, "fisheye", "*")))}
result = {}
for group, paths in views.items():
    t0, n = time.perf_counter(), 0
    for p in paths:
        if kind == "video":
            cap = cv2.VideoCapture(p)
            while True:
                ok, _ = cap.read()
                if not ok:
                    break
                n += 1
            cap.release()
        else:
            for f in sorted(glob.glob(os.path.join(p, "*.png"))):
                cv2.imread(f, cv2.IMREAD_UNCHANGED)
                n += 1
    result[group] = {"views": len(paths), "images": n, "seconds": time.perf_counter() - t0}
json.dump(result, open(out, "w"))
PY

/usr/bin/python3 - "$work" "$frames" "$kind" "$samples" "${stages[@]}" <<'PY'
import json, sys
work, frames, kind, samples = sys.argv[1], int(sys.argv[2]), sys.argv[3], int(sys.argv[4])
stages = sys.argv[5:]
rows, total_wall, total_cpu, peak = [], 0.0, 0.0, 0
for s in stages:
    wall, user, system, rss_kb = open(f"{work}/{s}.time").read().split()[-4:]
    wall, cpu, rss = float(wall), float(user) + float(system), int(rss_kb) * 1024
    rows.append((s, wall, cpu, rss))
    total_wall, total_cpu, peak = total_wall + wall, total_cpu + cpu, max(peak, rss)
target = 50000
print(f"dataset.sh: {frames} rig frames ({kind}, 8 static + 2 fisheye views at 1280x1024), "
      f"{samples} augmented samples (2 per labelled fisheye image), 2 cores")
print(f"{'stage':<15} {'wall ms/frame':>14} {'CPU ms/frame':>13} {'peak RSS MiB':>13} {'50k frames, h':>14}")
for s, wall, cpu, rss in rows:
    print(f"{s:<15} {1e3 * wall / frames:>14.1f} {1e3 * cpu / frames:>13.1f} {rss / 2**20:>13.0f} "
          f"{wall / frames * target / 3600:>14.2f}")
print(f"{'all':<15} {1e3 * total_wall / frames:>14.1f} {1e3 * total_cpu / frames:>13.1f} {peak / 2**20:>13.0f} "
      f"{total_wall / frames * target / 3600:>14.2f}")
bound = max(rows, key=lambda r: r[1])
print(f"bounded by {bound[0]}: {100 * bound[1] / total_wall:.0f} % of the wall time")
d = json.load(open(f"{work}/decode.json"))
per = {g: 1e3 * v["seconds"] / max(1, v["images"]) for g, v in d.items()}
floor = sum(d[g]["views"] * per[g] for g in d)
print(f"decode floor (OpenCV, one core): static {per['static']:.2f} ms per view, fisheye {per['fisheye']:.2f} ms per "
      f"view; {floor:.1f} ms per frame of {d['static']['views']} + {d['fisheye']['views']} views, "
      f"{floor / 2:.1f} ms on 2 cores = {floor / 2 * target / 3.6e6:.2f} h for 50k frames")
# Issue 24's image-session figure: track-rig against decoding its 8 static views with OpenCV on 2 cores.
track = next(r for r in rows if r[0] == "track-rig")
static_2 = d["static"]["views"] * per["static"] / 2
print(f"track-rig {1e3 * track[1] / frames:.1f} ms per frame against {static_2:.1f} ms to decode its "
      f"{d['static']['views']} static views with OpenCV on 2 cores: {1e3 * track[1] / frames / static_2:.2f}x")
PY
