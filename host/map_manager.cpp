// gridloc::MapManager: LRU tile cache over a MapStore (one mutex, loads outside it), the
// prefetch thread and submap assembly across tile borders with degraded-tile reporting.
#include "gridloc/map_manager.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <exception>
#include <limits>
#include <list>
#include <mutex>
#include <thread>
#include <unordered_map>
#include <unordered_set>
#include <utility>

#include "gridloc/error.hpp"
#include "host/lattice_copy.hpp"

namespace gridloc {
namespace {

struct KeyHash {
  size_t operator()(const TileKey& k) const {
    return std::hash<uint64_t>()((static_cast<uint64_t>(static_cast<uint32_t>(k.tx)) << 32) |
                                 static_cast<uint32_t>(k.ty));
  }
};

int64_t FloorDiv(int64_t a, int64_t b) {
  const int64_t q = a / b;
  return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}

// A cached tile, or the reason it could not be loaded.
struct Entry {
  TileKey key;
  std::shared_ptr<const Grid> grid;
  std::string error;  // non-empty when the load failed
};

void CheckFinite(double v, const char* what) {
  if (!std::isfinite(v))
    throw Error(ErrorCode::kInvalidArgument,
                std::string("map manager: ") + what + " is not finite");
}

}  // namespace

double SubmapRadius(double sensor_range_m, double position_sigma_m) {
  if (!(sensor_range_m >= 0.0) || !(position_sigma_m >= 0.0) || !std::isfinite(sensor_range_m) ||
      !std::isfinite(position_sigma_m))
    throw Error(ErrorCode::kInvalidArgument,
                "submap radius: range and sigma must be finite and >= 0");
  return sensor_range_m + 3.0 * position_sigma_m;  // Rohde §IV-A
}

double SubmapRadius(double sensor_range_m, const Eigen::Matrix2d& position_covariance) {
  const double a = position_covariance(0, 0), d = position_covariance(1, 1);
  const double b = 0.5 * (position_covariance(0, 1) + position_covariance(1, 0));
  if (!std::isfinite(a) || !std::isfinite(b) || !std::isfinite(d) || a < 0.0 || d < 0.0)
    throw Error(ErrorCode::kInvalidArgument,
                "submap radius: the covariance must be finite with a non-negative diagonal");
  // Largest eigenvalue of the symmetric 2x2 matrix.
  const double lambda = 0.5 * (a + d) + std::hypot(0.5 * (a - d), b);
  return SubmapRadius(sensor_range_m, std::sqrt(std::max(lambda, 0.0)));
}

struct MapManager::Impl {
  MapStore store;
  MapManagerOptions options;
  TiledMap lattice;  // no tiles: the georeference's geometry helpers

  mutable std::mutex mu;
  std::condition_variable loaded;  // a load finished (foreground waiters)
  std::condition_variable work;    // the queue got work or stop was asked
  std::condition_variable idle;    // the worker ran out of work
  std::list<Entry> lru;            // front = most recently used
  std::unordered_map<TileKey, std::list<Entry>::iterator, KeyHash> index;
  std::unordered_set<TileKey, KeyHash> loading;
  std::deque<TileKey> queue;
  std::unordered_set<TileKey, KeyHash> queued;
  bool worker_busy = false;
  bool stop = false;
  MapManagerCounters counters;
  std::thread worker;

  // Moves a cached entry to the front; returns it, or nullptr. Caller holds `mu`.
  const Entry* Touch(const TileKey& key) {
    const auto it = index.find(key);
    if (it == index.end()) return nullptr;
    lru.splice(lru.begin(), lru, it->second);
    return &*it->second;
  }

  // Reads a tile outside the lock; never throws.
  Entry Load(const TileKey& key) const {
    Entry e;
    e.key = key;
    try {
      e.grid = std::make_shared<const Grid>(store.LoadTile(key));
    } catch (const std::exception& ex) {
      e.error = ex.what();
      if (e.error.empty())
        e.error =
            "tile " + std::to_string(key.tx) + "," + std::to_string(key.ty) + " failed to load";
    }
    return e;
  }

  // Stores a loaded entry as the most recent one and evicts beyond capacity. Caller holds `mu`.
  void Insert(Entry e, bool by_worker) {
    if (e.grid) {
      ++counters.loads;
      if (by_worker) ++counters.prefetched;
    } else {
      ++counters.load_failures;
    }
    const auto it = index.find(e.key);
    if (it != index.end()) {
      lru.erase(it->second);
      index.erase(it);
    }
    const TileKey key = e.key;
    lru.push_front(std::move(e));
    index[key] = lru.begin();
    while (lru.size() > options.cache_tiles) {
      index.erase(lru.back().key);
      lru.pop_back();
      ++counters.evictions;
    }
  }

  // The cache entry of a mapped tile, loading it when needed. Never throws for a bad tile.
  Entry Acquire(const TileKey& key) {
    std::unique_lock<std::mutex> lock(mu);
    bool counted = false;
    for (;;) {
      if (const Entry* e = Touch(key)) {
        if (!counted) ++counters.hits;
        return *e;
      }
      if (!counted) {
        ++counters.misses;
        counted = true;
      }
      if (!loading.count(key)) break;
      loaded.wait(lock);  // the prefetch thread (or another caller) is reading it
    }
    loading.insert(key);
    lock.unlock();
    Entry e = Load(key);
    lock.lock();
    loading.erase(key);
    Insert(e, false);
    loaded.notify_all();
    return e;
  }

  // Queues one key; caller holds `mu`. True when it was queued.
  bool Enqueue(const TileKey& key) {
    if (!store.Contains(key) || index.count(key) || loading.count(key) || queued.count(key))
      return false;
    if (queue.size() >= options.max_prefetch_queue) {
      queued.erase(queue.front());
      queue.pop_front();
      ++counters.prefetch_dropped;
    }
    queue.push_back(key);
    queued.insert(key);
    ++counters.prefetch_queued;
    return true;
  }

  void Run() {
    std::unique_lock<std::mutex> lock(mu);
    for (;;) {
      worker_busy = false;
      if (queue.empty()) idle.notify_all();
      work.wait(lock, [this] { return stop || !queue.empty(); });
      if (stop) return;
      const TileKey key = queue.front();
      queue.pop_front();
      queued.erase(key);
      if (index.count(key) || loading.count(key)) continue;
      worker_busy = true;
      loading.insert(key);
      lock.unlock();
      Entry e = Load(key);
      lock.lock();
      loading.erase(key);
      Insert(std::move(e), true);
      loaded.notify_all();
    }
  }
};

MapManager::MapManager(MapStore store, const MapManagerOptions& options)
    : impl_(std::make_unique<Impl>()) {
  if (store.dir().empty())
    throw Error(ErrorCode::kInvalidArgument, "map manager: the store was not opened");
  if (options.cache_tiles < 1)
    throw Error(ErrorCode::kInvalidArgument, "map manager: cache_tiles must be >= 1");
  if (options.max_prefetch_queue < 1)
    throw Error(ErrorCode::kInvalidArgument, "map manager: max_prefetch_queue must be >= 1");
  impl_->lattice = store.EmptyMap();
  impl_->store = std::move(store);
  impl_->options = options;
  Impl* impl = impl_.get();
  impl_->worker = std::thread([impl] { impl->Run(); });
}

MapManager::~MapManager() {
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    impl_->stop = true;
    impl_->queue.clear();
    impl_->queued.clear();
  }
  impl_->work.notify_all();
  if (impl_->worker.joinable()) impl_->worker.join();
}

const MapStore& MapManager::store() const { return impl_->store; }
const MapManagerOptions& MapManager::options() const { return impl_->options; }

std::shared_ptr<const Grid> MapManager::Tile(const TileKey& key) {
  if (!impl_->store.Contains(key)) return nullptr;
  Entry e = impl_->Acquire(key);
  if (!e.grid) throw Error(ErrorCode::kIo, e.error);
  return e.grid;
}

// The tiles of the lattice-aligned region around (x, y): calls copy.Begin(region), then fills
// the coverage and calls copy.Tile(tile, its cell (0, 0) on the lattice, the region's) for every
// loaded tile.
template <typename Copy>
void MapManager::Assemble(double x, double y, double radius_m, SubmapCoverage* r, Copy&& copy) {
  CheckFinite(x, "submap centre x");
  CheckFinite(y, "submap centre y");
  if (!(radius_m >= 0.0) || !std::isfinite(radius_m))
    throw Error(ErrorCode::kInvalidArgument, "map manager: submap radius must be finite, >= 0");
  const MapGeoreference& g = impl_->store.georef();
  const GridGeometry region =
      impl_->lattice.AlignedRegion(x - radius_m, y - radius_m, x + radius_m, y + radius_m);
  const int64_t cx0 = std::llround((region.origin_x - g.origin_x) / g.resolution);
  const int64_t cy0 = std::llround((region.origin_y - g.origin_y) / g.resolution);
  const int64_t w = region.width, h = region.height, tc = g.tile_cells;
  const int64_t tx0 = FloorDiv(cx0, tc), tx1 = FloorDiv(cx0 + w - 1, tc);
  const int64_t ty0 = FloorDiv(cy0, tc), ty1 = FloorDiv(cy0 + h - 1, tc);
  if (std::min(tx0, ty0) < std::numeric_limits<int32_t>::min() ||
      std::max(tx1, ty1) > std::numeric_limits<int32_t>::max())
    throw Error(ErrorCode::kInvalidArgument, "map manager: submap outside the tile index range");
  copy.Begin(region);
  for (int64_t tx = tx0; tx <= tx1; ++tx) {
    for (int64_t ty = ty0; ty <= ty1; ++ty) {
      const TileKey key{static_cast<int32_t>(tx), static_cast<int32_t>(ty)};
      r->tiles.push_back(key);
      const int64_t shared = internal::OverlapCells(tx * tc, ty * tc, tc, tc, cx0, cy0, w, h);
      if (!impl_->store.Contains(key)) {
        r->unmapped.push_back(key);
        r->unmapped_cells += shared;
        continue;
      }
      const Entry e = impl_->Acquire(key);
      if (!e.grid) {
        r->degraded.push_back(key);
        r->errors.push_back(e.error);
        r->degraded_cells += shared;
        continue;
      }
      copy.Tile(*e.grid, tx * tc, ty * tc, cx0, cy0);
    }
  }
  r->degraded_share = static_cast<double>(r->degraded_cells) / static_cast<double>(region.cells());
}

SubmapResult MapManager::Submap(double x, double y, double radius_m) {
  struct Copy {
    SubmapResult* r;
    const GridOptions& options;
    void Begin(const GridGeometry& region) { r->grid = Grid(region, options); }
    void Tile(const Grid& t, int64_t sx0, int64_t sy0, int64_t dx0, int64_t dy0) {
      internal::CopyOverlap(t, sx0, sy0, &r->grid, dx0, dy0);
    }
  };
  SubmapResult r;
  Assemble(x, y, radius_m, &r, Copy{&r, impl_->store.options()});
  return r;
}

SubmapValues MapManager::SubmapCellValues(double x, double y, double radius_m, bool weight_sums,
                                          SubmapValues recycled) {
  struct Copy {
    SubmapValues* r;
    bool weight_sums;
    void Begin(const GridGeometry& region) {
      CheckGridGeometry(region);  // as a Grid would
      r->geometry = region;
      r->value.assign(static_cast<size_t>(region.cells()), 0);
      if (weight_sums)
        r->weight_sum.assign(static_cast<size_t>(region.cells()), 0.0f);
      else
        r->weight_sum.clear();
    }
    void Tile(const Grid& t, int64_t sx0, int64_t sy0, int64_t dx0, int64_t dy0) {
      if (internal::CopyOverlapValues(t, sx0, sy0, r->geometry, r->value.data(), dx0, dy0) == 0)
        return;
      if (t.content() > r->content) r->content = t.content();
      if (weight_sums && !t.values_only())
        internal::CopyOverlapWeightSums(t, sx0, sy0, r->geometry, r->weight_sum.data(), dx0, dy0);
    }
  };
  // Only the arrays carry over: the rest starts afresh.
  SubmapValues r;
  r.value = std::move(recycled.value);
  r.weight_sum = std::move(recycled.weight_sum);
  Assemble(x, y, radius_m, &r, Copy{&r, weight_sums});
  return r;
}

size_t MapManager::Prefetch(const Pose2& pose, double speed_mps, double horizon_s,
                            double radius_m) {
  CheckFinite(pose.x, "pose x");
  CheckFinite(pose.y, "pose y");
  CheckFinite(pose.yaw, "pose yaw");
  CheckFinite(speed_mps, "speed");
  CheckFinite(horizon_s, "horizon");
  if (!(radius_m >= 0.0) || !std::isfinite(radius_m))
    throw Error(ErrorCode::kInvalidArgument, "map manager: prefetch radius must be finite, >= 0");
  const double tile_m = impl_->lattice.tile_size_m();
  const double dist = std::max(0.0, speed_mps) * std::max(0.0, horizon_s);
  // Sample the path at a quarter tile, so no tile the swept square touches is skipped.
  const double step = 0.25 * tile_m;
  const int64_t samples = std::min<int64_t>(static_cast<int64_t>(std::ceil(dist / step)), 100000);
  const double c = std::cos(pose.yaw), s = std::sin(pose.yaw);
  std::vector<TileKey> keys;
  std::unordered_set<TileKey, KeyHash> seen;
  for (int64_t i = 0; i <= samples && keys.size() < impl_->options.cache_tiles; ++i) {
    const double d = samples > 0 ? dist * static_cast<double>(i) / samples : 0.0;
    const double px = pose.x + d * c, py = pose.y + d * s;
    std::vector<TileKey> around =
        impl_->lattice.TilesOverlapping(px - radius_m, py - radius_m, px + radius_m, py + radius_m);
    // Nearest tile centres first.
    std::sort(around.begin(), around.end(), [&](const TileKey& a, const TileKey& b) {
      auto d2 = [&](const TileKey& k) {
        const GridGeometry t = impl_->lattice.TileGeometry(k);
        const double dx = t.origin_x + 0.5 * tile_m - px, dy = t.origin_y + 0.5 * tile_m - py;
        return dx * dx + dy * dy;
      };
      return d2(a) < d2(b);
    });
    for (const TileKey& k : around) {
      if (keys.size() >= impl_->options.cache_tiles) break;
      if (impl_->store.Contains(k) && seen.insert(k).second) keys.push_back(k);
    }
  }
  return PrefetchTiles(keys);
}

size_t MapManager::PrefetchTiles(const std::vector<TileKey>& keys) {
  size_t n = 0;
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    for (const TileKey& k : keys) n += impl_->Enqueue(k);
  }
  if (n > 0) impl_->work.notify_one();
  return n;
}

bool MapManager::WaitPrefetchIdle(double timeout_s) {
  std::unique_lock<std::mutex> lock(impl_->mu);
  const auto timeout = std::chrono::duration<double>(std::max(0.0, timeout_s));
  return impl_->idle.wait_for(lock, timeout,
                              [this] { return impl_->queue.empty() && !impl_->worker_busy; });
}

MapManagerCounters MapManager::counters() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->counters;
}

size_t MapManager::cached_tiles() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->lru.size();
}

bool MapManager::IsCached(const TileKey& key) const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->index.count(key) > 0;
}

void MapManager::ClearCache() {
  std::lock_guard<std::mutex> lock(impl_->mu);
  impl_->lru.clear();
  impl_->index.clear();
}

}  // namespace gridloc
