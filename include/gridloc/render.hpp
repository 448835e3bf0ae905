// PNG rendering of grids (cell value M as grey level, like Guo Fig. 4b), optionally with
// trajectories drawn over them.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "gridloc/grid.hpp"
#include "gridloc/trajectory.hpp"

namespace gridloc {

struct TrajectoryOverlay {
  const Trajectory* trajectory = nullptr;
  uint8_t r = 255, g = 0, b = 0;  // line colour
  int thickness = 2;              // pixels
};

struct RenderOptions {
  // Longest image side in pixels: larger grids are reduced by an integer factor, each pixel
  // showing the maximum of its cells so that thin facades and curbs stay visible.
  int max_pixels = 8000;
};

class MapStore;

struct MapRenderStats {
  int tiles_drawn = 0;
  int tiles_failed = 0;               // missing or corrupt tile files (left blank)
  std::vector<std::string> failures;  // their errors
};

// Writes the grid's values as a PNG, north (+y) up, occupied cells dark on white, with the
// overlays drawn in their colours. Throws Error(kIo) when the file cannot be written.
void WriteGridPng(const Grid& grid, const std::string& path,
                  const std::vector<TrajectoryOverlay>& overlays = {},
                  const RenderOptions& options = {});

// The same for `region` (on the map's lattice) of a stored tiled map, loading one tile at a time;
// tiles that fail to load are left blank and reported.
MapRenderStats WriteMapPng(const MapStore& store, const GridGeometry& region,
                           const std::string& path,
                           const std::vector<TrajectoryOverlay>& overlays = {},
                           const RenderOptions& options = {});

}  // namespace gridloc
