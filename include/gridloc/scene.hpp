// A small analytic world for generated scans: a ground plane, axis-aligned boxes (sidewalks with
// curbs, facades, parked cars) and vertical cylinders (tree trunks, poles), ray-cast by a
// multi-beam LiDAR model. Used by tests, benchmarks and the demo; deterministic for a seed.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "gridloc/beam_table.hpp"
#include "gridloc/types.hpp"

namespace gridloc {

struct SceneBox {
  Eigen::Vector3d min, max;  // metres, world frame, axis-aligned
};
struct SceneCylinder {
  double cx, cy, radius, z0, z1;  // vertical axis at (cx, cy)
};

struct Scene {
  double ground_z = 0.0;  // the road surface
  std::vector<SceneBox> boxes;
  std::vector<SceneCylinder> cylinders;

  // Distance along the unit direction `dir` from `origin` to the first surface, or +inf.
  double Raycast(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double max_range) const;

  // A straight street along x over [x0, x1]: road of half-width `road_half_width` centred on
  // y = 0, sidewalks raised by `curb_height` on both sides, building facades set back from the
  // curb by a seeded varying distance, trees, poles and parked cars along the curbs.
  static Scene Street(uint32_t seed, double x0 = -60.0, double x1 = 60.0,
                      double road_half_width = 5.0, double curb_height = 0.15);
};

struct LidarModel {
  BeamTable beams = BeamTable::Vlp16();
  int azimuth_steps = 1875;   // firings per revolution (VLP-16 at 10 Hz: ~0.19 deg)
  double range_noise = 0.01;  // metres, standard deviation
  double dropout = 0.0;       // probability of no return
  double min_range = 0.5;
  double max_range = 100.0;
};

// One sweep, points in the sensor frame, in firing order (azimuth outer, beam inner) with the
// ring field set. Rays without a return produce no point.
Scan SimulateScan(const Scene& scene, const LidarModel& lidar,
                  const Eigen::Isometry3d& T_world_sensor, uint32_t seed);

}  // namespace gridloc
