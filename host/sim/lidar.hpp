// Multi-beam LiDAR model of the simulator: one sweep ray-cast in the world with range noise,
// dropouts, maximum range and reflectivity-based intensity; points in the sensor frame.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "gridloc/beam_table.hpp"
#include "host/sim/world.hpp"

namespace gridloc::sim {

struct LidarSpec {
  std::string key;            // "vlp16" | "hdl64e" | "planar" (BeamTable::ByName)
  BeamTable table;            // elevations in degrees, ring order of the table
  int azimuth_steps = 1800;   // firings per revolution
  double min_range = 0.5;     // m
  double max_range = 100.0;   // m
  double range_noise = 0.01;  // m, 1-sigma
  double dropout = 0.005;     // base probability of no return
};

// The spec for `table` with the option overrides (0 = the model's value). Throws
// Error(kInvalidArgument) for a table that is not one of BeamTable's named ones.
LidarSpec MakeLidarSpec(const BeamTable& table, int azimuth_steps, double max_range,
                        double range_noise, double dropout);

// One sweep's points: float32 x y z intensity records in the sensor frame (x forward, y left,
// z up), ordered ring by ring in the table's order, each ring starting forward and turning
// counter-clockwise; ring[i] is the table index of point i.
struct Sweep {
  std::vector<float> xyzi;
  std::vector<uint8_t> ring;
  size_t size() const { return ring.size(); }
};

class SweepSimulator {
 public:
  explicit SweepSimulator(const LidarSpec& spec);
  const LidarSpec& spec() const { return spec_; }

  // Casts every ray of one revolution from the level sensor at world (x, y, z) heading `yaw`
  // (rad) as an instantaneous sweep (no motion distortion). `key` seeds this sweep's noise,
  // dropouts and firing phase; `threads` > 0 fixes the OpenMP team size. The result does not
  // depend on the number of threads.
  void Run(const World& world, const DynamicSet* dynamic, double x, double y, double z, double yaw,
           uint64_t key, int threads, Sweep* out);

 private:
  LidarSpec spec_;
  BeamGeometry geom_;
  std::vector<float> slots_;  // beams x steps x 4, ring-major
  std::vector<uint8_t> valid_;
};

}  // namespace gridloc::sim
