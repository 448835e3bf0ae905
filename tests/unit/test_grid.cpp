// Grid geometry, merge and the cell-value function f; beam tables.
#include <gtest/gtest.h>

#include <random>

#include "common/rasterize.h"
#include "gridloc/gridloc.hpp"

namespace gridloc {
namespace {

TEST(BeamTable, ShippedTablesHaveTheSensorsLayout) {
  const BeamTable v = BeamTable::Vlp16();
  ASSERT_EQ(v.size(), 16);
  EXPECT_FLOAT_EQ(v.elevation_deg.front(), -15.0f);
  EXPECT_FLOAT_EQ(v.elevation_deg.back(), 15.0f);
  const BeamTable h = BeamTable::Hdl64e();
  ASSERT_EQ(h.size(), 64);
  EXPECT_NEAR(h.elevation_deg.front(), 2.0f, 1e-4);
  EXPECT_NEAR(h.elevation_deg[31], -8.33f, 1e-4);
  EXPECT_NEAR(h.elevation_deg.back(), -24.33f, 1e-4);
  for (int r = 1; r < 64; ++r) EXPECT_LT(h.elevation_deg[r], h.elevation_deg[r - 1]) << r;
  EXPECT_THROW(BeamTable::ByName("hdl32"), Error);
}

TEST(GridGeometry, CenteredCoversTheSquare) {
  const GridGeometry g = GridGeometry::Centered(10.0, -5.0, 20.0, 0.1);
  EXPECT_EQ(g.width, 400);
  EXPECT_EQ(g.height, 400);
  Grid grid(g);
  EXPECT_EQ(grid.CellIndex(10.0 - 20.0, -5.0 - 20.0), 0);
  EXPECT_EQ(grid.CellIndex(10.0 + 19.99, -5.0 + 19.99), g.cells() - 1);
  EXPECT_EQ(grid.CellIndex(10.0 + 20.01, -5.0), -1);
  EXPECT_EQ(grid.CellIndex(10.0, -5.0 - 20.01), -1);
}

TEST(Grid, RejectsBadGeometryAndOptions) {
  GridGeometry g;
  g.width = 0;
  g.height = 10;
  EXPECT_THROW(Grid{g}, Error);
  g.width = 10;
  g.resolution = -1.0;
  EXPECT_THROW(Grid{g}, Error);
  g.resolution = 0.1;
  GridOptions o;
  o.min_points = 0;
  EXPECT_THROW(Grid(g, o), Error);
  g.width = g.height = 100000;
  EXPECT_THROW(Grid{g}, Error);
}

TEST(Grid, MergeIsMaxOfMaxMinOfMinSumOfSums) {
  const GridGeometry g = GridGeometry::Centered(0, 0, 1.0, 0.5);
  Grid a(g), b(g);
  a.count()[0] = 2;
  a.weight_q()[0] = 100;
  a.zmax_q()[0] = 50;
  a.zmin_q()[0] = -10;
  b.count()[0] = 3;
  b.weight_q()[0] = 7;
  b.zmax_q()[0] = 40;
  b.zmin_q()[0] = -20;
  a.Merge(b);
  EXPECT_EQ(a.count()[0], 5);
  EXPECT_EQ(a.weight_q()[0], 107);
  EXPECT_EQ(a.zmax_q()[0], 50);
  EXPECT_EQ(a.zmin_q()[0], -20);
  EXPECT_EQ(a.count()[1], 0);
  Grid other(GridGeometry::Centered(0, 0, 2.0, 0.5));
  EXPECT_THROW(a.Merge(other), Error);
}

// f must be monotone in height gap and in weight sum, free below T_cell, and in 1..255 otherwise.
TEST(CellValue, MonotoneInBothArgumentsAndFreeBelowThreshold) {
  GlFinalizeParams p{};
  p.gap_per_m = 65536;
  p.knee = 65536;
  p.min_points = 3;
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> gap(0, 4096 * 30);
  std::uniform_int_distribution<int64_t> w(0, int64_t{65536} * 500);
  for (int t = 0; t < 20000; ++t) {
    const int g0 = gap(rng), g1 = g0 + gap(rng) / 10;
    const int64_t w0 = w(rng), w1 = w0 + w(rng) / 10;
    const unsigned m00 = gl_cell_value(&p, 5, w0, g0, 0);
    EXPECT_GE(m00, 1u);
    EXPECT_LE(m00, 255u);
    EXPECT_LE(m00, gl_cell_value(&p, 5, w0, g1, 0));
    EXPECT_LE(m00, gl_cell_value(&p, 5, w1, g0, 0));
  }
  EXPECT_EQ(gl_cell_value(&p, 2, 65536 * 100, 4096 * 10, 0), 0u);
  EXPECT_EQ(gl_cell_value(&p, 0, 0, GL_ZMAX_EMPTY, GL_ZMIN_EMPTY), 0u);
  // A facade cell (3 m gap, weight 20) is near saturation, a low curb cell (0.15 m, 0.5) is not.
  EXPECT_GT(gl_cell_value(&p, 20, 65536 * 20, 4096 * 3, 0), 240u);
  const unsigned curb = gl_cell_value(&p, 4, 65536 / 2, 4096 * 15 / 100, 0);
  EXPECT_GT(curb, 40u);
  EXPECT_LT(curb, 160u);
}

TEST(Grid, FixedPointScalesMatchTheKernels) {
  EXPECT_EQ(Grid::kHeightScale, static_cast<double>(GL_HEIGHT_SCALE));
  EXPECT_EQ(Grid::kWeightScale, static_cast<double>(GL_WEIGHT_SCALE));
}

}  // namespace
}  // namespace gridloc
