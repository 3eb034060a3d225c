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
  clang-14 libclang-rt-14-dev
)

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
if ((${#targets[@]})); then
  cmake --build "$build_dir" -j "$jobs" --target "${targets[@]}"
else
  cmake --build "$build_dir" -j "$jobs"
fi
