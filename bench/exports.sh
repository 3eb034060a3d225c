#!/bin/bash
# Export figures of issue 26 on this machine: bench_exports (100 000 images'
# labels as COCO with 3D, YOLO-pose, HDF5; shards against a plain sequential
# write of the same bytes, both timed to sync()), then the independent checks
# (scripts/check_exports.py, /usr/bin/python3) over the 100 000-record outputs
# the benchmark leaves in $TMPDIR/egocap_bench_exports (round trip of every
# keypoint through the published OCamCalib formulas, HDF5 against the store,
# YOLO-pose format and boxes).
#   BUILD=build-dir bench/exports.sh [reps]
# The benchmark store (50 000 frames x 2 cameras, and 1000 images of 1 MB for
# the shards: ~1.1 GB) is kept between runs; delete that folder to remove it.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
BUILD="${BUILD:-$here/../build}"
REPS="${1:-3}"
bin="$BUILD/bench/bench_exports"
[ -x "$bin" ] || { echo "build bench_exports first: cmake --build $BUILD --target bench_exports" >&2; exit 2; }
out="${TMPDIR:-/tmp}/egocap_bench_exports"
echo "load: $(cut -d' ' -f1-3 /proc/loadavg); $REPS repetitions (medians)"
"$bin" --benchmark_repetitions="$REPS" --benchmark_report_aggregates_only=true --benchmark_counters_tabular=true 2>&1 |
  grep -E '^(BM_|Benchmark|-)' | grep -vE '_(mean|stddev|cv)\b'
# Two more references for the shards' figure, the same bytes to the same disk, timed to sync:
# GNU tar of the benchmark's 1000 source images, and dd of 1000 MiB of zeros.
src="$out/store_500_1048576"
if [ -d "$src/img" ]; then
  cat "$src"/img/*/*/* > /dev/null  # in the page cache, as for the benchmark
  sync
  /usr/bin/time -f "reference: GNU tar of the 1000 source images: %e s" sh -c "tar cf '$out/gnu.tar' -C '$src' img && sync"
  rm -f "$out/gnu.tar"
  sync
  /usr/bin/time -f "reference: dd of 1000 MiB: %e s" sh -c "dd if=/dev/zero of='$out/dd.bin' bs=1M count=1000 status=none && sync"
  rm -f "$out/dd.bin"
fi
echo "check_exports.py coco ($out/coco):"
/usr/bin/python3 "$here/../scripts/check_exports.py" coco "$out/coco"
echo "check_exports.py yolo ($out/yolo; the benchmark's images are paths only):"
/usr/bin/python3 "$here/../scripts/check_exports.py" yolo "$out/yolo" --links-may-dangle
echo "check_exports.py hdf5 ($out/h5):"
/usr/bin/python3 "$here/../scripts/check_exports.py" hdf5 "$out/h5" --db "$out/store_50000_0/labels.db"
