// Host work around the rasterization kernels.
#include "host/raster_prep.hpp"

#include <algorithm>
#include <cmath>

namespace gridloc::internal {

namespace {

GlRasterParams FrameParams(const GridGeometry& g, double frame_x, double frame_y, int cell_x0,
                           int cell_y0, const Eigen::Isometry3d& T_map_sensor, int64_t num_points) {
  Eigen::Isometry3d T_frame_sensor = T_map_sensor;
  T_frame_sensor.translation() -= Eigen::Vector3d(frame_x, frame_y, 0.0);
  GlRasterParams p{};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) p.t[4 * r + c] = static_cast<float>(T_frame_sensor.matrix()(r, c));
  p.inv_resolution = static_cast<float>(1.0 / g.resolution);
  p.width = g.width;
  p.height = g.height;
  p.num_points = static_cast<gl_int>(num_points);
  p.cell_x0 = cell_x0;
  p.cell_y0 = cell_y0;
  return p;
}

}  // namespace

GlRasterParams MakeRasterParams(const GridGeometry& g, const Eigen::Isometry3d& T_map_sensor,
                                int64_t num_points) {
  return FrameParams(g, g.origin_x, g.origin_y, 0, 0, T_map_sensor, num_points);
}

GlRasterParams MakeLatticeRasterParams(const GridGeometry& g, double frame_x, double frame_y,
                                       int tile_cells, const Eigen::Isometry3d& T_map_sensor,
                                       int64_t num_points) {
  // The frame: the lattice origin moved by whole tiles to the tile under the sensor, so the
  // kernel's floats stay small however large the map is.
  const double tile_m = tile_cells * g.resolution;
  const Eigen::Vector3d s = T_map_sensor.translation();
  const double tx = std::floor((s.x() - frame_x) / tile_m),
               ty = std::floor((s.y() - frame_y) / tile_m);
  const double fx = frame_x + tx * tile_m, fy = frame_y + ty * tile_m;
  const int x0 = static_cast<int>(std::lround((g.origin_x - fx) / g.resolution));
  const int y0 = static_cast<int>(std::lround((g.origin_y - fy) / g.resolution));
  return FrameParams(g, fx, fy, x0, y0, T_map_sensor, num_points);
}

GridWindow PointsWindow(const GlRasterParams& p, const float* points4, int64_t n) {
  float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
  for (int64_t i = 0; i < n; ++i) {
    if (!(points4[4 * i + 3] > 0.0f)) continue;
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], points4[4 * i + k]);
      hi[k] = std::max(hi[k], points4[4 * i + k]);
    }
  }
  if (!(lo[0] <= hi[0])) return {};
  double cell_lo[2] = {INFINITY, INFINITY}, cell_hi[2] = {-INFINITY, -INFINITY};
  for (int corner = 0; corner < 8; ++corner) {
    const double v[3] = {corner & 1 ? hi[0] : lo[0], corner & 2 ? hi[1] : lo[1],
                         corner & 4 ? hi[2] : lo[2]};
    for (int r = 0; r < 2; ++r) {
      const double g =
          (p.t[4 * r] * v[0] + p.t[4 * r + 1] * v[1] + p.t[4 * r + 2] * v[2] + p.t[4 * r + 3]) *
              static_cast<double>(p.inv_resolution) -
          (r == 0 ? p.cell_x0 : p.cell_y0);
      cell_lo[r] = std::min(cell_lo[r], g);
      cell_hi[r] = std::max(cell_hi[r], g);
    }
  }
  const int size[2] = {p.width, p.height};
  int a[2], b[2];
  for (int r = 0; r < 2; ++r) {
    a[r] = static_cast<int>(
        std::clamp(std::floor(cell_lo[r]) - 1.0, 0.0, static_cast<double>(size[r])));
    b[r] = static_cast<int>(
        std::clamp(std::floor(cell_hi[r]) + 2.0, 0.0, static_cast<double>(size[r])));
  }
  return {a[0], a[1], std::max(0, b[0] - a[0]), std::max(0, b[1] - a[1])};
}

GlFinalizeParams MakeFinalizeParams(const Grid& grid) {
  const GridOptions& o = grid.options();
  GlFinalizeParams p{};
  p.gap_per_m = static_cast<gl_long>(std::llround(Grid::kWeightScale / o.gap_unit));
  p.knee = std::max<gl_long>(1, static_cast<gl_long>(std::llround(o.knee * Grid::kWeightScale)));
  p.min_points = o.min_points;
  p.num_cells = static_cast<gl_int>(grid.cells());
  return p;
}

}  // namespace gridloc::internal
