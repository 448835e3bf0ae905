// Host work around the rasterization kernels, shared by the Engine, the tests and the benchmarks:
// the parameter blocks and the window of grid cells a cloud can touch.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>

#include "common/rasterize.h"
#include "gridloc/grid.hpp"

namespace gridloc::internal {

// A rectangle of grid cells [x0, x0 + w) x [y0, y0 + h); empty when w or h is 0.
struct GridWindow {
  int x0 = 0, y0 = 0, w = 0, h = 0;
  bool empty() const { return w <= 0 || h <= 0; }
  static GridWindow Full(const GridGeometry& g) { return {0, 0, g.width, g.height}; }
};

// GlRasterParams for `num_points` points in the sensor frame placed by T_map_sensor: the pose is
// shifted to the grid origin in double precision, so the kernel's floats stay small.
GlRasterParams MakeRasterParams(const GridGeometry& grid, const Eigen::Isometry3d& T_map_sensor,
                                int64_t num_points);
// The same for a grid that is one tile of a lattice: the transform goes to the lattice frame
// (origin `frame_x`, `frame_y`: the corner of lattice cell (0,0)), shifted only by whole tiles
// near the sensor, so that all tiles compute identical cells and share every point exactly.
// `tile_cells` is the lattice's tile size; the grid's origin must lie on the lattice.
GlRasterParams MakeLatticeRasterParams(const GridGeometry& grid, double frame_x, double frame_y,
                                       int tile_cells, const Eigen::Isometry3d& T_map_sensor,
                                       int64_t num_points);

// The cells that points (4 floats each, sensor frame) can reach under `params`: the transformed
// bounding box of the points, one cell of margin for float rounding, clipped to the grid. Every
// point the kernel puts in a cell lies inside it, so only this window needs to move to and
// from a device.
GridWindow PointsWindow(const GlRasterParams& params, const float* points4, int64_t num_points);

// GlFinalizeParams from the grid's options (f of Guo Algorithm 1, see GridOptions).
GlFinalizeParams MakeFinalizeParams(const Grid& grid);

}  // namespace gridloc::internal
