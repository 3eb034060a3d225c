#!/usr/bin/env bash
# One set-up step: install every Debian package the workbench needs (idempotent;
# runs `apt-get update` only when something is missing), then configure and
# build. Usage: scripts/setup.sh [build-dir] [extra cmake args...] [-- targets...]
# (no targets: everything; the demo builds only `egocap`).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${1:-"$here/build"}
shift || true
cmake_args=() targets=()
while (($#)); do
  if [ "$1" = "--" ]; then
    shift
    targets=("$@")
    break
  fi
  cmake_args+=("$1")
  shift
done

packages=(
  g++ cmake ninja-build pkg-config ccache git
  libeigen3-dev libopencv-dev libopencv-contrib-dev libapriltag-dev libceres-dev
  libopenimageio-dev openimageio-tools nlohmann-json3-dev libvalijson-dev libsqlite3-dev sqlite3
  libgtest-dev libgmock-dev libbenchmark-dev libcli11-dev libspdlog-dev libfmt-dev
  libcpp-httplib-dev libpng-dev libdeflate-dev libhdf5-dev libarchive-dev
  python3 python3-jsonschema python3-opencv python3-numpy python3-h5py python3-yaml
  opencv-doc
  chromium nodejs
  clang-14 libclang-rt-14-dev
  slurm-wlm munge
)
# The cluster tier (tests/*/*_cluster_test.cpp) starts a one-node Slurm
# cluster from slurm-wlm and munge (scripts/slurm_one_node.sh: its own
# slurm.conf, munge key and state folder; nothing under /etc is used).
# The browser tier (tests/viewer/*_browser_test.cpp) drives Debian's chromium
# through puppeteer-core, which npm installs below. Debian's nodejs 18 comes
# without npm (a package of its own); a node from elsewhere (NodeSource) ships
# its own npm and conflicts with Debian's: ask for the package only when there
# is no npm at all.
command -v npm > /dev/null 2>&1 || packages+=(npm)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "setup: installing ${#missing[@]} Debian packages: ${missing[*]}"
  if [ "$(id -u)" -ne 0 ]; then
    echo "setup: packages are missing and this is not root; run as root (or with sudo)" >&2
    exit 2
  fi
  export DEBIAN_FRONTEND=noninteractive
  apt-get update
  apt-get install -y --no-install-recommends "${missing[@]}"
fi

jobs=$(nproc)
cmake -S "$here" -B "$build_dir" -G Ninja ${cmake_args[@]+"${cmake_args[@]}"}

# puppeteer-core for the browser tier, pinned with its whole tree by
# tests/viewer/node/package-lock.json (22.x: node >= 18, Debian 12's), into
# <build>/node (never committed; PUPPETEER_SKIP_DOWNLOAD: it uses
# /usr/bin/chromium, no browser is downloaded). Only for builds that include
# the browser test (everything, or the target test_viewer_browser); kept while
# the lock file is the same.
want_browser=false
if ((${#targets[@]} == 0)); then
  want_browser=true
else
  for t in "${targets[@]}"; do [ "$t" = test_viewer_browser ] && want_browser=true; done
fi
if $want_browser; then
  node_dir=$build_dir/node
  lock=$here/tests/viewer/node/package-lock.json
  if ! cmp -s "$lock" "$node_dir/package-lock.json" || [ ! -f "$node_dir/node_modules/puppeteer-core/package.json" ]; then
    echo "setup: installing puppeteer-core (npm ci) into $node_dir"
    rm -rf "$node_dir"
    mkdir -p "$node_dir"
    cp "$here/tests/viewer/node/package.json" "$lock" "$node_dir/"
    (cd "$node_dir" && PUPPETEER_SKIP_DOWNLOAD=1 npm ci --no-audit --no-fund --loglevel=error)
  fi
fi
if ((${#targets[@]})); then
  cmake --build "$build_dir" -j "$jobs" --target "${targets[@]}"
else
  cmake --build "$build_dir" -j "$jobs"
fi
