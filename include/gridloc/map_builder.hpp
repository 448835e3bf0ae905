// Map building (Guo §II, mapping stage): scans with trusted poses -> weighted points (kernel) ->
// rasterized scan by scan into the tiles of one global grid (kernel, fixed-point merge), so the
// map is the same whatever the order of the scans.
#pragma once

#include <Eigen/Geometry>
#include <functional>

#include "gridloc/dataset.hpp"
#include "gridloc/engine.hpp"
#include "gridloc/tiled_map.hpp"

namespace gridloc {

struct MapBuildStats {
  int scans = 0;
  int64_t points = 0;        // input points
  int64_t weighted = 0;      // weighted points
  int64_t rasterized = 0;    // landed in a cell of some tile
  int64_t outside = 0;       // weighted points in no tile (cannot happen with tiles on demand)
  double path_length_m = 0;  // along the scan poses
  double seconds = 0;        // wall time of AddScan calls
};

class MapBuilder {
 public:
  // Tiles are created on demand on the lattice of `georef`.
  MapBuilder(const Engine& engine, const MapGeoreference& georef, const GridOptions& options);

  // Weights one scan (sensor frame) and accumulates it at T_map_sensor into every tile its
  // weighted points reach.
  void AddScan(const Scan& scan, const Eigen::Isometry3d& T_map_sensor,
               const WeightingOptions& options);
  // Accumulates an already weighted cloud.
  void AddCloud(const WeightedCloud& cloud, const Eigen::Isometry3d& T_map_sensor);

  const MapBuildStats& stats() const { return stats_; }
  const TiledMap& map() const { return map_; }
  // Computes the cell values of every tile and hands the map over.
  TiledMap Finish();

 private:
  const Engine& engine_;
  TiledMap map_;
  MapBuildStats stats_;
  bool have_last_ = false;
  Eigen::Vector3d last_position_ = Eigen::Vector3d::Zero();
};

// Builds the map of scans [first, last) of a dataset with trusted poses (last < 0: to the end),
// weighting each with `weighting`. `progress(done, total)` is called after every scan.
// Throws Error(kInvalidInput) when the dataset has no poses.
TiledMap BuildMap(const Engine& engine, const Dataset& dataset, const WeightingOptions& weighting,
                  const MapGeoreference& georef, const GridOptions& options, int first, int last,
                  const std::function<void(int, int)>& progress = {},
                  MapBuildStats* stats = nullptr);

}  // namespace gridloc
