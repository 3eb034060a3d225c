#!/usr/bin/env bash
# Coverage-guided fuzzing of every reader of outside data (fuzz/, libFuzzer
# with ASan + UBSan; tests/fuzz_parsers.h lists the entries). Builds
# build-fuzz with Debian's clang (EGOCAP_FUZZ=ON), then runs each target in
# turn for a time or a number of runs and prints, per target: executions,
# executions per second, crashes (libFuzzer stops at the first: a crash,
# a sanitizer report, a timeout or an out-of-memory, written to
# build-fuzz/fuzz-artifacts/<target>/), and coverage (edges, features).
#
#   bench/fuzz.sh [SECONDS | -runs=N] [TARGET...]     default: 30 s each, every target
#   bench/fuzz.sh 3600 bvh session                     an hour each of two targets
#
# Each target's corpus grows in build-fuzz/fuzz-corpus/<target>/ (seeded from
# fuzz/corpus/<target>/, which is never written), its log in
# build-fuzz/fuzz-logs/<target>.log. Reproduce a crash: build-fuzz/fuzz/fuzz_<target> <artifact>;
# then fix the parser and add the input to the fuzz-smoke test of its module.
# Environment: EGOCAP_FUZZ_TIMEOUT (seconds one input may take, default 60: a
# run at nice 19 on a busy machine can wait seconds for a core), EGOCAP_FUZZ_BUILD (default <checkout>/build-fuzz), EGOCAP_FUZZ_JOBS
# (build jobs, default 2), EGOCAP_FUZZ_ARGS (more libFuzzer flags). Exits 1 when a
# target crashed.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${EGOCAP_FUZZ_BUILD:-$here/build-fuzz}
limit=(-max_total_time=30)
if (($#)); then
  case $1 in
    -runs=*) limit=("$1"); shift ;;
    [0-9]*) limit=(-max_total_time="$1"); shift ;;
  esac
fi
all=$(sed -n 's/^set(EGOCAP_FUZZ_TARGETS \(.*\))$/\1/p' "$here/fuzz/CMakeLists.txt")
targets=("$@")
((${#targets[@]})) || read -r -a targets <<< "$(echo $all)"

for tool in clang++-14 clang-14; do
  command -v "$tool" > /dev/null || { echo "fuzz.sh: $tool missing (scripts/setup.sh installs clang-14, libclang-rt-14-dev)" >&2; exit 2; }
done
export CCACHE_NOHASHDIR=true CCACHE_BASEDIR="$here"
if [ ! -f "$build/build.ninja" ]; then
  CXX=clang++-14 CC=clang-14 cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DEGOCAP_FUZZ=ON \
    -DEGOCAP_BUILD_BENCH=OFF -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" > /dev/null
fi
cmake --build "$build" -j "${EGOCAP_FUZZ_JOBS:-2}" --target $(printf 'fuzz_%s ' "${targets[@]}") > "$build/fuzz-build.log" 2>&1 ||
  { tail -30 "$build/fuzz-build.log"; exit 2; }

# LeakSanitizer needs ptrace, which some sandboxes forbid (scripts/test.sh does the same).
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=0:malloc_context_size=10}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
crashed=0
printf '%-18s %12s %9s %8s %8s %8s  %s\n' target executions exec/s crashes edges features seconds
for t in "${targets[@]}"; do
  corpus=$build/fuzz-corpus/$t artifacts=$build/fuzz-artifacts/$t/ log=$build/fuzz-logs/$t.log
  mkdir -p "$corpus" "$artifacts" "$(dirname "$log")"
  start=$(date +%s)
  rc=0
  "$build/fuzz/fuzz_$t" "${limit[@]}" -timeout="${EGOCAP_FUZZ_TIMEOUT:-60}" -rss_limit_mb=2048 -print_final_stats=1 \
    -artifact_prefix="$artifacts" ${EGOCAP_FUZZ_ARGS:-} "$corpus" "$here/fuzz/corpus/$t" > "$log" 2>&1 || rc=$?
  secs=$(($(date +%s) - start))
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
  cov=$(grep -o 'cov: [0-9]* ft: [0-9]*' "$log" | tail -1)
  edges=$(echo "$cov" | awk '{print $2}') features=$(echo "$cov" | awk '{print $4}')
  crashes=$(find "$artifacts" -newermt "@$start" -type f \( -name 'crash-*' -o -name 'leak-*' -o -name 'timeout-*' \
    -o -name 'oom-*' -o -name 'slow-unit-*' \) | grep -vc slow-unit || true)
  if ((rc != 0)) && ((crashes == 0)); then crashes="rc=$rc"; fi
  printf '%-18s %12s %9s %8s %8s %8s  %s\n' "$t" "${execs:-?}" "${rate:-?}" "$crashes" "${edges:-?}" "${features:-?}" "$secs"
  if [ "$crashes" != 0 ]; then
    crashed=1
    grep -m3 -E 'ERROR: |runtime error|terminate called|what\(\)' "$log" | sed 's/^/    /' || true
    find "$artifacts" -newermt "@$start" -type f ! -name 'slow-unit-*' | sed 's/^/    artifact: /'
  fi
done
exit $crashed
