// gridloc::MapManager: tiles of a MapStore loaded on demand into a thread-safe LRU cache, a
// background thread that prefetches the tiles ahead of the vehicle, and submaps around a pose
// (Rohde §IV-A) that report never-mapped and degraded (unloadable) tiles.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "gridloc/dataset.hpp"
#include "gridloc/grid.hpp"
#include "gridloc/map_store.hpp"
#include "gridloc/tiled_map.hpp"

namespace gridloc {

// Rohde §IV-A: the submap m_k around the pose estimate has the radius "sensor range plus three
// standard deviations of the current estimation uncertainty". Metres in, metres out; throws
// Error(kInvalidArgument) for negative or non-finite inputs.
double SubmapRadius(double sensor_range_m, double position_sigma_m);
// The same with sigma = the square root of the largest eigenvalue of the 2x2 position
// covariance (m^2, map frame): the worst direction of the uncertainty ellipse.
double SubmapRadius(double sensor_range_m, const Eigen::Matrix2d& position_covariance);

struct MapManagerOptions {
  // LRU capacity in tiles (>= 1). A tile holds 21 bytes per cell: 21 MB for 1000 x 1000 cells.
  size_t cache_tiles = 16;
  // Prefetch requests waiting for the background thread; beyond it the oldest are dropped.
  size_t max_prefetch_queue = 64;
};

// Monotone counters since construction (ClearCache leaves them).
struct MapManagerCounters {
  uint64_t hits = 0;              // tile requests served from the cache (failures included)
  uint64_t misses = 0;            // tile requests that had to wait for or do a disk load
  uint64_t loads = 0;             // tiles read and decoded successfully (either thread)
  uint64_t load_failures = 0;     // tile loads that failed (missing, truncated, corrupt file)
  uint64_t prefetched = 0;        // of `loads`, those done by the background thread
  uint64_t prefetch_queued = 0;   // tiles handed to the background thread
  uint64_t prefetch_dropped = 0;  // queued tiles dropped because the queue was full
  uint64_t evictions = 0;         // entries pushed out of the LRU cache
};

// Which tiles a submap was cut from, and what was missing.
struct SubmapCoverage {
  std::vector<TileKey> tiles;       // every tile the grid overlaps
  std::vector<TileKey> unmapped;    // never mapped (not in the index): empty cells by design
  std::vector<TileKey> degraded;    // in the index but failed to load: empty cells, not garbage
  std::vector<std::string> errors;  // why, one message per degraded tile (same order)
  int64_t unmapped_cells = 0;       // cells of the grid lying in unmapped tiles
  int64_t degraded_cells = 0;       // cells of the grid lying in degraded tiles
  double degraded_share = 0.0;      // degraded_cells / grid cells, in [0, 1]
  bool is_degraded() const { return !degraded.empty(); }
};

// One contiguous grid around a point, cut across tile borders.
struct SubmapResult : SubmapCoverage {
  Grid grid;  // lattice-aligned, covers the circle's bounding box
};

// The same cells' values M only (what a likelihood field is made of: a 21st of the bytes to
// fill and copy).
struct SubmapValues : SubmapCoverage {
  GridGeometry geometry;                             // as SubmapResult::grid's
  GridArray<uint8_t> value;                          // M per cell, row-major
  GridContent content = GridContent::kAccumulators;  // the poorest of the tiles' (Grid::content)
  // With SubmapCellValues' weight_sums: Grid::WeightSum per cell as a float, row-major (0 in the
  // cells of values-only tiles, which make `content` values-only); else empty.
  std::vector<float> weight_sum;
};

class MapManager {
 public:
  // Takes the opened store and starts the prefetch thread. Throws Error(kInvalidArgument) for a
  // cache of 0 tiles or a store that was not opened.
  explicit MapManager(MapStore store, const MapManagerOptions& options = {});
  // Stops the prefetch thread (queued requests are dropped; a load in progress finishes) and
  // joins it. No other call may be running on this manager.
  ~MapManager();
  MapManager(const MapManager&) = delete;
  MapManager& operator=(const MapManager&) = delete;

  const MapStore& store() const;
  const MapGeoreference& georef() const { return store().georef(); }
  const MapManagerOptions& options() const;

  // A tile from the cache, loading it when needed (waits when the prefetch thread is loading it).
  // nullptr for a tile that was never mapped; Error(kIo) when the tile file fails to load (the
  // failure is cached like a tile, so a bad file costs one read until evicted or ClearCache).
  std::shared_ptr<const Grid> Tile(const TileKey& key);

  // The lattice-aligned grid covering [x - radius, x + radius]^2 (map frame, metres; see
  // TiledMap::AlignedRegion), filled from the tiles it overlaps; see SubmapResult. Never throws
  // for a bad tile; throws Error(kInvalidArgument) for a non-finite centre, a negative radius or
  // a region too large for one Grid (2^31 cells).
  SubmapResult Submap(double x, double y, double radius_m);
  // The same submap's cell values only (and with weight_sums their weight sums: 5 of the 21
  // bytes a Grid copies per cell); the same errors. `recycled`: an earlier result whose arrays
  // the new one is written into (a localizer's previous submap: no fresh pages to fault in).
  SubmapValues SubmapCellValues(double x, double y, double radius_m, bool weight_sums = false,
                                SubmapValues recycled = {});

  // Queues for the background thread the mapped, not yet cached tiles that submaps of
  // `radius_m` will need along the straight path from `pose` over speed_mps * horizon_s metres
  // along its heading, nearest first, at most cache_tiles of them. Returns at once with the
  // number of tiles queued. Metres, radians, m/s, seconds.
  size_t Prefetch(const Pose2& pose, double speed_mps, double horizon_s, double radius_m);
  // Queues these tiles (unmapped, cached or already queued ones are skipped).
  size_t PrefetchTiles(const std::vector<TileKey>& keys);
  // Waits at most `timeout_s` seconds until the prefetch queue is empty and the background
  // thread is idle; true when it is.
  bool WaitPrefetchIdle(double timeout_s);

  MapManagerCounters counters() const;
  size_t cached_tiles() const;
  bool IsCached(const TileKey& key) const;
  // Empties the cache (including remembered failures).
  void ClearCache();

 private:
  struct Impl;
  // The tile walk of Submap and SubmapCellValues (host/map_manager.cpp).
  template <typename Copy>
  void Assemble(double x, double y, double radius_m, SubmapCoverage* coverage, Copy&& copy);
  std::unique_ptr<Impl> impl_;
};

}  // namespace gridloc
