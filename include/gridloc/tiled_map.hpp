// A global grid map held as fixed-size square tiles on one cell lattice (Guo's tiled map
// storage): tile (tx, ty) covers cells [tx * tile_cells, (tx + 1) * tile_cells) from the
// georeferenced origin, in x and in y. Tiles exist only where something was mapped.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "gridloc/grid.hpp"

namespace gridloc {

// Where the map lies: the map-frame position of the corner of cell (0, 0) of tile (0, 0).
struct MapGeoreference {
  double origin_x = 0.0;  // metres, map frame
  double origin_y = 0.0;
  double resolution = 0.1;    // metres per cell
  int tile_cells = 1000;      // cells per tile side (1000 x 0.1 m = 100 m)
  std::string frame = "map";  // name of the map frame (e.g. "utm32n", "kitti-00")
};

struct TileKey {
  int32_t tx = 0, ty = 0;
  bool operator<(const TileKey& o) const { return tx != o.tx ? tx < o.tx : ty < o.ty; }
  bool operator==(const TileKey& o) const { return tx == o.tx && ty == o.ty; }
};

class TiledMap {
 public:
  TiledMap() = default;
  // Throws Error(kInvalidArgument) for a non-positive resolution or tile size.
  TiledMap(const MapGeoreference& georef, const GridOptions& options);

  const MapGeoreference& georef() const { return georef_; }
  const GridOptions& options() const { return options_; }
  double tile_size_m() const { return georef_.resolution * georef_.tile_cells; }

  // The geometry of a tile on the map lattice.
  GridGeometry TileGeometry(const TileKey& key) const;
  // The tile holding a map-frame point.
  TileKey TileAt(double x, double y) const;
  // Every tile overlapping the rectangle [x0, x1] x [y0, y1] (map frame), existing or not.
  std::vector<TileKey> TilesOverlapping(double x0, double y0, double x1, double y1) const;

  // The tile, created empty when missing.
  Grid& Tile(const TileKey& key);
  // The tile, or nullptr when it does not exist.
  const Grid* FindTile(const TileKey& key) const;
  Grid* FindTile(const TileKey& key);
  std::vector<TileKey> Keys() const;
  size_t tile_count() const { return tiles_.size(); }
  // Adds a tile (replacing one with the same key); its geometry must be TileGeometry(key) and its
  // options the map's, else Error(kInvalidArgument).
  void PutTile(const TileKey& key, Grid tile);
  // Removes a tile (e.g. one a builder created that stayed empty); false when it did not exist.
  bool RemoveTile(const TileKey& key);

  // The cells of `region` copied from the tiles as one contiguous grid (accumulators and values;
  // cells of missing tiles are empty). `region` must lie on the map lattice (same resolution,
  // origin offset a whole number of cells), else Error(kInvalidArgument).
  Grid Extract(const GridGeometry& region) const;
  // The lattice-aligned region of `resolution` cells covering [x0, x1] x [y0, y1].
  GridGeometry AlignedRegion(double x0, double y0, double x1, double y1) const;

 private:
  MapGeoreference georef_;
  GridOptions options_;
  std::map<TileKey, Grid> tiles_;
};

}  // namespace gridloc
