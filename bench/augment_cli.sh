#!/usr/bin/env bash
# `egocap augment` as a user runs it (one process, start-up included: the
# store, the background library, the worker threads) against the plain
# python3-opencv pipeline (bench/augment_baseline.py: key, composite,
# recolour, gamma, scale, mirror, 640x512, JPEG encode per sample; one
# process, start-up included), on the same synth session's fisheye images,
# interleaved REPS times; prints each side's samples/s and the ratio of the
# medians (issue 24: >= 5x on 24 frames x 8 samples).
#
#   bench/augment_cli.sh [FRAMES] [PER_FRAME] [REPS] [WORK_DIR]     defaults 24 8 3
# EGOCAP=path/to/egocap, BUILD=build-dir (for bench_augment's backgrounds).
# The session (synth, 1280x1024 stills, untimed) and its labels (ingest,
# track-rig, register-mocap, annotate; untimed) are made first; a WORK_DIR
# given is kept and its session reused.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
frames=${1:-24} k=${2:-8} reps=${3:-3} work=${4:-}
egocap=${EGOCAP:-"$here/build/cli/egocap"}
build=${BUILD:-"$here/build"}
[ -x "$egocap" ] || { echo "augment_cli.sh: $egocap: build the workbench first" >&2; exit 2; }
[ -x "$build/bench/bench_augment" ] || { echo "augment_cli.sh: build bench_augment first" >&2; exit 2; }
if [ -z "$work" ]; then
  work=$(mktemp -d)
  trap 'rm -rf "$work"' EXIT
fi
mkdir -p "$work"
session="$work/session"
if [ ! -f "$session/session.json" ]; then
  "$egocap" -q synth --out "$session" --frames "$frames" --calib-frames 0 --sequences capture --seed 1 --threads 2 \
    > "$work/synth.log"
fi
if [ ! -f "$work/labelled.db" ]; then
  rm -f "$work/l.db"*
  "$egocap" -q ingest "$session" --db "$work/l.db"
  "$egocap" -q track-rig --db "$work/l.db"
  "$egocap" -q register-mocap --db "$work/l.db" --mapping captury --units mm > /dev/null
  "$egocap" -q annotate --db "$work/l.db" --mapping captury --units mm --mocap-registration require > /dev/null
  mv "$work/l.db" "$work/labelled.db"
fi
# The baseline's inputs: the same fisheye images (the right one flipped, as
# egocap's mirrored record), and bench_augment's floor backgrounds.
rm -rf "$work/in"
mkdir -p "$work/in/frames"
"$build/bench/bench_augment" --prepare "$work/prep" > /dev/null
mv "$work/prep/backgrounds" "$work/in/backgrounds"
rm -rf "$work/prep"
/usr/bin/python3 - "$session" "$work/in/frames" <<'PY'
import glob, os, sys, cv2
session, out = sys.argv[1:3]
for cam in ("fisheye_left", "fisheye_right"):
    for p in sorted(glob.glob(os.path.join(session, "sequences", "walk", "fisheye", cam, "*.png"))):
        img = cv2.imread(p)
        cv2.imwrite(os.path.join(out, f"{cam}_{os.path.basename(p)}"), img)
        if cam == "fisheye_right":
            cv2.imwrite(os.path.join(out, f"mirrored_{os.path.basename(p)}"), cv2.flip(img, 1))
PY
n_images=$(ls "$work/in/frames" | wc -l)
cpp=() py=()
for r in $(seq 1 "$reps"); do
  rm -rf "$work/samples" "$work/run.db"*
  cp "$work/labelled.db" "$work/run.db"
  /usr/bin/time -f "%e" -o "$work/cpp.time" "$egocap" -q augment --db "$work/run.db" --out "$work/samples" \
    --per-frame "$k" --format jpg --threads 2
  n_cpp=$(find "$work/samples" -name '*.jpg' | wc -l)
  cpp+=("$(awk -v n="$n_cpp" '{printf "%.1f", n / $1}' "$work/cpp.time")")
  rm -rf "$work/py_out"
  /usr/bin/time -f "%e" -o "$work/py.time" /usr/bin/python3 "$here/bench/augment_baseline.py" --inputs "$work/in" \
    --out "$work/py_out" --per-frame "$k" --format jpg > /dev/null
  n_py=$(ls "$work/py_out" | wc -l)
  py+=("$(awk -v n="$n_py" '{printf "%.1f", n / $1}' "$work/py.time")")
done
median() { printf '%s\n' "$@" | sort -g | awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2}'; }
mc=$(median "${cpp[@]}") mp=$(median "${py[@]}")
echo "$frames frames, $n_images labelled images, $k samples each, JPEG; $reps interleaved runs, whole processes"
echo "egocap augment (2 threads): samples/s ${cpp[*]}  median $mc  ($n_cpp samples per run)"
echo "python3-opencv baseline   : samples/s ${py[*]}  median $mp  ($n_py samples per run)"
awk -v a="$mc" -v b="$mp" 'BEGIN {printf "ratio of medians: %.1fx\n", a / b}'
