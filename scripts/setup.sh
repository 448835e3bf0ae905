#!/usr/bin/env bash
# Installs what gridloc needs from Debian 12 packages (as root) and configures + builds it in
# build/. Used by scripts/main.sh, scripts/test.sh and .ci/run.
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(cmake g++ make pkg-config pocl-opencl-icd ocl-icd-opencl-dev opencl-headers
          opencl-clhpp-headers clinfo libeigen3-dev libopencv-dev libgtest-dev libbenchmark-dev
          zlib1g-dev libbz2-dev libfftw3-dev libvkfft-dev libmrpt-dev)
if ! dpkg -s "${PACKAGES[@]}" >/dev/null 2>&1; then
  echo "== installing ${PACKAGES[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -q
  apt-get install -y -q --no-install-recommends "${PACKAGES[@]}"
fi

echo "== building gridloc in build/"
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DGRIDLOC_BUILD_TESTS=ON -DGRIDLOC_BUILD_BENCH=ON
cmake --build build -j"$(nproc)"
