// Rasterization properties for every backend (Guo Algorithm 1): weight and count are conserved,
// the order of scans does not change the grid, T_cell frees sparse cells, poses place points.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

class Rasterize : public ::testing::TestWithParam<std::string> {
 protected:
  Engine engine_ = testing::MakeEngine(GetParam());
};

Eigen::Isometry3d Pose(double x, double y, double yaw) {
  return testing::PlanarPose(x, y, yaw, 1.0);
}

void ExpectSameGrid(const Grid& a, const Grid& b) {
  EXPECT_EQ(a.count(), b.count());
  EXPECT_EQ(a.weight_q(), b.weight_q());
  EXPECT_EQ(a.zmax_q(), b.zmax_q());
  EXPECT_EQ(a.zmin_q(), b.zmin_q());
  EXPECT_EQ(a.value(), b.value());
}

TEST_P(Rasterize, ConservesTotalWeightAndCount) {
  for (uint32_t seed : {1u, 2u, 3u}) {
    const WeightedCloud c = testing::RandomWeightedCloud(seed, 20000, 20.0f);
    Grid grid(GridGeometry::Centered(100.0, -50.0, 30.0, 0.1));
    const RasterStats s = engine_.Rasterize(c, Pose(100.0, -50.0, 0.3 * seed), &grid);
    EXPECT_EQ(s.outside, 0);
    EXPECT_EQ(s.rasterized, 20000);
    EXPECT_EQ(grid.TotalCount(), 20000);
    int64_t expect_q = 0;
    for (const auto& p : c.points)
      expect_q += static_cast<int64_t>(std::rint(p.w * Grid::kWeightScale));
    int64_t got_q = 0;
    for (int64_t q : grid.weight_q()) got_q += q;
    EXPECT_EQ(got_q, expect_q);
    EXPECT_NEAR(grid.TotalWeight(), c.TotalWeight(), 1e-3 * c.TotalWeight() + 1.0);
  }
}

TEST_P(Rasterize, CountsPointsOutsideTheGrid) {
  const WeightedCloud c = testing::RandomWeightedCloud(4, 5000, 20.0f);
  Grid grid(GridGeometry::Centered(0.0, 0.0, 10.0, 0.1));
  const RasterStats s = engine_.Rasterize(c, Pose(0, 0, 0), &grid);
  int64_t inside = 0;
  for (const auto& p : c.points) inside += std::fabs(p.x) < 9.99f && std::fabs(p.y) < 9.99f;
  EXPECT_EQ(s.rasterized + s.outside, 5000);
  EXPECT_EQ(grid.TotalCount(), s.rasterized);
  EXPECT_NEAR(static_cast<double>(s.rasterized), static_cast<double>(inside), 50.0);
  EXPECT_GT(s.outside, 3000);
}

TEST_P(Rasterize, MergeOrderDoesNotChangeTheGrid) {
  const GridGeometry g = GridGeometry::Centered(0.0, 0.0, 25.0, 0.1);
  std::vector<WeightedCloud> clouds;
  std::vector<Eigen::Isometry3d> poses;
  for (uint32_t k = 0; k < 4; ++k) {
    clouds.push_back(testing::RandomWeightedCloud(10 + k, 8000, 15.0f));
    poses.push_back(Pose(0.7 * k, -0.4 * k, 0.2 * k));
  }
  Grid forward(g), backward(g), merged(g);
  for (int k = 0; k < 4; ++k) engine_.Rasterize(clouds[k], poses[k], &forward);
  for (int k = 3; k >= 0; --k) engine_.Rasterize(clouds[k], poses[k], &backward);
  for (int k : {2, 0, 3, 1}) {
    Grid part(g);
    engine_.Rasterize(clouds[k], poses[k], &part);
    merged.Merge(part);
  }
  engine_.Finalize(&forward);
  engine_.Finalize(&backward);
  engine_.Finalize(&merged);
  ExpectSameGrid(forward, backward);
  ExpectSameGrid(forward, merged);
  EXPECT_GT(forward.OccupiedCells(), 1000);
}

TEST_P(Rasterize, PosePlacesPointsAndCellsUnderTCellAreFree) {
  GridOptions o;
  o.min_points = 2;
  Grid grid(GridGeometry::Centered(5.0, 5.0, 5.0, 0.1), o);
  WeightedCloud c;
  c.points = {{1.05f, 0.02f, 0.5f, 1.0f}, {1.05f, 0.04f, -0.3f, 2.0f}, {3.0f, 0.0f, 0.0f, 1.0f}};
  // Yaw 90 deg at (5, 5): sensor x maps to map +y.
  engine_.Rasterize(c, Pose(5.0, 5.0, M_PI / 2), &grid);
  engine_.Finalize(&grid);
  const int64_t two = grid.CellIndex(4.97, 6.05);  // map (5 - y, 5 + x)
  const int64_t one = grid.CellIndex(5.0, 8.0);
  ASSERT_GE(two, 0);
  EXPECT_EQ(grid.count()[two], 2);
  EXPECT_NEAR(grid.WeightSum(two), 3.0, 1e-6);
  EXPECT_NEAR(grid.HeightGap(two), 0.8, 1e-3);
  EXPECT_NEAR(grid.zmax_q()[two] / Grid::kHeightScale, 1.5, 1e-3);  // sensor at z = 1 m
  EXPECT_GT(grid.value()[two], 0);
  EXPECT_EQ(grid.count()[one], 1);
  EXPECT_EQ(grid.value()[one], 0) << "a cell under T_cell points is free";
  EXPECT_EQ(grid.OccupiedCells(), 1);
}

TEST_P(Rasterize, RefusesBadInput) {
  Grid grid(GridGeometry::Centered(0.0, 0.0, 5.0, 0.1));
  WeightedCloud c;
  c.points = {{1.0f, std::nanf(""), 0.0f, 1.0f}};
  EXPECT_THROW(engine_.Rasterize(c, Pose(0, 0, 0), &grid), Error);
  c.points = {{1.0f, 1.0f, 0.0f, 1.0f}};
  Eigen::Isometry3d bad = Pose(0, 0, 0);
  bad.translation().x() = std::numeric_limits<double>::infinity();
  EXPECT_THROW(engine_.Rasterize(c, bad, &grid), Error);
  EXPECT_THROW(engine_.Rasterize(c, Pose(0, 0, 0), nullptr), Error);
  EXPECT_EQ(engine_.Rasterize(WeightedCloud{}, Pose(0, 0, 0), &grid).rasterized, 0);
}

INSTANTIATE_TEST_SUITE_P(Backends, Rasterize, ::testing::ValuesIn(testing::BackendKinds()),
                         [](const auto& info) { return info.param; });

}  // namespace
}  // namespace gridloc
