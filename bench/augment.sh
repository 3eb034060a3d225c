#!/bin/bash
# Augmentation throughput at 640x512 on 2 cores: bench_augment (C++) and the
# python3-opencv baseline (bench/augment_baseline.py) on the same inputs, in one
# run; prints both and the ratio.
#   BUILD=build-dir bench/augment.sh [per_frame]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
BUILD="${BUILD:-$here/../build}"
K="${1:-4}"
bin="$BUILD/bench/bench_augment"
[ -x "$bin" ] || { echo "build bench_augment first: cmake --build $BUILD --target bench_augment" >&2; exit 2; }
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cores="0,1"   # 2 cores for both sides
"$bin" --prepare "$work/in"
echo "inputs: $(ls "$work/in/frames" | wc -l) frames 1280x1024 PNG, $(ls "$work/in/backgrounds" | wc -l) backgrounds; $K samples per frame"
taskset -c "$cores" "$bin" --inputs "$work/in" --per-frame "$K" --benchmark_format=json \
  --benchmark_out="$work/cpp.json" --benchmark_out_format=json >/dev/null 2>"$work/cpp.err" || { cat "$work/cpp.err"; exit 1; }
taskset -c "$cores" /usr/bin/python3 "$here/augment_baseline.py" --inputs "$work/in" --out "$work/py_out" \
  --per-frame "$K" --passes 2 > "$work/py.json"
/usr/bin/python3 - "$work/cpp.json" "$work/py.json" <<'PY'
import json, sys
cpp = json.load(open(sys.argv[1]))['benchmarks']
py = json.loads(open(sys.argv[2]).read().strip().splitlines()[-1])
by = {b['name']: b for b in cpp}
print(f"{'variant':44s} {'samples/s':>10s}")
for b in cpp:
    extra = ''
    if 'decode_share' in b:
        extra = f"  (decode {100*b['decode_share']:.0f} %, encode+write {100*b['encode_share']:.0f} % of worker time)"
    rate = b.get('samples_per_s')
    if rate:
        print(f"C++ {b['name']:40s} {rate:10.1f}{extra}")
    else:
        print(f"C++ {b['name']:40s} {b['real_time']:8.2f} {b['time_unit']} per call")
print(f"{'python3-opencv baseline (1 process)':44s} {py['samples_per_s']:10.1f}  (decode {100*py['decode_share']:.0f} %, encode+write {100*py['encode_share']:.0f} % of wall time)")
two = by.get('BM_AugmentFiles/2/min_time:2.000/real_time') or next(b for b in cpp if b['name'].startswith('BM_AugmentFiles/2'))
print(f"ratio C++ (2 threads, files) / python: {two['samples_per_s'] / py['samples_per_s']:.1f}x")
PY
