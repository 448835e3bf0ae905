#!/usr/bin/env bash
# The main job: sets up and builds, then
#  1. localization on the built-in default scenario: simulates the small urban scenario, builds
#     the map of its mapping run, localizes the localization run (recorded "later": parked cars
#     changed, other traffic) from its consumer GPS alone with the ML localizer (Guo: branch-and-
#     bound initialization, then tracking), prints the accuracy against the ground truth and
#     plots it (out/sim_errors.png along the route, out/sim_trajectory.png over the map);
#  2. weights and rasterizes the real KITTI scans of sequence 00 into one 0.1 m grid (out/grid.png),
#  3. builds the tiled map of the Freiburg campus CARMEN log from its corrected poses and renders
#     it (out/freiburg_map/, out/freiburg.png).
# Without ../shared/data, step 2 uses a generated street instead and step 3 is skipped.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export POCL_CACHE_DIR="$PWD/build/pocl-cache"
# OpenMP threads sleep instead of spinning between parallel regions: the localizer's worker
# threads (submaps ahead, the frame pipeline) share the two cores with them (large run: 143
# instead of 119 frames/s).
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-PASSIVE}"
mkdir -p out
G=./build/gridloc
$G devices
$G simulate --scenario small --seed 1 --out out/sim
$G map build --dataset out/sim/mapping --out out/sim_map
$G localize --dataset out/sim/localization --map out/sim_map --method ml --out out/sim_estimate.txt \
  --report out/sim_localize.json
$G eval --estimate out/sim_estimate.txt --truth out/sim/localization --report out/sim_eval.json \
  --plot out/sim_errors.png --map out/sim_map --map-plot out/sim_trajectory.png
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
