#!/usr/bin/env bash
# The main job: sets up, builds, then weights and rasterizes the real KITTI scans of sequence 00
# (or, without ../shared/data, a generated street) into one 0.1 m grid, prints the figures and
# writes out/grid.png.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export POCL_CACHE_DIR="$PWD/build/pocl-cache"
mkdir -p out
./build/gridloc devices
if [ -d ../shared/data/kitti/00/velodyne ]; then
  ./build/gridloc rasterize --dataset ../shared/data/kitti/00 --out out/grid.png
else
  echo "(no ../shared/data/kitti: using a generated street)"
  ./build/gridloc rasterize --scene street --out out/grid.png
fi
