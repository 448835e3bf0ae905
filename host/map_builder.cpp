// Map building: weighting and rasterization of scans into tiles created on demand.
#include "gridloc/map_builder.hpp"

#include <chrono>
#include <cmath>

#include "gridloc/error.hpp"

namespace gridloc {

MapBuilder::MapBuilder(const Engine& engine, const MapGeoreference& georef,
                       const GridOptions& options)
    : engine_(engine), map_(georef, options) {}

void MapBuilder::AddScan(const Scan& scan, const Eigen::Isometry3d& T_map_sensor,
                         const WeightingOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  const WeightedCloud cloud = engine_.WeightPoints(scan, options);
  stats_.points += cloud.stats.input_points;
  AddCloud(cloud, T_map_sensor);
  stats_.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

void MapBuilder::AddCloud(const WeightedCloud& cloud, const Eigen::Isometry3d& T_map_sensor) {
  ++stats_.scans;
  const Eigen::Vector3d p = T_map_sensor.translation();
  if (have_last_) stats_.path_length_m += (p - last_position_).head<2>().norm();
  last_position_ = p;
  have_last_ = true;

  // The map-frame bounding box of the weighted points decides the tiles to visit; a tile is
  // created only when a point lands in it.
  double x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY;
  int64_t positive = 0;
  for (const WeightedPoint& q : cloud.points) {
    if (!(q.w > 0.0f)) continue;
    ++positive;
    const Eigen::Vector3d m = T_map_sensor * Eigen::Vector3d(q.x, q.y, q.z);
    x0 = std::min(x0, m.x());
    y0 = std::min(y0, m.y());
    x1 = std::max(x1, m.x());
    y1 = std::max(y1, m.y());
  }
  stats_.weighted += positive;
  if (positive == 0) return;
  int64_t rasterized = 0;
  for (const TileKey& key : map_.TilesOverlapping(x0, y0, x1, y1)) {
    const bool existed = map_.FindTile(key) != nullptr;
    Grid& tile = map_.Tile(key);
    const RasterStats s = engine_.Rasterize(cloud, T_map_sensor, &tile, &map_.georef());
    rasterized += s.rasterized;
    if (!existed && s.rasterized == 0) map_.RemoveTile(key);
  }
  stats_.rasterized += rasterized;
  stats_.outside += positive - rasterized;
}

TiledMap MapBuilder::Finish() {
  for (const TileKey& key : map_.Keys()) engine_.Finalize(map_.FindTile(key));
  return std::move(map_);
}

TiledMap BuildMap(const Engine& engine, const Dataset& dataset, const WeightingOptions& weighting,
                  const MapGeoreference& georef, const GridOptions& options, int first, int last,
                  const std::function<void(int, int)>& progress, MapBuildStats* stats) {
  if (!dataset.has_poses())
    throw Error(ErrorCode::kInvalidInput, "map build: " + dataset.path() + " has no trusted poses");
  if (last < 0 || last > dataset.size()) last = dataset.size();
  if (first < 0 || first >= last)
    throw Error(ErrorCode::kInvalidArgument,
                "map build: empty frame range " + std::to_string(first) + ":" +
                    std::to_string(last) + " of " + std::to_string(dataset.size()));
  MapBuilder builder(engine, georef, options);
  for (int k = first; k < last; ++k) {
    builder.AddScan(dataset.ReadScan(k), dataset.T_map_sensor(k), weighting);
    if (progress) progress(k - first + 1, last - first);
  }
  if (stats) *stats = builder.stats();
  return builder.Finish();
}

}  // namespace gridloc
