#!/usr/bin/env bash
# The web viewer's frame-view load time (bench/viewer_load.py) on a store of
# 1280x1024 views: the given store, or one made here from the synth fixture
# walk-aprilgrid-s1 (ingest, track-rig, annotate: the demo's steps; the
# fixture is rendered by `ctest -R fixture.walk-aprilgrid-s1`).
#   bash bench/viewer.sh [DB [REPS]]      e.g. bash bench/viewer.sh demo-out/labels.db
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${BUILD:-$here/build}
egocap=$build/cli/egocap
[ -x "$egocap" ] || { echo "build egocap first (scripts/setup.sh $build -- egocap)" >&2; exit 2; }
db=${1:-}
if [ -z "$db" ]; then
  session=$build/test-tmp/fixtures/walk-aprilgrid-s1
  [ -f "$session/session.json" ] || { echo "render the fixture first: ctest --test-dir $build -R fixture.walk-aprilgrid-s1" >&2; exit 2; }
  work=$(mktemp -d)
  trap 'rm -rf "$work"' EXIT
  db=$work/labels.db
  offset=$(/usr/bin/python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['sequences']['walk']['mocap_offset_s'])" "$session/truth/mocap.json")
  "$egocap" -q ingest "$session" --db "$db"
  "$egocap" -q track-rig --db "$db"
  "$egocap" -q annotate --db "$db" --mapping captury --units mm --axes zxy --mocap-offset "$offset"
fi
/usr/bin/python3 "$here/bench/viewer_load.py" "$egocap" "$db" "${2:-9}"
