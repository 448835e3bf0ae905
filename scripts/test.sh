#!/usr/bin/env bash
# Sets up, builds and runs the whole test suite (unit, parity on PoCL, integration on real data).
# The parity tests must run on an OpenCL device here: GRIDLOC_REQUIRE_OPENCL=1 turns a missing
# device into a failure instead of a skip.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export GRIDLOC_REQUIRE_OPENCL=1
export POCL_CACHE_DIR="$PWD/build/pocl-cache"
./build/gridloc devices
cd build
ctest --output-on-failure -j"$(nproc)" --timeout 900
