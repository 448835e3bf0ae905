// Copy of the cells two grids on one map lattice share (tiles into submaps), used by
// TiledMap::Extract and the map manager.
#pragma once

#include <cstdint>

#include "gridloc/grid.hpp"

namespace gridloc::internal {

// Copies accumulators and values of the cells `src` and `dst` have in common. (sx0, sy0) and
// (dx0, dy0) are the lattice cells (whole cells from the map origin) of their cell (0, 0); both
// must have the map's resolution. When any cell is copied, `dst` takes the content of `src` if it
// is poorer (a values-only tile makes the submap values-only). Returns the number of cells
// copied.
int64_t CopyOverlap(const Grid& src, int64_t sx0, int64_t sy0, Grid* dst, int64_t dx0, int64_t dy0);
// The same for the values only, into the row-major cell values `dst` of a grid of geometry `dg`.
int64_t CopyOverlapValues(const Grid& src, int64_t sx0, int64_t sy0, const GridGeometry& dg,
                          uint8_t* dst, int64_t dx0, int64_t dy0);

// The same for the weight sums (Grid::WeightSum, as floats); `src` must hold accumulators.
int64_t CopyOverlapWeightSums(const Grid& src, int64_t sx0, int64_t sy0, const GridGeometry& dg,
                              float* dst, int64_t dx0, int64_t dy0);

// The number of cells the rectangles [ax0, ax0 + aw) x [ay0, ay0 + ah) and
// [bx0, bx0 + bw) x [by0, by0 + bh) (lattice cells) have in common.
int64_t OverlapCells(int64_t ax0, int64_t ay0, int64_t aw, int64_t ah, int64_t bx0, int64_t by0,
                     int64_t bw, int64_t bh);

}  // namespace gridloc::internal
