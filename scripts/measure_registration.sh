#!/usr/bin/env bash
# The mocap registration's figures on one synth session, as a lab runs it:
# synth (a mocap whose world is turned and shifted and whose clock runs ahead)
# -> ingest -> track-rig -> register-mocap -> annotate, then against the
# truth: scripts/compare_registration.py and scripts/compare_labels.py.
#   scripts/measure_registration.sh OUT_DIR [SEED BOARD FRAMES RESOLUTION MOCAP_NOISE]
# Defaults: seed 1, aprilgrid, 150 frames (5 s of the walk), 1280x1024 (the
# studio's), noise-free mocap; 0.015 is the default Captury-like noise.
# Uses build/cli/egocap (build it first). Minutes: 150 frames at 1280x1024
# render in ~8 min on 2 cores and track in ~2.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
out=${1:?usage: measure_registration.sh OUT_DIR [SEED BOARD FRAMES RESOLUTION MOCAP_NOISE]}
seed=${2:-1} board=${3:-aprilgrid} frames=${4:-150} resolution=${5:-1280x1024} noise=${6:-0}
egocap="$here/build/cli/egocap"
rm -rf "$out"
mkdir -p "$out"
session="$out/session" db="$out/labels.db"
"$egocap" -q synth --out "$session" --frames "$frames" --calib-frames 0 --seed "$seed" --board "$board" \
  --resolution "$resolution" --sequences capture --mocap-noise "$noise" --mocap-world-yaw 30 \
  --mocap-world-shift 0.6,-0.4,0.05 --mocap-offset 0.42 --threads 2
"$egocap" -q ingest "$session" --db "$db"
"$egocap" -q track-rig --db "$db"
"$egocap" -q register-mocap --db "$db" --mapping captury --units mm --json "$out/registration.json"
"$egocap" -q annotate --db "$db" --mapping captury --units mm --mocap-registration require
echo "seed $seed, $board, $frames frames at $resolution, mocap noise $noise m:"
/usr/bin/python3 "$here/scripts/compare_rig.py" "$db" "$session" walk
/usr/bin/python3 "$here/scripts/compare_registration.py" "$db" "$session" walk
/usr/bin/python3 "$here/scripts/compare_labels.py" "$out" walk
