#!/usr/bin/env bash
# The blind chain's figures on one synth session (issue 20's Must-show), as a
# lab runs it from its recordings alone:
#   synth (a studio calibration take, lens and hand-eye takes, the walk; a
#   mocap whose world is turned and shifted and whose clock runs ahead)
#   -> session init (synth's manifest and true calibration files deleted first)
#   -> calibrate studio -> calibrate fisheye (both) -> calibrate rig, each
#   --update-session -> ingest -> track-rig -> register-mocap (world and
#   offset estimated) -> annotate,
# and only then against the truth: the ring (compare_studio.py), the lenses
# and the rig (compare_calibration.py), the rig poses (compare_rig.py), the
# registration (compare_registration.py), the labels (compare_labels.py).
#   scripts/measure_blind.sh OUT_DIR [SEED BOARD FRAMES MOCAP_NOISE STUDIO_FRAMES VIDEO]
# Defaults: seed 1, aprilgrid, 300 walk frames (10 s), noise-free mocap, a
# 120-frame studio take (4 s); 1280x1024. About 16 minutes on 2 cores (10 of
# them synth). VIDEO=video:
# every camera of every take an mp4 (egocap synth --video), the same scene.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
out=${1:?usage: measure_blind.sh OUT_DIR [SEED BOARD FRAMES MOCAP_NOISE STUDIO_FRAMES VIDEO]}
seed=${2:-1} board=${3:-aprilgrid} frames=${4:-300} noise=${5:-0} studio_frames=${6:-120} video=${7:-}
synth_video= lens_ext=
if [ "$video" = video ]; then synth_video=--video lens_ext=.mp4; fi
egocap=${EGOCAP:-"$here/build/cli/egocap"}
rm -rf "$out"
mkdir -p "$out/calibration"
session="$out/session" db="$out/labels.db"
"$egocap" -q synth --out "$session" --frames "$frames" --calib-frames 16 --studio-calib-frames "$studio_frames" \
  --seed "$seed" --board "$board" --mocap-noise "$noise" --mocap-world-yaw 30 --mocap-world-shift 0.6,-0.4,0.05 \
  --mocap-offset 0.42 --threads 2 $synth_video
rm -rf "$session/session.json" "$session/calibration"
"$egocap" -q session init "$session" --frame-rate 30 > "$out/session_init.txt"
"$egocap" -q calibrate studio "$session" --out "$out/calibration/static" --update-session > "$out/studio.txt"
for cam in fisheye_left fisheye_right; do
  "$egocap" -q calibrate fisheye --images "$session/sequences/fisheye_calibration/fisheye/$cam$lens_ext" \
    --board "$session/boards/calib_board.json" --out "$out/calibration/$cam.txt" --json "$out/calibration/$cam.json" \
    --update-session "$session" --camera "$cam" > "$out/$cam.txt"
done
"$egocap" -q calibrate rig "$session" --out "$out/calibration/rig" --update-session > "$out/rig.txt"
"$egocap" -q ingest "$session" --db "$db"
"$egocap" -q track-rig --db "$db" --sequence walk
"$egocap" -q register-mocap --db "$db" --mapping captury --units mm --json "$out/registration.json"
"$egocap" -q annotate --db "$db" --mapping captury --units mm --mocap-registration require
echo "blind chain: seed $seed, $board, $frames walk frames at 1280x1024, mocap noise $noise m, studio take $studio_frames frames${video:+, videos}"
/usr/bin/python3 "$here/scripts/compare_studio.py" "$session" "$out/calibration/static/studio_calibration.json" | tail -2
/usr/bin/python3 "$here/scripts/compare_calibration.py" "$session" "$out/calibration"
/usr/bin/python3 "$here/scripts/compare_rig.py" "$db" "$session" walk
/usr/bin/python3 "$here/scripts/compare_registration.py" "$db" "$session" walk
/usr/bin/python3 "$here/scripts/compare_labels.py" "$out" walk
