// The map of a simulated mapping run against the city it was simulated from: facades appear
// within one cell of where they are, curbs appear, the lane the car drove stays free.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

#include "host/sim/city.hpp"
#include "host/sim/scenario.hpp"
#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

namespace fs = std::filesystem;

struct Built {
  SimulatorOptions options;
  sim::City city;
  TiledMap map;
  std::vector<Eigen::Vector2d> path;
};

const Built& TinyRunMap() {
  static const Built* built = [] {
    auto* b = new Built;
    b->options.scenario = "tiny";
    b->options.seed = 4;
    const std::string dir = ::testing::TempDir() + "gridloc_sim_map_" + std::to_string(getpid());
    fs::remove_all(dir);
    Simulate(b->options, dir);
    b->city = sim::BuildScenarioCity(b->options);
    const auto ds = OpenDataset(dir + "/mapping");
    const Engine engine;
    b->map = BuildMap(engine, *ds, ds->DefaultWeighting(), MapGeoreference{}, GridOptions{}, 0, -1);
    for (int k = 0; k < ds->size(); ++k)
      b->path.push_back(ds->T_map_sensor(k).translation().head<2>());
    fs::remove_all(dir);
    return b;
  }();
  return *built;
}

bool OccupiedNear(const TiledMap& map, const Eigen::Vector2d& p, int cells) {
  const double r = map.georef().resolution;
  for (int dy = -cells; dy <= cells; ++dy)
    for (int dx = -cells; dx <= cells; ++dx) {
      const double x = p.x() + dx * r, y = p.y() + dy * r;
      const Grid* t = map.FindTile(map.TileAt(x, y));
      if (t == nullptr) continue;
      const int64_t c = t->CellIndex(x, y);
      if (c >= 0 && t->value()[c] > 0) return true;
    }
  return false;
}

TEST(SimMap, FacadesAppearWithinOneCellOfTheirPlace) {
  const Built& b = TinyRunMap();
  int facades = 0, well = 0;
  for (const sim::Building& bd : b.city.buildings) {
    // The face towards the street: the long side nearer to the route.
    const Eigen::Vector2d c(bd.cx, bd.cy), u(std::cos(bd.yaw), std::sin(bd.yaw)), n(-u.y(), u.x());
    for (int s : {-1, 1}) {
      const Eigen::Vector2d mid = c + s * 0.5 * bd.depth * n;
      const double d = testing::DistanceToPath(b.path, mid);
      if (d > 15.0 || testing::DistanceToPath(b.path, c) < d)
        continue;  // far, or the back of the building
      int hit = 0, samples = 0;
      for (double a = -0.5 * bd.length + 0.5; a <= 0.5 * bd.length - 0.5; a += 0.5) {
        ++samples;
        hit += OccupiedNear(b.map, mid + a * u, 1);
      }
      if (samples < 10) continue;
      ++facades;
      well += hit >= 0.8 * samples;
      std::printf(
          "facade at (%.1f, %.1f), %.1f m from the route: %d of %d samples mapped within one "
          "cell\n",
          mid.x(), mid.y(), d, hit, samples);
    }
  }
  ASSERT_GE(facades, 3);
  EXPECT_GE(well, facades / 2) << "most street-facing facades near the route are mapped";
}

TEST(SimMap, CurbsAppearAndTheDrivenLaneStaysFree) {
  const Built& b = TinyRunMap();
  int curb_samples = 0, curb_hits = 0;
  for (const sim::Road& road : b.city.roads) {
    for (int k = 0; k < road.segments(); ++k) {
      Eigen::Vector2d p0, dir;
      double len;
      road.Segment(k, &p0, &dir, &len);
      const Eigen::Vector2d n(-dir.y(), dir.x());
      for (int side : {-1, 1}) {
        for (double a = road.StartU(k, side) + 1.0; a < road.EndU(k, side, len) - 1.0; a += 0.5) {
          const Eigen::Vector2d q = p0 + a * dir + side * road.half_width * n;
          if (testing::DistanceToPath(b.path, q) > 8.0) continue;
          // Skip where a parked car stands in front of the curb.
          bool parked = false;
          for (const sim::ParkedCar& car : b.city.parked)
            parked = parked || (Eigen::Vector2d(car.x, car.y) - q).norm() < 0.5 * car.length + 1.0;
          if (parked) continue;
          ++curb_samples;
          curb_hits += OccupiedNear(b.map, q, 1);
        }
      }
    }
  }
  int lane = 0, lane_occupied = 0;
  for (size_t i = 0; i + 1 < b.path.size(); ++i)
    for (double f = 0.0; f < 1.0; f += 0.25) {
      const Eigen::Vector2d p = b.path[i] + f * (b.path[i + 1] - b.path[i]);
      const Eigen::Vector2d d = (b.path[i + 1] - b.path[i]).normalized(), n(-d.y(), d.x());
      for (double o = -0.8; o <= 0.8; o += 0.4) {
        ++lane;
        lane_occupied += OccupiedNear(b.map, p + o * n, 0);
      }
    }
  std::printf(
      "curbs within 8 m of the route: %d of %d samples mapped within one cell; driven lane: "
      "%d of %d samples occupied\n",
      curb_hits, curb_samples, lane_occupied, lane);
  ASSERT_GT(curb_samples, 50);
  EXPECT_GT(curb_hits, 0.6 * curb_samples);
  // What is occupied there are the traces of the traffic ahead of the car (dynamic objects).
  EXPECT_LT(lane_occupied, 0.03 * lane);
}

}  // namespace
}  // namespace gridloc
