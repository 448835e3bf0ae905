// Options of point weighting: Guo §III-A ring compression (eqs. 1-4) and Rohde §III-A
// vertical-surface selection. Lengths in metres, angles in degrees.
#pragma once

#include <vector>

#include "gridloc/beam_table.hpp"
#include "gridloc/types.hpp"

namespace gridloc {

struct WeightingOptions {
  bool ring_compression = true;   // Guo: curbs, trunks, facades from compressed ring spacing
  bool vertical_surfaces = true;  // Rohde: points whose normal is near horizontal
  // 2D scanners: every return counts as vertical structure with vertical_weight (a horizontal
  // 2D scan already is Rohde's projection of vertical surfaces).
  bool all_points_vertical = false;
  BeamTable beams = BeamTable::Vlp16();
  // Which beam a point belongs to. kAuto: the scan's ring field when present; else the azimuth
  // wrap of the point order when it yields exactly beams.size() rings (KITTI stores points ring
  // by ring, each ring starting forward and turning counter-clockwise); else the nearest
  // elevation in the beam table.
  RingSource ring_source = RingSource::kAuto;
  float mount_height = 1.73f;  // h, sensor above the ground plane (KITTI: 1.73 m)
  float alpha = -1.0f;         // feature when alpha <= dr/dr_plane < beta (Guo eq. 3)
  float beta = 0.7f;
  // Ground slope or vehicle pitch (rise over run) to tolerate: beam i's bound becomes
  // beta - slope_tolerance * (cot th_i + cot th_{i+1}), since a slope compresses the far rings
  // of shallow beams most (Guo notes the method suits flat or gently sloping roads only).
  float slope_tolerance = 0.01f;
  // Ring features lower than this above the ground plane are dropped: without it range noise on a
  // flat road yields weights of a few millimetres that still mark cells occupied.
  float min_feature_height = 0.08f;
  // Beams (ring numbers) whose ring and the next ring above it are compared; empty = every
  // downward beam whose upper neighbour also points down (VLP-16: the lower eight, as Guo).
  std::vector<int> ring_beams;
  float max_normal_angle_deg = 20.0f;  // vertical when the normal is this close to horizontal
  float neighbor_abs = 0.3f;           // normal neighbours within abs + rel * range of the point
  float neighbor_rel = 0.05f;
  float vertical_weight = 1.0f;  // weight of a vertical-surface point
  float min_range = 1.0f;        // closer returns (the vehicle itself) are ignored
  float max_range = 120.0f;
  int azimuth_bins = 2048;  // range-image columns over 360 degrees
  // Non-finite coordinates: an Error by default; when true they are skipped and counted.
  bool skip_invalid_points = false;
};

}  // namespace gridloc
