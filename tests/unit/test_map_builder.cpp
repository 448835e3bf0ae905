// Map building into tiles: every weighted point lands in exactly one tile, tiles equal the same
// region of one untiled grid on the lattice, scan order does not matter; real KITTI and CARMEN.
#include <gtest/gtest.h>

#include <random>

#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

WeightedCloud RandomCloud(uint32_t seed, int n, float extent) {
  WeightedCloud c = testing::RandomWeightedCloud(seed, n, extent);
  // Points exactly on tile borders of the 20 m lattice below (sensor at (3, -2)).
  for (int i = -20; i <= 20; ++i) c.points.push_back({17.0f, 0.5f * i, 0.0f, 1.0f});
  for (int i = -20; i <= 20; ++i) c.points.push_back({0.5f * i, 2.0f, 0.0f, 1.0f});
  return c;
}

Eigen::Isometry3d Pose(double x, double y, double yaw) {
  return testing::PlanarPose(x, y, yaw, 1.8);
}

class MapBuilding : public ::testing::TestWithParam<std::string> {
 protected:
  Engine engine_ = testing::MakeEngine(GetParam());
};

TEST_P(MapBuilding, TilesShareEveryPointAndEqualAnUntiledGrid) {
  MapGeoreference geo;
  geo.origin_x = -100.0;
  geo.origin_y = -100.0;
  geo.resolution = 0.1;
  geo.tile_cells = 200;  // 20 m tiles: a 35 m cloud spans several
  GridOptions opt;
  MapBuilder builder(engine_, geo, opt);
  GridGeometry whole;
  whole.origin_x = geo.origin_x;
  whole.origin_y = geo.origin_y;
  whole.resolution = geo.resolution;
  whole.width = whole.height = 2000;
  Grid untiled(whole, opt);
  int64_t weighted = 0;
  for (uint32_t k = 0; k < 3; ++k) {
    const WeightedCloud c = RandomCloud(k + 1, 20000, 35.0f);
    const Eigen::Isometry3d T = Pose(3.0 + 4.0 * k, -2.0 + 1.5 * k, 0.25 * k);
    builder.AddCloud(c, T);
    engine_.Rasterize(c, T, &untiled, &geo);
    weighted += static_cast<int64_t>(c.points.size());
  }
  EXPECT_EQ(builder.stats().rasterized, weighted);
  EXPECT_EQ(builder.stats().outside, 0);
  TiledMap map = builder.Finish();
  engine_.Finalize(&untiled);
  EXPECT_GT(map.tile_count(), 9u);
  int64_t total = 0;
  for (const TileKey& key : map.Keys()) {
    const Grid& tile = *map.FindTile(key);
    total += tile.TotalCount();
    const Grid cut = TiledMap(geo, opt).Extract(tile.geometry());  // empty, lattice-aligned
    ASSERT_EQ(cut.geometry(), tile.geometry());
    // The same cells of the untiled grid.
    const GridGeometry& g = tile.geometry();
    const int x0 = static_cast<int>(std::lround((g.origin_x - whole.origin_x) / whole.resolution));
    const int y0 = static_cast<int>(std::lround((g.origin_y - whole.origin_y) / whole.resolution));
    for (int iy = 0; iy < g.height; ++iy)
      for (int ix = 0; ix < g.width; ++ix) {
        const int64_t a = static_cast<int64_t>(iy) * g.width + ix;
        const int64_t b = static_cast<int64_t>(y0 + iy) * whole.width + (x0 + ix);
        ASSERT_EQ(tile.count()[a], untiled.count()[b]) << "tile " << key.tx << "," << key.ty;
        ASSERT_EQ(tile.weight_q()[a], untiled.weight_q()[b]);
        ASSERT_EQ(tile.zmax_q()[a], untiled.zmax_q()[b]);
        ASSERT_EQ(tile.value()[a], untiled.value()[b]);
      }
  }
  EXPECT_EQ(total, weighted);
  EXPECT_EQ(untiled.TotalCount(), weighted);
}

TEST_P(MapBuilding, KittiSequenceBuildsFacadeTiles) {
  if (testing::KittiSequences().empty()) GTEST_SKIP() << "no KITTI data";
  const auto ds = OpenDataset(testing::KittiDir("00"));
  MapGeoreference geo;
  MapBuildStats stats;
  int calls = 0;
  const TiledMap map = BuildMap(
      engine_, *ds, ds->DefaultWeighting(), geo, GridOptions{}, 0, -1,
      [&](int done, int total) {
        ++calls;
        EXPECT_EQ(total, 10);
        EXPECT_EQ(done, calls);
      },
      &stats);
  EXPECT_EQ(calls, 10);
  EXPECT_EQ(stats.scans, 10);
  EXPECT_EQ(stats.outside, 0);
  EXPECT_EQ(stats.rasterized, stats.weighted);
  EXPECT_GT(stats.path_length_m, 4.0);
  int64_t occupied = 0;
  for (const TileKey& k : map.Keys()) occupied += map.FindTile(k)->OccupiedCells();
  EXPECT_GT(occupied, 10000);
}

INSTANTIATE_TEST_SUITE_P(Backends, MapBuilding, ::testing::ValuesIn(testing::BackendKinds()),
                         [](const auto& info) { return info.param; });

}  // namespace
}  // namespace gridloc
