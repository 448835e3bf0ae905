// gridloc::TiledMap: square tiles on one cell lattice anchored at the georeferenced origin, and
// the copy of lattice-aligned regions across tile borders (Guo's tiled map storage).
#include "gridloc/tiled_map.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <utility>

#include "gridloc/error.hpp"
#include "host/lattice_copy.hpp"

namespace gridloc {
namespace {

// Largest |cell index| along one axis we accept, so that tile indices fit int32 and products
// stay far from int64 overflow.
constexpr double kMaxCellIndex = 4.0e15;
// How far (in cells) a region origin may sit off the lattice and still count as on it.
constexpr double kLatticeTolerance = 1e-6;

int64_t FloorDiv(int64_t a, int64_t b) {
  const int64_t q = a / b;
  return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}

// The lattice cell holding map-frame coordinate `v` along one axis.
int64_t CellOf(double v, double origin, double resolution, const char* what) {
  const double f = std::floor((v - origin) / resolution);
  if (!std::isfinite(f) || std::fabs(f) > kMaxCellIndex)
    throw Error(ErrorCode::kInvalidArgument,
                std::string("tiled map: ") + what + " is not finite or far outside the lattice");
  return static_cast<int64_t>(f);
}

int32_t TileIndexOf(int64_t cell, int tile_cells) {
  const int64_t t = FloorDiv(cell, tile_cells);
  if (t < std::numeric_limits<int32_t>::min() || t > std::numeric_limits<int32_t>::max())
    throw Error(ErrorCode::kInvalidArgument, "tiled map: tile index outside int32");
  return static_cast<int32_t>(t);
}

bool SameOptions(const GridOptions& a, const GridOptions& b) {
  return a.min_points == b.min_points && a.gap_unit == b.gap_unit && a.knee == b.knee;
}

std::string KeyName(const TileKey& key) {
  return "(" + std::to_string(key.tx) + ", " + std::to_string(key.ty) + ")";
}

}  // namespace

TiledMap::TiledMap(const MapGeoreference& georef, const GridOptions& options)
    : georef_(georef), options_(options) {
  if (!(georef.resolution > 0.0) || !std::isfinite(georef.resolution))
    throw Error(ErrorCode::kInvalidArgument, "tiled map: resolution must be finite and > 0");
  if (georef.tile_cells <= 0)
    throw Error(ErrorCode::kInvalidArgument, "tiled map: tile_cells must be > 0");
  if (static_cast<int64_t>(georef.tile_cells) * georef.tile_cells > (int64_t{1} << 31) - 1)
    throw Error(ErrorCode::kInvalidArgument, "tiled map: a tile of more than 2^31 cells");
  if (!std::isfinite(georef.origin_x) || !std::isfinite(georef.origin_y))
    throw Error(ErrorCode::kInvalidArgument, "tiled map: non-finite origin");
  if (options.min_points < 1 || !(options.gap_unit > 0.0) || !(options.knee > 0.0))
    throw Error(ErrorCode::kInvalidArgument,
                "tiled map: need min_points >= 1, gap_unit > 0, knee > 0");
}

GridGeometry TiledMap::TileGeometry(const TileKey& key) const {
  GridGeometry g;
  g.resolution = georef_.resolution;
  g.width = g.height = georef_.tile_cells;
  // Whole-cell offsets from the origin, so every tile lies on the same lattice.
  g.origin_x = georef_.origin_x +
               static_cast<double>(int64_t{key.tx} * georef_.tile_cells) * georef_.resolution;
  g.origin_y = georef_.origin_y +
               static_cast<double>(int64_t{key.ty} * georef_.tile_cells) * georef_.resolution;
  return g;
}

TileKey TiledMap::TileAt(double x, double y) const {
  TileKey k;
  k.tx = TileIndexOf(CellOf(x, georef_.origin_x, georef_.resolution, "x"), georef_.tile_cells);
  k.ty = TileIndexOf(CellOf(y, georef_.origin_y, georef_.resolution, "y"), georef_.tile_cells);
  return k;
}

std::vector<TileKey> TiledMap::TilesOverlapping(double x0, double y0, double x1, double y1) const {
  if (!(x0 <= x1) || !(y0 <= y1))
    throw Error(ErrorCode::kInvalidArgument, "tiled map: rectangle needs x0 <= x1 and y0 <= y1");
  const TileKey lo = TileAt(x0, y0);
  const TileKey hi = TileAt(x1, y1);
  const int64_t nx = int64_t{hi.tx} - lo.tx + 1, ny = int64_t{hi.ty} - lo.ty + 1;
  if (nx * ny > (int64_t{1} << 24))
    throw Error(ErrorCode::kInvalidArgument, "tiled map: rectangle spans more than 2^24 tiles");
  std::vector<TileKey> keys;
  keys.reserve(static_cast<size_t>(nx * ny));
  for (int64_t tx = lo.tx; tx <= hi.tx; ++tx)
    for (int64_t ty = lo.ty; ty <= hi.ty; ++ty)
      keys.push_back(TileKey{static_cast<int32_t>(tx), static_cast<int32_t>(ty)});
  return keys;
}

Grid& TiledMap::Tile(const TileKey& key) {
  auto it = tiles_.find(key);
  if (it == tiles_.end()) it = tiles_.emplace(key, Grid(TileGeometry(key), options_)).first;
  return it->second;
}

const Grid* TiledMap::FindTile(const TileKey& key) const {
  const auto it = tiles_.find(key);
  return it == tiles_.end() ? nullptr : &it->second;
}

Grid* TiledMap::FindTile(const TileKey& key) {
  const auto it = tiles_.find(key);
  return it == tiles_.end() ? nullptr : &it->second;
}

std::vector<TileKey> TiledMap::Keys() const {
  std::vector<TileKey> keys;
  keys.reserve(tiles_.size());
  for (const auto& [key, tile] : tiles_) keys.push_back(key);
  return keys;
}

void TiledMap::PutTile(const TileKey& key, Grid tile) {
  const GridGeometry want = TileGeometry(key);
  const GridGeometry& got = tile.geometry();
  if (got != want)
    throw Error(ErrorCode::kInvalidArgument,
                "tiled map: tile " + KeyName(key) + " does not have the geometry of that tile");
  if (!SameOptions(tile.options(), options_))
    throw Error(ErrorCode::kInvalidArgument,
                "tiled map: tile " + KeyName(key) + " has other GridOptions than the map");
  const size_t n = static_cast<size_t>(want.cells());
  if (tile.count().size() != n || tile.weight_q().size() != n || tile.zmax_q().size() != n ||
      tile.zmin_q().size() != n || tile.value().size() != n)
    throw Error(ErrorCode::kInvalidArgument,
                "tiled map: tile " + KeyName(key) + " has arrays of the wrong size");
  tiles_.insert_or_assign(key, std::move(tile));
}

bool TiledMap::RemoveTile(const TileKey& key) { return tiles_.erase(key) > 0; }

Grid TiledMap::Extract(const GridGeometry& region) const {
  const double res = georef_.resolution;
  if (!(std::fabs(region.resolution - res) <= 1e-9 * res))
    throw Error(ErrorCode::kInvalidArgument,
                "tiled map: region resolution " + std::to_string(region.resolution) +
                    " m differs from the map's " + std::to_string(res) + " m");
  const double fx = (region.origin_x - georef_.origin_x) / res;
  const double fy = (region.origin_y - georef_.origin_y) / res;
  if (!std::isfinite(fx) || !std::isfinite(fy) || std::fabs(fx) > kMaxCellIndex ||
      std::fabs(fy) > kMaxCellIndex)
    throw Error(ErrorCode::kInvalidArgument, "tiled map: region origin not finite or too far");
  const double rx = std::round(fx), ry = std::round(fy);
  if (std::fabs(fx - rx) > kLatticeTolerance || std::fabs(fy - ry) > kLatticeTolerance)
    throw Error(ErrorCode::kInvalidArgument,
                "tiled map: region origin is not on the map lattice (offset a fraction of a cell)");
  Grid out(region, options_);  // checks width, height
  const int64_t cx0 = static_cast<int64_t>(rx), cy0 = static_cast<int64_t>(ry);
  const int64_t w = region.width, h = region.height;
  const int64_t tc = georef_.tile_cells;
  const int64_t tx0 = FloorDiv(cx0, tc), tx1 = FloorDiv(cx0 + w - 1, tc);
  const int64_t ty0 = FloorDiv(cy0, tc), ty1 = FloorDiv(cy0 + h - 1, tc);
  if (std::min(tx0, ty0) < std::numeric_limits<int32_t>::min() ||
      std::max(tx1, ty1) > std::numeric_limits<int32_t>::max())
    throw Error(ErrorCode::kInvalidArgument, "tiled map: region outside the tile index range");

  auto copy_tile = [&](int64_t tx, int64_t ty, const Grid& tile) {
    internal::CopyOverlap(tile, tx * tc, ty * tc, &out, cx0, cy0);
  };

  const int64_t span = (tx1 - tx0 + 1) * (ty1 - ty0 + 1);
  if (span <= static_cast<int64_t>(tiles_.size())) {
    for (int64_t tx = tx0; tx <= tx1; ++tx)
      for (int64_t ty = ty0; ty <= ty1; ++ty) {
        const auto it = tiles_.find(TileKey{static_cast<int32_t>(tx), static_cast<int32_t>(ty)});
        if (it != tiles_.end()) copy_tile(tx, ty, it->second);
      }
  } else {
    // A region wider than the map itself: walk the tiles that exist instead.
    for (const auto& [key, tile] : tiles_)
      if (key.tx >= tx0 && key.tx <= tx1 && key.ty >= ty0 && key.ty <= ty1)
        copy_tile(key.tx, key.ty, tile);
  }
  return out;
}

GridGeometry TiledMap::AlignedRegion(double x0, double y0, double x1, double y1) const {
  if (!(x0 <= x1) || !(y0 <= y1))
    throw Error(ErrorCode::kInvalidArgument, "tiled map: region needs x0 <= x1 and y0 <= y1");
  const double res = georef_.resolution;
  // Outward to whole cells: from the cell holding (x0, y0) to the cell holding (x1, y1).
  const int64_t cx0 = CellOf(x0, georef_.origin_x, res, "x0");
  const int64_t cy0 = CellOf(y0, georef_.origin_y, res, "y0");
  const int64_t cx1 = CellOf(x1, georef_.origin_x, res, "x1");
  const int64_t cy1 = CellOf(y1, georef_.origin_y, res, "y1");
  const int64_t w = cx1 - cx0 + 1, h = cy1 - cy0 + 1;
  if (w > std::numeric_limits<int>::max() || h > std::numeric_limits<int>::max())
    throw Error(ErrorCode::kInvalidArgument, "tiled map: region too large");
  GridGeometry g;
  g.resolution = res;
  g.origin_x = georef_.origin_x + static_cast<double>(cx0) * res;
  g.origin_y = georef_.origin_y + static_cast<double>(cy0) * res;
  g.width = static_cast<int>(w);
  g.height = static_cast<int>(h);
  return g;
}

namespace internal {

int64_t OverlapCells(int64_t ax0, int64_t ay0, int64_t aw, int64_t ah, int64_t bx0, int64_t by0,
                     int64_t bw, int64_t bh) {
  const int64_t w = std::min(ax0 + aw, bx0 + bw) - std::max(ax0, bx0);
  const int64_t h = std::min(ay0 + ah, by0 + bh) - std::max(ay0, by0);
  return w > 0 && h > 0 ? w * h : 0;
}

namespace {

// Calls run(source index, destination index, cells) for each row of the cells a grid with
// (sx0, sy0, sw, sh) and one with (dx0, dy0, dw, dh) share; returns their number.
template <typename Run>
int64_t ForOverlapRows(int64_t sx0, int64_t sy0, int64_t sw, int64_t sh, int64_t dx0, int64_t dy0,
                       int64_t dw, int64_t dh, Run&& run) {
  const int64_t ax = std::max(sx0, dx0), bx = std::min(sx0 + sw, dx0 + dw);
  const int64_t ay = std::max(sy0, dy0), by = std::min(sy0 + sh, dy0 + dh);
  if (ax >= bx || ay >= by) return 0;
  for (int64_t cy = ay; cy < by; ++cy)
    run(static_cast<size_t>((cy - sy0) * sw + (ax - sx0)),
        static_cast<size_t>((cy - dy0) * dw + (ax - dx0)), static_cast<size_t>(bx - ax));
  return (bx - ax) * (by - ay);
}

}  // namespace

int64_t CopyOverlap(const Grid& src, int64_t sx0, int64_t sy0, Grid* dst, int64_t dx0,
                    int64_t dy0) {
  const int64_t n = ForOverlapRows(
      sx0, sy0, src.geometry().width, src.geometry().height, dx0, dy0, dst->geometry().width,
      dst->geometry().height, [&](size_t s, size_t d, size_t run) {
        std::memcpy(&dst->count()[d], &src.count()[s], run * sizeof(int32_t));
        std::memcpy(&dst->weight_q()[d], &src.weight_q()[s], run * sizeof(int64_t));
        std::memcpy(&dst->zmax_q()[d], &src.zmax_q()[s], run * sizeof(int32_t));
        std::memcpy(&dst->zmin_q()[d], &src.zmin_q()[s], run * sizeof(int32_t));
        std::memcpy(&dst->value()[d], &src.value()[s], run * sizeof(uint8_t));
      });
  // The destination holds what the poorer of the two holds (GridContent runs from more to less).
  if (n > 0 && src.content() > dst->content()) dst->set_content(src.content());
  return n;
}

int64_t CopyOverlapValues(const Grid& src, int64_t sx0, int64_t sy0, const GridGeometry& dg,
                          uint8_t* dst, int64_t dx0, int64_t dy0) {
  return ForOverlapRows(
      sx0, sy0, src.geometry().width, src.geometry().height, dx0, dy0, dg.width, dg.height,
      [&](size_t s, size_t d, size_t run) { std::memcpy(dst + d, &src.value()[s], run); });
}

int64_t CopyOverlapWeightSums(const Grid& src, int64_t sx0, int64_t sy0, const GridGeometry& dg,
                              float* dst, int64_t dx0, int64_t dy0) {
  const int64_t* w = src.weight_q().data();
  return ForOverlapRows(sx0, sy0, src.geometry().width, src.geometry().height, dx0, dy0, dg.width,
                        dg.height, [&](size_t s, size_t d, size_t run) {
                          for (size_t k = 0; k < run; ++k)
                            dst[d + k] = static_cast<float>(w[s + k] / Grid::kWeightScale);
                        });
}

}  // namespace internal
}  // namespace gridloc
