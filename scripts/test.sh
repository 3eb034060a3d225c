#!/usr/bin/env bash
# The whole test suite, from a fresh machine: installs what is missing, builds
# with warnings as errors, runs every test; then the same suite again under
# AddressSanitizer + UndefinedBehaviorSanitizer (skip with EGOCAP_NO_SANITIZER=1);
# a finding there fails the run.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
jobs=$(nproc)
# ccache: paths relative to the checkout, so any clone of it reuses the cache.
export CCACHE_NOHASHDIR=true CCACHE_BASEDIR="$here"
start=$(date +%s)

"$here/scripts/setup.sh" "$here/build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DEGOCAP_WERROR=ON
echo "== tests (RelWithDebInfo, -Werror) =="
ctest --test-dir "$here/build" --output-on-failure -j "$jobs" --timeout 900

if [ "${EGOCAP_NO_SANITIZER:-0}" != "1" ]; then
  echo "== tests under ASan + UBSan =="
  cmake -S "$here" -B "$here/build-asan" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DEGOCAP_WERROR=ON -DEGOCAP_SANITIZE=ON -DEGOCAP_BUILD_BENCH=OFF
  cmake --build "$here/build-asan" -j "$jobs"
  # detect_leaks=0: LeakSanitizer needs ptrace, which some sandboxes forbid.
  # A sanitizer finding fails the script (seen clean on every module in
  # session 2); its log is build-asan/sanitizer-tests.log and the failing
  # tests are echoed as "sanitizer finding: ...".
  set +e
  # The capture tests' synth sessions (hundreds of 1280x1024 frames) are taken
  # from the -Werror run above (same sources, deterministic renderer) instead
  # of being rendered again ~3x slower under the sanitizers; the renderer and
  # `egocap synth` stay covered by the tracker and synth tests here.
  EGOCAP_CAPTURE_SYNTH_DIR="$here/build/test-tmp/capture_synth" \
  ASAN_OPTIONS=detect_leaks=0:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    ctest --test-dir "$here/build-asan" --output-on-failure -j "$jobs" --timeout 1800 \
    > "$here/build-asan/sanitizer-tests.log" 2>&1
  sanitizer_rc=$?
  set -e
  grep -E '\((Failed|Timeout|SEGFAULT|Subprocess aborted|Child aborted)\)' \
    "$here/build-asan/sanitizer-tests.log" | sed 's/^/sanitizer finding: /' || true
  if [ "$sanitizer_rc" -ne 0 ]; then
    echo "sanitizer: FAILURES under ASan/UBSan (see build-asan/sanitizer-tests.log)"
    grep -E 'runtime error|ERROR: AddressSanitizer|Failure$|exception with description' \
      "$here/build-asan/sanitizer-tests.log" | head -20 || true
    exit 1
  fi
  echo "sanitizer: clean"
fi
echo "== all tests done in $(( $(date +%s) - start )) s =="
