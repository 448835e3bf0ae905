// Maps built from real logs with their trusted poses: the Freiburg campus CARMEN log (map from
// the first half of the route, checked against the second half's scans where the route passes
// again), built through the CLI's path (BuildMap + MapStore) and read back.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

std::string FreiburgLog() {
  return testing::DataDir() + "/carmen/freiburg-campus-corrected.log.gz";
}

// Share of the scan's points (placed by T) with an occupied map cell within one cell.
double ShareOnMap(const TiledMap& map, const Scan& scan, const Eigen::Isometry3d& T, int* counted) {
  int hit = 0, n = 0;
  for (const PointXYZI& p : scan.points) {
    if (std::hypot(p.x, p.y) > 40.0f) continue;  // keep to well-mapped ranges
    const Eigen::Vector3d m = T * Eigen::Vector3d(p.x, p.y, 0.0);
    ++n;
    bool found = false;
    for (int dy = -1; dy <= 1 && !found; ++dy)
      for (int dx = -1; dx <= 1 && !found; ++dx) {
        const double x = m.x() + dx * map.georef().resolution,
                     y = m.y() + dy * map.georef().resolution;
        const Grid* tile = map.FindTile(map.TileAt(x, y));
        if (tile == nullptr) continue;
        const int64_t c = tile->CellIndex(x, y);
        found = c >= 0 && tile->value()[c] > 0;
      }
    hit += found;
  }
  *counted = n;
  return n > 0 ? static_cast<double>(hit) / n : 0.0;
}

TEST(MapBuild, FreiburgFirstHalfMapExplainsTheSecondHalf) {
  if (!std::filesystem::exists(FreiburgLog())) GTEST_SKIP() << "no CARMEN data";
  const Engine engine;
  const auto ds = OpenDataset(FreiburgLog());
  ASSERT_TRUE(ds->has_poses());
  const int half = ds->size() / 2;
  MapBuildStats stats;
  const TiledMap built = BuildMap(engine, *ds, ds->DefaultWeighting(), MapGeoreference{},
                                  GridOptions{}, 0, half, {}, &stats);
  EXPECT_EQ(stats.rasterized, stats.points) << "every 2D return is vertical structure";
  // Through the store, as `gridloc map build` writes it.
  const std::string dir = ::testing::TempDir() + "gridloc_freiburg_map";
  std::filesystem::remove_all(dir);
  const MapSizeStats size = MapStore::Write(built, dir);
  const TiledMap map = MapStore::Open(dir).ReadAll();
  ASSERT_EQ(map.Keys(), built.Keys());

  // Second-half scans taken near first-half poses (revisits).
  double share = 0.0, shifted = 0.0;
  int scans = 0;
  for (int k = half; k < ds->size(); k += 5) {
    const Eigen::Vector3d p = ds->T_map_sensor(k).translation();
    double nearest = 1e300;
    for (int j = 0; j < half; j += 2)
      nearest = std::min(nearest, (ds->T_map_sensor(j).translation() - p).norm());
    if (nearest > 2.0) continue;
    const Scan scan = ds->ReadScan(k);
    int n = 0;
    share += ShareOnMap(map, scan, ds->T_map_sensor(k), &n);
    Eigen::Isometry3d off = ds->T_map_sensor(k);
    off.translation() += Eigen::Vector3d(0.5, -0.5, 0.0);
    shifted += ShareOnMap(map, scan, off, &n);
    ++scans;
  }
  ASSERT_GT(scans, 50);
  share /= scans;
  shifted /= scans;
  std::printf(
      "freiburg: map of scans 0..%d: %zu tiles, %.2f MB; %d revisiting scans of the second "
      "half: %.1f%% of their points on mapped cells (%.1f%% with the pose 0.7 m off)\n",
      half, size.tiles, size.total_bytes / 1e6, scans, 100 * share, 100 * shifted);
  EXPECT_GT(share, 0.7);
  EXPECT_LT(shifted, 0.5 * share);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace gridloc
