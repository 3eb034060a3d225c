#!/usr/bin/env bash
# The main job end to end on the built-in synthetic studio:
#   synth -> calibrate fisheye -> ingest -> track-rig -> annotate -> augment
#   -> export coco, every step a real `egocap` command on real files.
# Usage: scripts/demo.sh [OUT_DIR]   (default demo-out/; replaced if it exists)
# Size: EGOCAP_DEMO_FRAMES (default 12) capture frames at 1280x1024.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
out=${1:-"$here/demo-out"}
frames=${EGOCAP_DEMO_FRAMES:-12}
export CCACHE_NOHASHDIR=true CCACHE_BASEDIR="$here"

# Only what the demo runs: the `egocap` binary (the tests and benchmarks are
# scripts/test.sh's).
"$here/scripts/setup.sh" "$here/build" -- egocap
egocap="$here/build/cli/egocap"
rm -rf "$out"
mkdir -p "$out"
session="$out/session" db="$out/labels.db"
step() { echo; echo "== $* =="; }

step "1/7 synth: a studio session with ground truth ($frames frames, 8 static + 2 fisheye views)"
"$egocap" synth --out "$session" --frames "$frames" --calib-frames 12 --seed 1 --board aprilgrid

step "2/7 calibrate fisheye: OCamCalib model of each fisheye lens from its calibration sequence"
for cam in fisheye_left fisheye_right; do
  "$egocap" calibrate fisheye --images "$session/sequences/fisheye_calibration/fisheye/$cam" \
    --board "$session/boards/calib_board.json" --out "$out/calibration/$cam.txt" \
    --json "$out/calibration/$cam.json" --report "$out/calibration/${cam}_report.json"
done
echo "true vs calibrated lens (first lines of each): see $session/calibration/fisheye/ and $out/calibration/"

step "3/7 ingest: manifest, cameras, sequences and frames into the label store"
"$egocap" ingest "$session" --db "$db"

step "4/7 track-rig: the head rig's pose per frame from the static cameras"
"$egocap" track-rig --db "$db" --sequence walk

step "5/7 annotate: mocap (BVH) -> 18 labels -> world -> rig -> fisheye pixels, visibility, mirroring"
# The mocap system's clock offset and axes are what a lab knows from its sync
# event and its mocap export settings; the studio writes them in truth/mocap.json
# (mocap_offset_s: t_mocap = t_video + offset, exactly annotate's --mocap-offset).
offset=$(/usr/bin/python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['sequences']['walk']['mocap_offset_s'])" "$session/truth/mocap.json")
"$egocap" annotate --db "$db" --mapping captury --units mm --axes zxy --mocap-offset "$offset"

step "6/7 augment: green-screen keying, floor backgrounds, recolouring, gamma, mirror, scale, 640x512"
"$egocap" augment --db "$db" --out "$out/samples" --per-frame 2 --seed 7

step "7/7 export coco: keypoints JSON split by subject, the augmented samples too"
"$egocap" export coco --db "$db" --out "$out/coco" --augmented

step "accuracy against the studio's truth"
/usr/bin/python3 "$here/scripts/compare_rig.py" "$db" "$session" walk
/usr/bin/python3 "$here/scripts/compare_labels.py" "$out" walk

step "the store"
"$egocap" db info --db "$db"
echo
echo "demo done: session $session, store $db, samples $out/samples, COCO $out/coco"
echo "look at it in a browser: $egocap view --db $db   (then open http://127.0.0.1:8765/)"
