#!/usr/bin/env bash
# The tracker on synth sessions: synth -> ingest -> track-rig -> annotate ->
# track-body, then scripts/compare_body.py against the truth. Only the mocap
# offset is read from truth/ (as scripts/demo.sh does).
# Usage: [BODY=gaussians|surface] scripts/measure_tracker.sh OUT FRAMES "SEEDS" "MOTIONS" [track-body options...]
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
egocap=${EGOCAP:-$here/build/cli/egocap}
out=$1 frames=$2 seeds=$3 motions=$4
shift 4
mkdir -p "$out"
for motion in $motions; do
  for seed in $seeds; do
    s="$out/$motion-s$seed"
    if [ ! -f "$s/session/session.json" ]; then
      "$egocap" -q synth --out "$s/session" --frames "$frames" --calib-frames 0 --seed "$seed" --motion "$motion" --threads 2 \
        --body "${BODY:-gaussians}"
    fi
    rm -f "$s/labels.db"
    "$egocap" -q ingest "$s/session" --db "$s/labels.db"
    "$egocap" -q track-rig --db "$s/labels.db" --sequence "$motion"
    offset=$(/usr/bin/python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['sequences'][sys.argv[2]]['mocap_offset_s'])" "$s/session/truth/mocap.json" "$motion")
    "$egocap" -q annotate --db "$s/labels.db" --mapping captury --units mm --axes zxy --mocap-offset "$offset"
    "$egocap" -q track-body --db "$s/labels.db" "$@"
    /usr/bin/python3 "$here/scripts/compare_body.py" "$s/labels.db" "$s/session" "$motion"
  done
done
