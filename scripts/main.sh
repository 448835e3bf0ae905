#!/usr/bin/env bash
# The main job: sets up and builds, then
#  1. weights and rasterizes the real KITTI scans of sequence 00 into one 0.1 m grid (out/grid.png),
#  2. builds the tiled map of the Freiburg campus CARMEN log from its corrected poses and renders
#     it (out/freiburg_map/, out/freiburg.png),
#  3. simulates the small urban scenario, builds the map of its mapping run and renders it with
#     the ground truth of the localization run (out/sim/, out/sim_map/, out/sim_map.png).
# Without ../shared/data, steps 1-2 use a generated street instead.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export POCL_CACHE_DIR="$PWD/build/pocl-cache"
mkdir -p out
G=./build/gridloc
$G devices
if [ -d ../shared/data/kitti/00/velodyne ]; then
  $G rasterize --dataset ../shared/data/kitti/00 --out out/grid.png
else
  echo "(no ../shared/data/kitti: using a generated street)"
  $G rasterize --scene street --out out/grid.png
fi
if [ -f ../shared/data/carmen/freiburg-campus-corrected.log.gz ]; then
  $G map build --dataset ../shared/data/carmen/freiburg-campus-corrected.log.gz --out out/freiburg_map
  $G map render --map out/freiburg_map --out out/freiburg.png
fi
if $G simulate --help >/dev/null 2>&1; then
  $G simulate --scenario small --seed 1 --out out/sim
  $G map build --dataset out/sim/mapping --out out/sim_map
  $G map render --map out/sim_map --out out/sim_map.png --truth out/sim/localization
fi
