#!/usr/bin/env bash
# The studio ring's calibration against the truth, on a synth take:
#   synth (a studio_calibration sequence only) -> egocap calibrate studio
#   -> scripts/compare_studio.py.
# Usage: scripts/measure_studio.sh OUT_DIR [BOARD SEED RESOLUTION FRAMES [calibrate studio options...]]
#   defaults: aprilgrid 1 1280x1024 60. OUT_DIR is replaced.
# Prints the calibration's summary, its wall time and peak memory, and the
# comparison (per camera, then the worst of each figure).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
egocap=${EGOCAP:-"$here/build/cli/egocap"}  # EGOCAP: another build of it
out=${1:?usage: measure_studio.sh OUT_DIR [BOARD SEED RESOLUTION FRAMES [options...]]}
board=${2:-aprilgrid} seed=${3:-1} res=${4:-1280x1024} frames=${5:-60}
shift $(( $# < 5 ? $# : 5 ))
[ -x "$egocap" ] || { echo "measure_studio.sh: build egocap first (scripts/setup.sh build -- egocap)" >&2; exit 2; }
"$egocap" -q synth --out "$out" --force --seed "$seed" --board "$board" --frames 1 --calib-frames 0 \
  --studio-calib-frames "$frames" --sequences studio_calibration --resolution "$res"
echo "== calibrate studio: $board, seed $seed, $res, $frames frames $*"
/usr/bin/time -f "calibrate studio: %e s wall, %M kB peak" "$egocap" -q calibrate studio "$out" "$@"
/usr/bin/python3 "$here/scripts/compare_studio.py" "$out"
