#!/usr/bin/env bash
# Times CI as issue 16 states it: a fresh clone of <branch> runs .ci/run with
# an empty ccache and an empty fixture cache (cold), then a second fresh clone
# runs it with both caches filled (warm). Usage:
#   scripts/ci_timing.sh <branch> [workdir]     (default workdir: /tmp/ci-timing)
# Logs: <workdir>/{cold,warm}.log, each ending with "CI wall <s> s" and "rc=<n>".
# Run it on an idle machine: the two runs take ~40 minutes on 2 cores and
# anything else running makes their figures worthless.
set -u
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
branch=${1:?usage: ci_timing.sh <branch> [workdir]}
work=${2:-/tmp/ci-timing}
rm -rf "$work"
mkdir -p "$work/ccache" "$work/fixtures"
for kind in cold warm; do
  start=$(date +%s.%N)
  git clone -q -b "$branch" "$here" "$work/$kind"
  (cd "$work/$kind" && CCACHE_DIR="$work/ccache" EGOCAP_FIXTURE_CACHE="$work/fixtures" bash .ci/run) \
    > "$work/$kind.log" 2>&1
  rc=$?
  echo "CI wall $(echo "$(date +%s.%N) - $start" | bc) s" >> "$work/$kind.log"
  echo "rc=$rc" >> "$work/$kind.log"
  tail -2 "$work/$kind.log"
  [ "$rc" -ne 0 ] && exit "$rc"
done
exit 0
