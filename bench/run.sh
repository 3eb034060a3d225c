#!/usr/bin/env bash
# Prints every benchmark figure the issues ask for. Not part of the tests.
# Usage: bash bench/run.sh [build-dir]      (builds the benchmarks first)
# The machines are shared and noisy: each Google Benchmark runs 5 repetitions
# and the medians are what we quote.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${1:-"$here/build"}
"$here/scripts/setup.sh" "$build" -DEGOCAP_BUILD_BENCH=ON >/dev/null
reps=${EGOCAP_BENCH_REPETITIONS:-5}
for b in "$build"/bench/bench_*; do
  [ -x "$b" ] || continue
  [ "$(basename "$b")" = bench_augment ] && continue   # needs prepared inputs: augment.sh runs it
  echo "== $(basename "$b") =="
  "$b" --benchmark_repetitions="$reps" --benchmark_report_aggregates_only=true 2>&1 \
    | grep -E '^(BM_|Benchmark|-)|_median' | grep -vE '_(mean|stddev|cv)\b' || true
done
if [ -f "$here/bench/augment.sh" ]; then
  echo "== augment vs python3-opencv baseline =="
  BUILD="$build" bash "$here/bench/augment.sh"
fi
