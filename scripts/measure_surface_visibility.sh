#!/usr/bin/env bash
# annotate's visibility against a body it does not share: a synth session whose
# fisheye views and truth visibility come from the surface body
# (synth/surface_body.h, `egocap synth --body surface`), then the demo's
# pipeline (ingest -> track-rig -> annotate, with and without the girth fit)
# and scripts/compare_visibility.py on the result. Not part of CI (minutes).
# Usage: scripts/measure_surface_visibility.sh [OUT_DIR] [FRAMES] [SEED]
#   (defaults: measure-surface-out/, 48 frames, seed 1; OUT_DIR is replaced)
#   EGOCAP_MEASURE_BODY=gaussians runs the same on the default Gaussian body
#   (the baseline: annotate against the body it shares; no 1 cm columns).
#   EGOCAP_MEASURE_MOCAP_NOISE=0 gives the mocap no noise (synth's --mocap-noise,
#   σ per axis in metres; unset: synth's default): what the occlusion body alone
#   gets right or wrong.
# Like scripts/demo.sh, the pipeline reads no truth/ except the mocap clock
# offset that a lab knows from its sync event (truth/mocap.json mocap_offset_s).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
out=${1:-"$here/measure-surface-out"}
frames=${2:-48}
seed=${3:-1}
body=${EGOCAP_MEASURE_BODY:-surface}
noise_args=()
[ -n "${EGOCAP_MEASURE_MOCAP_NOISE:-}" ] && noise_args=(--mocap-noise "$EGOCAP_MEASURE_MOCAP_NOISE")
egocap=${EGOCAP:-"$here/build/cli/egocap"}
[ -x "$egocap" ] || { echo "build egocap first (scripts/setup.sh build -- egocap)" >&2; exit 2; }
rm -rf "$out"
mkdir -p "$out"
session="$out/session"
step() { echo; echo "== $* =="; }

step "synth --body $body: $frames walk frames, seed $seed ${noise_args[*]:-}"
"$egocap" synth --out "$session" --frames "$frames" --calib-frames 0 --seed "$seed" --board aprilgrid --body "$body" \
  ${noise_args[@]+"${noise_args[@]}"}

step "ingest + track-rig"
"$egocap" ingest "$session" --db "$out/tracked.db"
"$egocap" track-rig --db "$out/tracked.db" --sequence walk

offset=$(/usr/bin/python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['sequences']['walk']['mocap_offset_s'])" "$session/truth/mocap.json")
for variant in girth-fit no-girth-fit; do
  step "annotate ($variant)"
  cp "$out/tracked.db" "$out/labels-$variant.db"
  extra=()
  [ "$variant" = no-girth-fit ] && extra=(--no-girth-fit)
  "$egocap" annotate --db "$out/labels-$variant.db" --mapping captury --units mm --axes zxy --mocap-offset "$offset" \
    ${extra[@]+"${extra[@]}"}
done

for variant in girth-fit no-girth-fit; do
  step "visibility: annotate ($variant) vs the $body body's own occlusion test"
  /usr/bin/python3 "$here/scripts/compare_visibility.py" "$out/labels-$variant.db" "$session" walk
done
