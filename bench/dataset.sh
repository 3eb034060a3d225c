#!/usr/bin/env bash
# The whole chain as one figure (issue 24): synth sessions (untimed), then
#   ingest -> track-rig -> register-mocap -> annotate -> augment (2 samples per
#   fisheye image, JPEG) -> export coco --augmented --encode jpg,
# each stage timed by GNU time: wall and CPU (user + system) per rig frame,
# peak RSS; then the projection to 50 000 rig frames (100 000 fisheye images)
# and the decode floor: decoding the frame's 8 static and 2 fisheye views
# with OpenCV (python3-opencv, one process, as a lab's own script would).
#
# The fisheye images are the paper's training set: per rig frame the left
# camera's own image and the right camera's mirrored into the left camera
# (annotate's mirrored record; EgoCap trains one detector on both), i.e.
# `augment --camera fisheye_left`: 2 images and 4 samples per rig frame.
# RECORDS=all augments every labelled record instead (also the right
# camera's own image: 3 images, 6 samples per frame).
#
# Two projections. "linear" scales the FRAMES-frame run's time, start-ups
# included, to 50 000 frames. "fixed + marginal" also runs the chain on a
# shorter session (SHORT frames, default FRAMES / 5, same seed) and takes
# each stage's cost per added frame (the slope between the two runs) and
# its start-up (what is left at 0 frames: process start, the girth fit, the
# background library, opening the videos), paid once for one 50 000-frame
# sequence: start-up + 50 000 x per added frame. SHORT=0 skips it.
#
#   bench/dataset.sh [FRAMES] [video|images] [WORK_DIR]
# Defaults: 300 frames, video, a fresh temporary folder (removed at the end;
# a WORK_DIR given is kept, and the sessions already in it are reused, so
# the untimed synth can run beforehand: WORK_DIR/session, WORK_DIR/short/session).
# EGOCAP=path/to/egocap picks the binary (default: build/cli/egocap);
# BOARD=checkerboard renders the rig board as a checkerboard (default aprilgrid).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
frames=${1:-300} kind=${2:-video} work=${3:-}
short=${SHORT:-$((frames / 5))}
board=${BOARD:-aprilgrid}
records=${RECORDS:-paper}
case "$records" in
  paper) camera_flag=(--camera fisheye_left) ;;
  all) camera_flag=() ;;
  *) echo "dataset.sh: RECORDS: expected paper or all, got '$records'" >&2; exit 2 ;;
esac
if [ "$short" -ne 0 ] && [ "$short" -ge "$frames" ]; then
  echo "dataset.sh: SHORT ($short) must be below FRAMES ($frames), or 0" >&2
  exit 2
fi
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
# run_chain DIR N: synth (untimed, unless DIR/session exists), then the timed stages into DIR
run_chain() {
  local dir=$1 n=$2
  local session="$dir/session" db="$dir/labels.db"
  mkdir -p "$dir"
  local have=
  [ -f "$session/session.json" ] &&
    have=$(/usr/bin/python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["sequences"][0]["num_frames"])' \
      "$session/session.json")
  if [ "$have" != "$n" ]; then
    [ -n "$have" ] && echo "dataset.sh: $session has $have frames, not $n: rendering it again"
    rm -rf "$session"
    echo "synth: $n walk frames, $kind, $board, 1280x1024 (untimed) ..."
    local video_flag=
    [ "$kind" = video ] && video_flag=--video
    "$egocap" -q synth --out "$session" --frames "$n" --calib-frames 0 --sequences capture --seed 1 --threads 2 \
      --board "$board" $video_flag > "$dir/synth.log"
  fi
  rm -rf "$db" "$db-wal" "$db-shm" "$dir/samples" "$dir/coco"
  echo "chain on $n frames ..."
  run_stage "$dir" ingest "$egocap" -q ingest "$session" --db "$db"
  run_stage "$dir" track-rig "$egocap" -q track-rig --db "$db"
  run_stage "$dir" register-mocap "$egocap" -q register-mocap --db "$db" --mapping captury --units mm
  run_stage "$dir" annotate "$egocap" -q annotate --db "$db" --mapping captury --units mm --mocap-registration require
  run_stage "$dir" augment "$egocap" -q augment --db "$db" --out "$dir/samples" --per-frame 2 --format jpg --threads 2 \
    "${camera_flag[@]}"
  run_stage "$dir" export "$egocap" -q export coco --db "$db" --out "$dir/coco" --augmented --encode "$encode"
  find "$dir/samples" -name '*.jpg' | wc -l > "$dir/samples.count"
}
stages=(ingest track-rig register-mocap annotate augment export)
run_stage() {
  local dir=$1 name=$2
  shift 2
  if ! /usr/bin/time -f "%e %U %S %M" -o "$dir/$name.time" "$@" > "$dir/$name.log" 2>&1; then
    echo "dataset.sh: stage $name failed:" >&2
    tail -20 "$dir/$name.log" >&2
    exit 1
  fi
}
[ "$short" -ne 0 ] && run_chain "$work/short" "$short"
run_chain "$work" "$frames"
session="$work/session"
samples=$(cat "$work/samples.count")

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

/usr/bin/python3 - "$work" "$frames" "$kind" "$samples" "$short" "$records" "$board" "${stages[@]}" <<'PY'
import json, os, sys
work, frames, kind, samples, short = sys.argv[1], int(sys.argv[2]), sys.argv[3], int(sys.argv[4]), int(sys.argv[5])
records, board, stages = sys.argv[6], sys.argv[7], sys.argv[8:]
target = 50000

def read(dir_):
    rows = {}
    for s in stages:
        wall, user, system, rss_kb = open(f"{dir_}/{s}.time").read().split()[-4:]
        rows[s] = (float(wall), float(user) + float(system), int(rss_kb) * 1024)
    return rows

long_rows = read(work)
images = "left + right mirrored to left" if records == "paper" else "every labelled record"
print(f"dataset.sh: {frames} rig frames ({kind}, {board}, 8 static + 2 fisheye views at 1280x1024), "
      f"{samples} augmented samples (2 per fisheye image: {images}), 2 cores")
print(f"{'stage':<15} {'wall ms/frame':>14} {'CPU ms/frame':>13} {'peak RSS MiB':>13} {'50k frames, h':>14}")
total_wall = total_cpu = peak = 0
for s in stages:
    wall, cpu, rss = long_rows[s]
    total_wall, total_cpu, peak = total_wall + wall, total_cpu + cpu, max(peak, rss)
    print(f"{s:<15} {1e3 * wall / frames:>14.1f} {1e3 * cpu / frames:>13.1f} {rss / 2**20:>13.0f} "
          f"{wall / frames * target / 3600:>14.2f}")
print(f"{'all':<15} {1e3 * total_wall / frames:>14.1f} {1e3 * total_cpu / frames:>13.1f} {peak / 2**20:>13.0f} "
      f"{total_wall / frames * target / 3600:>14.2f}")
bound = max(stages, key=lambda s: long_rows[s][0])
print(f"linear: {total_wall / frames * target / 3600:.2f} h for 50k frames; bounded by {bound}: "
      f"{100 * long_rows[bound][0] / total_wall:.0f} % of the wall time")
if short:
    short_rows = read(f"{work}/short")
    print(f"fixed + marginal, from the {short}- and {frames}-frame runs:")
    print(f"{'stage':<15} {'per added frame, ms':>20} {'start-up, s':>12} {'50k frames, h':>14}")
    t_fixed = t_slope = 0.0
    for s in stages:
        slope = (long_rows[s][0] - short_rows[s][0]) / (frames - short)
        fixed = long_rows[s][0] - slope * frames
        t_fixed, t_slope = t_fixed + fixed, t_slope + slope
        print(f"{s:<15} {1e3 * slope:>20.1f} {fixed:>12.2f} {(fixed + slope * target) / 3600:>14.2f}")
    bound = max(stages, key=lambda s: long_rows[s][0] - short_rows[s][0])
    print(f"{'all':<15} {1e3 * t_slope:>20.1f} {t_fixed:>12.2f} {(t_fixed + t_slope * target) / 3600:>14.2f}")
    print(f"fixed + marginal: {(t_fixed + t_slope * target) / 3600:.2f} h for 50k frames; bounded by {bound}")
d = json.load(open(f"{work}/decode.json"))
per = {g: 1e3 * v["seconds"] / max(1, v["images"]) for g, v in d.items()}
floor = sum(d[g]["views"] * per[g] for g in d)
print(f"decode floor (OpenCV, one core): static {per['static']:.2f} ms per view, fisheye {per['fisheye']:.2f} ms per "
      f"view; {floor:.1f} ms per frame of {d['static']['views']} + {d['fisheye']['views']} views, "
      f"{floor / 2:.1f} ms on 2 cores = {floor / 2 * target / 3.6e6:.2f} h for 50k frames")
# Issue 24's image-session figure: track-rig against decoding its 8 static views with OpenCV on 2 cores.
track = long_rows["track-rig"]
static_2 = d["static"]["views"] * per["static"] / 2
print(f"track-rig {1e3 * track[0] / frames:.1f} ms per frame against {static_2:.1f} ms to decode its "
      f"{d['static']['views']} static views with OpenCV on 2 cores: {1e3 * track[0] / frames / static_2:.2f}x")
PY
