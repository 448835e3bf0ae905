#!/usr/bin/env bash
# Sets up, builds and runs the whole test suite (unit, parity on PoCL, integration on real data).
# The parity tests must run on an OpenCL device here: GRIDLOC_REQUIRE_OPENCL=1 turns a missing
# device into a failure instead of a skip.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export GRIDLOC_REQUIRE_OPENCL=1
export POCL_CACHE_DIR="$PWD/build/pocl-cache"
# The CPU twins' FFTW plans are measured once per shape and kept here for the whole run.
export GRIDLOC_FFTW_WISDOM="$PWD/build/fftw-wisdom"
# OpenMP threads wait passively: ctest runs tests side by side, and libgomp's spinning waits made
# two CPU-backend tracking tests on two cores take 391 s each instead of 163 s.
export OMP_WAIT_POLICY=PASSIVE
./build/gridloc devices
cd build
ctest --output-on-failure -j"$(nproc)" --timeout 900
