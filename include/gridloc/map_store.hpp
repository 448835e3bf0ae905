// gridloc::MapStore: a TiledMap on disk as a folder (one checksummed index file, one
// zlib-compressed file per tile); the byte layout is docs/MAP_FORMAT.md.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "gridloc/grid.hpp"
#include "gridloc/tiled_map.hpp"

namespace gridloc {

// What the index says about one tile file.
struct TileRecord {
  TileKey key;
  std::string file;           // name inside the map folder (no directories)
  uint64_t raw_bytes = 0;     // decoded payload (sparse mask + planes), bytes
  uint64_t stored_bytes = 0;  // whole tile file on disk (header + compressed payload), bytes
  // Cells the tile stores: in a full map those not in the empty state of Grid::Clear, in a
  // values-only map those with M > 0.
  uint64_t nonempty_cells = 0;
  uint32_t crc32 = 0;  // CRC-32 (zlib) of the whole tile file
};

// Sizes on disk. The mapped area counts the tiles that exist (tile_count x tile_size^2); the
// bounding box is the smallest rectangle of whole tiles holding them all (what Guo Table I
// calls "map area").
struct MapSizeStats {
  size_t tiles = 0;
  uint64_t index_bytes = 0;
  uint64_t tile_bytes = 0;   // sum of the tile files
  uint64_t total_bytes = 0;  // index + tiles
  uint64_t raw_bytes = 0;    // sum of the decoded payloads
  uint64_t nonempty_cells = 0;
  uint64_t min_tile_bytes = 0, max_tile_bytes = 0;
  double mean_tile_bytes = 0.0;
  double mapped_area_km2 = 0.0;
  double bounding_box_km2 = 0.0;
  double bytes_per_km2 = 0.0;       // total_bytes / mapped_area_km2 (0 without tiles)
  double bytes_per_km2_bbox = 0.0;  // total_bytes / bounding_box_km2
};

// Bytes per km^2 of `tiles` tiles of the georeference's tile size (0 for no tiles).
double BytesPerKm2(uint64_t bytes, size_t tiles, const MapGeoreference& georef);

struct MapWriteOptions {
  int zlib_level = 9;  // 0 (store) .. 9 (smallest); tiles are written once, read many times
  // A map for vehicles: every tile stores only the cell values M of its cells with M > 0 (and,
  // with height_gaps, their height gaps quantized to 8 bits), not the accumulators; 5 to 10 times
  // smaller than a full map (docs/MAP_FORMAT.md). It reads back as values-only grids
  // (GridContent): exact values for matching, but no longer mergeable, extensible or
  // re-finalizable, so keep the full map the vehicle map was made from.
  bool values_only = false;
  // With values_only: also store each occupied cell's height gap (to 1/64 m below 2 m, to 1/4 m
  // up to 33.75 m; about 50 % more bytes). A full map always holds the exact gaps.
  bool height_gaps = true;
};

// An opened map folder. Opening reads and validates the index only; tiles are read on request.
// A MapStore is immutable after Open: LoadTile and the accessors may be called from several
// threads at once.
class MapStore {
 public:
  static constexpr const char* kIndexFile = "index.glm";
  static constexpr uint32_t kFormatVersion = 1;  // of both the index and the tile files

  // Writes `map` into the folder `dir` (created when missing) and returns the sizes written.
  // Tiles are written first (each to a temporary name, then renamed), the index last, so a
  // reader sees the old map or the new one, never a mix; the previous map's tile files are
  // removed after the new index is in place. Throws Error(kIo) when `dir` exists but is a file
  // or a non-empty folder without a map index (it is never overwritten), or when writing fails
  // (the files written so far are removed). Every tile of `map` is written, empty ones too.
  // A map is never written as holding more than its tiles do: Error(kInvalidArgument), before
  // anything is written, for a values-only tile (Grid::values_only()) in a full write, and for a
  // tile without gaps (GridContent::kValues) in a values-only write with height_gaps.
  static MapSizeStats Write(const TiledMap& map, const std::string& dir,
                            const MapWriteOptions& options = {});

  // Reads and validates the index of the map folder `dir`. Throws Error(kIo) naming the index
  // file when it is missing, has the wrong magic or an unsupported version, is truncated, fails
  // its checksum, or is inconsistent (unknown flags, bad georeference or options, duplicate keys
  // or names, invalid file names, trailing bytes).
  static MapStore Open(const std::string& dir);

  MapStore() = default;

  const std::string& dir() const { return dir_; }
  const MapGeoreference& georef() const { return georef_; }
  const GridOptions& options() const { return options_; }
  // Incremented by every Write into the same folder (1 for a new folder).
  uint64_t generation() const { return generation_; }
  // What the tiles hold, as the index records it: kAccumulators for a full map, kValuesAndGaps
  // or kValues for a map written with MapWriteOptions::values_only. LoadTile returns grids of
  // this content.
  GridContent content() const { return content_; }
  bool values_only() const { return content_ != GridContent::kAccumulators; }
  // Whether the occupied cells' height gaps are stored (exactly in a full map, to 8 bits in a
  // values-only one).
  bool has_height_gaps() const { return content_ != GridContent::kValues; }

  // The keys of the tiles in the index, sorted (TileKey::operator<).
  std::vector<TileKey> Keys() const;
  size_t tile_count() const { return tiles_.size(); }
  bool Contains(const TileKey& key) const { return Find(key) != nullptr; }
  // The index record of a tile, or nullptr when the tile was never mapped.
  const TileRecord* Find(const TileKey& key) const;
  const std::vector<TileRecord>& records() const { return tiles_; }
  // Path of a tile's file (Error(kInvalidArgument) for a key not in the index).
  std::string TilePath(const TileKey& key) const;

  // Reads, verifies and decodes one tile; the result has geometry TiledMap::TileGeometry(key),
  // the map's GridOptions and content(). Throws Error(kInvalidArgument) for a key not in the index
  // and Error(kIo) naming the tile file when it is missing, truncated, of the wrong size, fails a
  // checksum or does not decode to exactly one tile: never a partly filled grid.
  Grid LoadTile(const TileKey& key) const;
  // Every tile, as a TiledMap (Error(kIo) as LoadTile on the first tile that fails).
  TiledMap ReadAll() const;
  // A TiledMap with this map's georeference and options and no tiles (the lattice helpers).
  TiledMap EmptyMap() const { return TiledMap(georef_, options_); }

  // Sizes on disk as the index records them (the index file size measured at Open).
  MapSizeStats SizeStats() const;

 private:
  std::string dir_;
  MapGeoreference georef_;
  GridOptions options_;
  uint64_t generation_ = 0;
  GridContent content_ = GridContent::kAccumulators;
  uint64_t index_bytes_ = 0;
  std::vector<TileRecord> tiles_;  // sorted by key
};

}  // namespace gridloc
