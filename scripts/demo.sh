#!/usr/bin/env bash
# The main job end to end on the built-in synthetic studio, blind: every
# calibration is made from the session's own recordings, and the studio's
# truth is read only at the end, to compare.
#   synth -> session init -> calibrate studio -> calibrate fisheye -> calibrate
#   rig -> ingest -> track-rig -> register-mocap -> annotate -> validate ->
#   augment -> export coco,
#   every step a real `egocap` command on real files.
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

step "1/13 synth: a studio session with ground truth ($frames frames, 8 static + 2 fisheye views, calibration takes)"
"$egocap" synth --out "$session" --frames "$frames" --calib-frames 16 --studio-calib-frames 30 --seed 1 --board aprilgrid

step "2/13 session init: the manifest from the recordings alone (synth's manifest and true calibration files deleted)"
rm -rf "$session/session.json" "$session/calibration"
"$egocap" session init "$session" --frame-rate 30

step "3/13 calibrate studio: every static camera's intrinsics and pose from the board carried through the volume"
# The take's first frame has the board flat on the floor at the origin: it sets
# the world. --update-session: the manifest names the calibrated cameras from now on.
"$egocap" calibrate studio "$session" --out "$out/calibration/static" --update-session

step "4/13 calibrate fisheye: OCamCalib model of each fisheye lens from its calibration sequence"
for cam in fisheye_left fisheye_right; do
  "$egocap" calibrate fisheye --images "$session/sequences/fisheye_calibration/fisheye/$cam" \
    --board "$session/boards/calib_board.json" --out "$out/calibration/$cam.txt" \
    --json "$out/calibration/$cam.json" --report "$out/calibration/${cam}_report.json" \
    --update-session "$session" --camera "$cam"
done

step "5/13 calibrate rig: board->fisheye transforms from the hand-eye sequence (calibrated ring and lenses)"
"$egocap" calibrate rig "$session" --out "$out/calibration/rig" --update-session

step "6/13 ingest: manifest, cameras, sequences and frames into the label store"
"$egocap" ingest "$session" --db "$db"

step "7/13 track-rig: the head rig's pose per frame from the static cameras"
"$egocap" track-rig --db "$db" --sequence walk

step "8/13 register-mocap: the mocap's clock offset from the tracked rig and the mocap's head"
# A lab does not know its mocap system's clock offset to the millisecond: it is
# estimated here from what was recorded, not read from the studio's truth. The
# studio's mocap is Captury-like, calibrated with the studio's own cameras, so
# its world is the studio's through its export axes (zxy, from its export
# settings); a mocap with a world of its own: drop --axes and the rotation and
# translation are estimated too (that needs a longer take than the demo's 12
# frames: scripts/measure_registration.sh).
"$egocap" register-mocap --db "$db" --mapping captury --units mm --axes zxy

step "9/13 annotate: mocap (BVH) -> 18 labels -> world -> rig -> fisheye pixels, visibility, mirroring"
# The stored registration places the mocap (no --mocap-offset or --axes).
"$egocap" annotate --db "$db" --mapping captury --units mm --mocap-registration require

step "10/13 validate: named faults of the labels (clock, rig glitches, left/right, mocap dropouts, images) into qc_results"
"$egocap" validate --db "$db"

step "11/13 qc report: the store's verdicts, timelines and worst frames as one HTML page"
"$egocap" qc report --db "$db" --out "$out/qc"

step "12/13 augment: green-screen keying, floor backgrounds, recolouring, gamma, mirror, scale, 640x512"
"$egocap" augment --db "$db" --out "$out/samples" --per-frame 2 --seed 7

step "13/13 export coco: keypoints JSON split by subject, the augmented samples too"
"$egocap" export coco --db "$db" --out "$out/coco" --augmented

step "accuracy against the studio's truth"
/usr/bin/python3 "$here/scripts/compare_studio.py" "$session" "$out/calibration/static/studio_calibration.json"
/usr/bin/python3 "$here/scripts/compare_calibration.py" "$session" "$out/calibration"
/usr/bin/python3 "$here/scripts/compare_rig.py" "$db" "$session" walk
/usr/bin/python3 "$here/scripts/compare_registration.py" "$db" "$session" walk
/usr/bin/python3 "$here/scripts/compare_labels.py" "$out" walk
# The same report with the paper's PCK/AUC of the labels against the truth.
"$egocap" qc report --db "$db" --out "$out/qc-truth" --truth "$session"

step "the store"
"$egocap" db info --db "$db"
echo
echo "demo done: session $session, store $db, samples $out/samples, COCO $out/coco"
echo "QC report: $out/qc/report.html (against the truth: $out/qc-truth/report.html)"
echo "look at it in a browser: $egocap view --db $db   (then open http://127.0.0.1:8765/)"
