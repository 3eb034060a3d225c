#!/usr/bin/env bash
# Every output of the main job, as one digest per file: the byte-identity check
# for refactors (issue 17: "every output byte-identical before and after").
# Runs synth (both boards, the default and the surface body) -> calibrate
# fisheye -> ingest -> track-rig -> annotate -> augment -> track-body ->
# export coco / yolo-pose / hdf5 / shards with the given binary, then prints
# "sha256  path" for every file it wrote, and the store as an ordered dump
# (scripts/store_dump.py: rows by key, wall-clock columns left out).
#
#   scripts/output_digest.sh EGOCAP OUT > digest.txt
#   diff <(scripts/output_digest.sh old/egocap /tmp/a) <(scripts/output_digest.sh build/cli/egocap /tmp/b)
#
# Size: EGOCAP_DIGEST_FRAMES capture frames (default 3). Truth is read only to
# give annotate the session's mocap offset, as scripts/demo.sh does.
#
# Stores, HDF5 files and data.yaml hold absolute paths, so every run works in
# the same place: OUT is bind-mounted on /tmp/egocap-digest in a private mount
# namespace (unshare, as root). The fisheye calibration runs on one thread:
# with two, Ceres' DENSE_SCHUR elimination sums in thread order and the last
# digits of the model change from run to run. Its report is compared without
# its timings.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
fixed=/tmp/egocap-digest
if [ "${EGOCAP_DIGEST_INSIDE:-}" != 1 ]; then
  egocap=$(realpath "$1")
  rm -rf "$2" && mkdir -p "$2" "$fixed"
  exec env EGOCAP_DIGEST_INSIDE=1 unshare -m --propagation private bash -c \
    'mount --bind "$1" "$2" && exec "$0" "$3" "$2"' "${BASH_SOURCE[0]}" "$(realpath "$2")" "$fixed" "$egocap"
fi
egocap=$1 out=$2
frames=${EGOCAP_DIGEST_FRAMES:-3}
run() { "$egocap" --quiet "$@" > "$out/log.txt" 2>&1 || { echo "output_digest: failed: egocap $*" >&2; tail -20 "$out/log.txt" >&2; exit 1; }; }

for case in "aprilgrid default" "checkerboard surface"; do
  read -r board body <<< "$case"
  dir=$out/$board s=$out/$board/session db=$out/$board/labels.db
  body_opt=()
  [ "$body" = default ] || body_opt=(--body "$body")
  run synth --out "$s" --frames "$frames" --calib-frames 6 --seed 3 --board "$board" "${body_opt[@]}"
  run calibrate fisheye --images "$s/sequences/fisheye_calibration/fisheye/fisheye_left" \
    --board "$s/boards/calib_board.json" --out "$dir/calibration/fisheye_left.txt" \
    --json "$dir/calibration/fisheye_left.json" --report "$dir/calibration/fisheye_left_report.json" --threads 1
  run ingest "$s" --db "$db"
  run track-rig --db "$db" --sequence walk
  offset=$(/usr/bin/python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['sequences']['walk']['mocap_offset_s'])" "$s/truth/mocap.json")
  run annotate --db "$db" --mapping captury --units mm --axes zxy --mocap-offset "$offset"
  run augment --db "$db" --out "$dir/samples" --per-frame 2 --seed 7
  run track-body --db "$db" --iterations 20 --resolution 64
  run export coco --db "$db" --out "$dir/coco" --augmented --masks
  run export yolo-pose --db "$db" --out "$dir/yolo"
  run export hdf5 --db "$db" --out "$dir/hdf5"
  run export shards --db "$db" --out "$dir/shards" --shards 64MB
done
rm -f "$out/log.txt"
cd "$out"
# HDF5 files carry no wall-clock time (the exporter writes none); the store is
# compared row by row, not page by page.
find . -type f ! -name '*.db' ! -name '*.db-wal' ! -name '*.db-shm' ! -name '*_report.json' -print0 | sort -z | xargs -0 sha256sum
for report in */calibration/*_report.json; do
  /usr/bin/python3 -c '
import json, sys
def strip(v):
    if isinstance(v, dict): return {k: strip(x) for k, x in v.items() if "time" not in k}
    if isinstance(v, list): return [strip(x) for x in v]
    return v
print(json.dumps(strip(json.load(open(sys.argv[1]))), sort_keys=True))' "$report" | sha256sum | sed "s|-\$|$report (without timings)|"
done
for db in */labels.db; do
  /usr/bin/python3 "$here/scripts/store_dump.py" "$db" | sha256sum | sed "s|-\$|$db (ordered dump)|"
done
