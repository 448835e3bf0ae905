// Map building: weighting and rasterization of scans into tiles created on demand.
#include "gridloc/map_builder.hpp"

#include <chrono>
#include <cmath>
#include <map>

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

  // Points are sorted into the tiles they fall in (by a double-precision placement; a point
  // within a cell of a tile border goes to both neighbours). Each tile's kernel then keeps only
  // the points of its own cells, decided on the shared lattice, so every point is counted once
  // however the host's and the kernel's rounding differ, and no tile is created for nothing.
  const MapGeoreference& geo = map_.georef();
  const double tile_m = map_.tile_size_m();
  const double margin = geo.resolution / tile_m;  // one cell, in tiles
  std::map<TileKey, WeightedCloud> buckets;
  int64_t positive = 0;
  for (const WeightedPoint& q : cloud.points) {
    if (!(q.w > 0.0f)) continue;
    ++positive;
    const Eigen::Vector3d m = T_map_sensor * Eigen::Vector3d(q.x, q.y, q.z);
    const double fx = (m.x() - geo.origin_x) / tile_m, fy = (m.y() - geo.origin_y) / tile_m;
    const int tx0 = static_cast<int>(std::floor(fx - margin)),
              tx1 = static_cast<int>(std::floor(fx + margin));
    const int ty0 = static_cast<int>(std::floor(fy - margin)),
              ty1 = static_cast<int>(std::floor(fy + margin));
    for (int ty = ty0; ty <= ty1; ++ty)
      for (int tx = tx0; tx <= tx1; ++tx) buckets[TileKey{tx, ty}].points.push_back(q);
  }
  stats_.weighted += positive;
  int64_t rasterized = 0;
  for (auto& [key, part] : buckets) {
    const bool existed = map_.FindTile(key) != nullptr;
    Grid& tile = map_.Tile(key);
    const RasterStats s = engine_.Rasterize(part, T_map_sensor, &tile, &geo);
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
