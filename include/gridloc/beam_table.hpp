// Beam elevation tables of multi-beam LiDARs (VLP-16, HDL-64E), indexed by the sensor's ring
// number.
#pragma once

#include <string>
#include <vector>

namespace gridloc {

struct BeamTable {
  std::string name;
  // Elevation of each beam in degrees (positive up), indexed by the sensor's ring number.
  std::vector<float> elevation_deg;

  int size() const { return static_cast<int>(elevation_deg.size()); }
  // Velodyne VLP-16: 16 beams, -15..+15 deg every 2 deg, ring r at -15 + 2r.
  static BeamTable Vlp16();
  // Velodyne HDL-64E (nominal S2 layout, as in KITTI): upper block 32 beams +2.0..-8.33 deg,
  // lower block 32 beams -8.83..-24.33 deg; ring 0 is the top beam, as KITTI's point order.
  static BeamTable Hdl64e();
  // A single horizontal beam (a 2D scanner).
  static BeamTable Planar();
  // "vlp16", "hdl64e" or "planar"; throws Error(kInvalidArgument) otherwise.
  static BeamTable ByName(const std::string& name);
};

}  // namespace gridloc
