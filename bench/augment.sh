#!/bin/bash
# Augmentation throughput at 640x512 on 2 cores: bench_augment (C++, 2 worker
# threads) and the python3-opencv baseline (bench/augment_baseline.py, one
# process, OpenCV's own threads) on the same inputs, interleaved
# (C++, python, C++, python, ...) REPS times per output format so that both
# see the same machine load; prints the medians and the ratio of medians.
# Each side first runs one untimed warm-up pass over the frames (steady state,
# as in a long batch job), then one timed pass.
#   BUILD=build-dir bench/augment.sh [per_frame] [reps] [formats]
#   e.g. BUILD=build-augment bench/augment.sh 4 3 "png jpg"
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
BUILD="${BUILD:-$here/../build}"
K="${1:-4}"
REPS="${2:-3}"
FORMATS="${3:-png jpg}"
bin="$BUILD/bench/bench_augment"
[ -x "$bin" ] || { echo "build bench_augment first: cmake --build $BUILD --target bench_augment" >&2; exit 2; }
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cores="0,1"   # 2 cores for both sides
# The C++ side sets glibc malloc's mmap / trim thresholds to 64 / 256 MiB
# (augment::tune_allocator_for_batch); the python process gets the same
# settings, so that both allocate alike.
py_malloc="glibc.malloc.mmap_threshold=67108864:glibc.malloc.trim_threshold=268435456"
"$bin" --prepare "$work/in"
# Note: with the kernel's autogroup scheduling a busy machine gives each session
# a share of the CPUs whatever its thread count, so under load samples/s
# measures CPU efficiency only; CPU ms per sample is printed for that reason.
echo "inputs: $(ls "$work/in/frames" | wc -l) frames 1280x1024 PNG, $(ls "$work/in/backgrounds" | wc -l) backgrounds; $K samples per frame; $REPS interleaved runs per format; load: $(cut -d' ' -f1-3 /proc/loadavg)"
for fmt in $FORMATS; do
  for r in $(seq 1 "$REPS"); do
    taskset -c "$cores" "$bin" --inputs "$work/in" --per-frame "$K" --format "$fmt" \
      --benchmark_filter='BM_AugmentFiles/2/' --benchmark_format=json \
      --benchmark_out="$work/cpp_${fmt}_$r.json" --benchmark_out_format=json >/dev/null 2>"$work/cpp.err" \
      || { cat "$work/cpp.err"; exit 1; }
    GLIBC_TUNABLES="$py_malloc" taskset -c "$cores" /usr/bin/python3 "$here/augment_baseline.py" --inputs "$work/in" --out "$work/py_out" \
      --per-frame "$K" --passes 1 --warmup 1 --format "$fmt" > "$work/py_${fmt}_$r.json"
    rm -rf "$work/py_out"
  done
done
# stage costs, one thread, once (in memory: no decode / encode); codecs:
# BM_DecodeFrame / BM_EncodeSamplePng arg 0 = OpenCV's libpng (the baseline's), 1 = core/png_codec.h
taskset -c "$cores" "$bin" --inputs "$work/in" --per-frame "$K" \
  --benchmark_filter='BM_AugmentInMemory|BM_PrepareFrame|BM_RenderSample|BM_DecodeFrame|BM_EncodeSamplePng' --benchmark_format=json \
  --benchmark_out="$work/stages.json" --benchmark_out_format=json >/dev/null 2>"$work/cpp.err" || { cat "$work/cpp.err"; exit 1; }
/usr/bin/python3 - "$work" "$REPS" "$FORMATS" <<'PY'
import json, statistics, sys
work, reps, formats = sys.argv[1], int(sys.argv[2]), sys.argv[3].split()
med = statistics.median
for fmt in formats:
    cpp = [json.load(open(f"{work}/cpp_{fmt}_{r}.json"))['benchmarks'][0] for r in range(1, reps + 1)]
    py = [json.loads(open(f"{work}/py_{fmt}_{r}.json").read().strip().splitlines()[-1]) for r in range(1, reps + 1)]
    c_rate = [b['samples_per_s'] for b in cpp]
    p_rate = [p['samples_per_s'] for p in py]
    print(f"[{fmt}] C++ 2 threads : samples/s {' '.join(f'{v:.1f}' for v in c_rate)}  median {med(c_rate):.1f}"
          f"  (decode {100*med(b['decode_share'] for b in cpp):.0f} %, encode+write {100*med(b['encode_share'] for b in cpp):.0f} % of worker CPU time)")
    print(f"[{fmt}]   C++ worker CPU ms per sample: decode {med(b['decode_ms'] for b in cpp):.2f}, prepare {med(b['prepare_ms'] for b in cpp):.2f},"
          f" render {med(b['render_ms'] for b in cpp):.2f}, encode+write {med(b['encode_ms'] for b in cpp):.2f}")
    print(f"[{fmt}] python3-opencv: samples/s {' '.join(f'{v:.1f}' for v in p_rate)}  median {med(p_rate):.1f}"
          f"  (decode {100*med(p['decode_share'] for p in py):.0f} %, encode+write {100*med(p['encode_share'] for p in py):.0f} % of wall time;"
          f" CPU ms per sample: decode {med(p['decode_cpu_ms'] for p in py):.2f}, encode+write {med(p['encode_cpu_ms'] for p in py):.2f})")
    print(f"[{fmt}] ratio of medians C++ / python: {med(c_rate) / med(p_rate):.1f}x"
          f"  (per run: {' '.join(f'{c / p:.1f}' for c, p in zip(c_rate, p_rate))})")
    c_cpu = [b['cpu_ms_per_sample'] for b in cpp]
    p_cpu = [p['cpu_ms_per_sample'] for p in py]
    print(f"[{fmt}] process CPU ms per sample: C++ median {med(c_cpu):.1f}, python median {med(p_cpu):.1f}:"
          f" {med(p_cpu) / med(c_cpu):.1f}x less CPU per sample")
for b in json.load(open(f"{work}/stages.json"))['benchmarks']:
    rate = b.get('samples_per_s')
    if rate:
        print(f"C++ {b['name']:44s} {rate:8.1f} samples/s")
    else:
        extra = f"  {b['bytes'] / 1e3:.0f} kB" if 'bytes' in b else ''
        print(f"C++ {b['name']:44s} {b['cpu_time']:8.2f} {b['time_unit']} CPU per call{extra}")
PY
