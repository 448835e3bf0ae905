// The on-disk tiled map on real rasterized data: KITTI scans (../shared/data/kitti) and a
// simulated VLP-16 street, built scan by scan into 100 m tiles, written full and values-only,
// reopened and compared; prints the sizes of each encoding (bytes per tile, per cell, per km^2,
// per km of route) against Guo Table I and Rohde.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cstdio>
#include <filesystem>
#include <string>

#include "gridloc/map_manager.hpp"
#include "gridloc/map_store.hpp"
#include "gridloc/tiled_map.hpp"
#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

namespace fs = std::filesystem;

// One encoding of a map: its sizes and what a submap over the whole area differs in from the
// untiled grid.
struct Written {
  MapSizeStats stats;
  int64_t differing = 0, compared = 0;
};

struct Figures {
  Written full, gaps, values;  // full accumulators; values-only with and without height gaps
  int64_t nonempty = 0, occupied = 0, cells_in_tiles = 0;
  double route_km = 0.0;  // length of the mapping drive, 0 where too short to mean anything
};

// Writes `map` with `options`, reopens it, checks every tile against the map (all fields for a
// full map, the values for a values-only one) and compares a submap over the whole area with
// `whole` (the same scans rasterized into one untiled grid).
Written WriteOne(const TiledMap& map, const Grid& whole, const std::string& name,
                 const MapWriteOptions& options) {
  Written w;
  const std::string dir = (fs::path(::testing::TempDir()) / ("gridloc_real_map_" + name)).string();
  fs::remove_all(dir);
  w.stats = MapStore::Write(map, dir, options);
  MapStore store = MapStore::Open(dir);
  EXPECT_EQ(store.Keys(), map.Keys());
  EXPECT_EQ(store.values_only(), options.values_only);
  const bool full = !options.values_only;
  for (const TileKey& k : map.Keys()) {
    const Grid t = store.LoadTile(k);
    const Grid& m = *map.FindTile(k);
    EXPECT_EQ(t.value(), m.value());
    if (!full) continue;
    EXPECT_EQ(t.count(), m.count());
    EXPECT_EQ(t.weight_q(), m.weight_q());
    EXPECT_EQ(t.zmax_q(), m.zmax_q());
    EXPECT_EQ(t.zmin_q(), m.zmin_q());
  }
  // The untiled grid (rasterized on the map's lattice) against the submap of its centre.
  MapManager mgr(std::move(store), MapManagerOptions{32, 64});
  const GridGeometry& g = whole.geometry();
  const double half = 0.5 * g.width * g.resolution - 1.0;
  const SubmapResult r = mgr.Submap(g.origin_x + half + 1.0, g.origin_y + half + 1.0, half);
  EXPECT_FALSE(r.is_degraded());
  EXPECT_EQ(r.grid.values_only(), options.values_only);
  const int64_t ox = std::llround((r.grid.geometry().origin_x - g.origin_x) / g.resolution);
  const int64_t oy = std::llround((r.grid.geometry().origin_y - g.origin_y) / g.resolution);
  for (int y = 0; y < r.grid.geometry().height; ++y)
    for (int x = 0; x < r.grid.geometry().width; ++x) {
      const int64_t sx = ox + x, sy = oy + y;
      if (sx < 0 || sy < 0 || sx >= g.width || sy >= g.height) continue;
      const size_t a = static_cast<size_t>(y) * r.grid.geometry().width + x;
      const size_t b = static_cast<size_t>(sy * g.width + sx);
      if (full ? whole.count()[b] == 0 && r.grid.count()[a] == 0
               : whole.value()[b] == 0 && r.grid.value()[a] == 0)
        continue;
      ++w.compared;
      w.differing += whole.value()[b] != r.grid.value()[a] ||
                     (full && (whole.count()[b] != r.grid.count()[a] ||
                               whole.weight_q()[b] != r.grid.weight_q()[a]));
    }
  fs::remove_all(dir);
  return w;
}

Figures WriteAndCheck(const TiledMap& map, const Grid& whole, const std::string& name) {
  Figures f;
  MapWriteOptions values;
  values.values_only = true;
  f.full = WriteOne(map, whole, name, MapWriteOptions{});
  f.gaps = WriteOne(map, whole, name + "_gaps", values);
  values.height_gaps = false;
  f.values = WriteOne(map, whole, name + "_values", values);
  for (const TileKey& k : map.Keys()) {
    const Grid& m = *map.FindTile(k);
    for (int32_t c : m.count()) f.nonempty += c > 0;
    f.occupied += m.OccupiedCells();
    f.cells_in_tiles += m.cells();
  }
  return f;
}

void Print(const std::string& name, const Figures& f) {
  std::printf("%-14s %2zu tiles  %5.2f %% cells with points, %5.2f %% occupied (M > 0)\n",
              name.c_str(), f.full.stats.tiles, 100.0 * f.nonempty / f.cells_in_tiles,
              100.0 * f.occupied / f.cells_in_tiles);
  for (const auto& [encoding, w] : {std::pair<const char*, const Written&>{"full", f.full},
                                    {"values + gaps", f.gaps},
                                    {"values only", f.values}}) {
    const MapSizeStats& s = w.stats;
    char per_km[64] = "";
    if (f.route_km > 0.0)
      std::snprintf(per_km, sizeof(per_km), "  %5.3f MB/km of route",
                    s.total_bytes / f.route_km / 1e6);
    std::printf(
        "  %-13s %7.0f B/tile (min %llu, max %llu)  %4.1f B/non-empty cell  %4.2f B/occupied "
        "cell  %5.2f MB/km^2 (tiles)  %5.2f MB/km^2 (bbox)%s  %4.1f x smaller than full; cells "
        "differing from the untiled grid %lld of %lld\n",
        encoding, s.mean_tile_bytes, static_cast<unsigned long long>(s.min_tile_bytes),
        static_cast<unsigned long long>(s.max_tile_bytes),
        static_cast<double>(s.tile_bytes) / f.nonempty,
        static_cast<double>(s.tile_bytes) / f.occupied, s.bytes_per_km2 / 1e6,
        s.bytes_per_km2_bbox / 1e6, per_km,
        static_cast<double>(f.full.stats.total_bytes) / s.total_bytes,
        static_cast<long long>(w.differing), static_cast<long long>(w.compared));
    // Rasterized on one lattice, the tiles hold exactly the cells of the untiled grid.
    EXPECT_EQ(w.differing, 0) << name << " " << encoding;
    EXPECT_GT(w.compared, 1000) << name << " " << encoding;
  }
  EXPECT_LT(static_cast<double>(f.full.stats.tile_bytes) / f.nonempty, 12.0) << name;
  // Values-only: several times smaller, under Guo Table I's 10 MB/km^2 (values only).
  EXPECT_GT(static_cast<double>(f.full.stats.total_bytes) / f.values.stats.total_bytes, 4.0)
      << name;
  EXPECT_GT(static_cast<double>(f.full.stats.total_bytes) / f.gaps.stats.total_bytes, 3.0) << name;
  EXPECT_LT(f.gaps.stats.bytes_per_km2, 10e6) << name;
}

MapGeoreference Tiles100m(const std::string& frame) {
  MapGeoreference g;
  g.resolution = 0.1;
  g.tile_cells = 1000;
  g.frame = frame;
  return g;
}

TEST(MapStoreReal, KittiTilesRoundTripAndTheirSizes) {
  const auto seqs = testing::KittiSequences();
  if (seqs.empty()) GTEST_SKIP() << "no KITTI data in " << testing::DataDir();
  const Engine engine = testing::MakeEngine("cpu");
  std::printf("Guo Table I: 45.2 MB for 3000 m x 1500 m at 0.1 m = 10.0 MB/km^2 (values only)\n");
  // (10 scans drive 5-14 m: too short a route for bytes per km of route to mean anything.)
  for (const std::string& s : seqs) {
    const KittiSequence seq = KittiSequence::Open(testing::KittiDir(s));
    MapBuilder builder(engine, Tiles100m("kitti-" + s), GridOptions{});
    const Eigen::Vector3d mid =
        0.5 * (seq.T_w_velo(0).translation() + seq.T_w_velo(seq.size() - 1).translation());
    Grid whole(builder.map().AlignedRegion(mid.x() - 80, mid.y() - 80, mid.x() + 80, mid.y() + 80));
    for (int k = 0; k < seq.size(); ++k) {
      const WeightedCloud cloud = engine.WeightPoints(seq.ReadScan(k), testing::KittiOptions());
      builder.AddCloud(cloud, seq.T_w_velo(k));
      engine.Rasterize(cloud, seq.T_w_velo(k), &whole, &builder.map().georef());
    }
    const TiledMap map = builder.Finish();
    engine.Finalize(&whole);
    Print("kitti " + s, WriteAndCheck(map, whole, "kitti" + s));
  }
}

TEST(MapStoreReal, SimulatedStreetTilesRoundTripAndTheirSizes) {
  const Engine engine = testing::MakeEngine("cpu");
  const Scene scene = Scene::Street(7, -90.0, 90.0);
  LidarModel lidar;
  MapBuilder builder(engine, Tiles100m("sim-street"), GridOptions{});
  Grid whole(builder.map().AlignedRegion(-100, -50, 100, 50));
  for (int i = 0; i < 80; ++i) {  // a VLP-16 sweep every 2 m along the street
    const Eigen::Isometry3d T = testing::StreetPose(-79.0 + 2.0 * i);
    const WeightedCloud cloud =
        engine.WeightPoints(SimulateScan(scene, lidar, T, 500 + i), testing::Vlp16Options());
    builder.AddCloud(cloud, T);
    engine.Rasterize(cloud, T, &whole, &builder.map().georef());
  }
  const TiledMap map = builder.Finish();
  engine.Finalize(&whole);
  Figures f = WriteAndCheck(map, whole, "street");
  f.route_km = 0.158;  // x from -79 m to 79 m
  std::printf("Rohde: 2.8 MB for 3.4 km of road = 0.82 MB/km\n");
  Print("sim street", f);
}

}  // namespace
}  // namespace gridloc
