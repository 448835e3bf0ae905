// TiledMap lattice and Extract, the on-disk MapStore (bit-exact round trip, refused corrupt,
// truncated and foreign files), the MapManager (LRU, prefetch, submaps across tiles with
// degraded-tile reports), the sizes of realistic sparse maps, and values-only maps (exact values,
// corruption caught, lossy rewrites refused, several times smaller).
#include <gtest/gtest.h>
#include <zlib.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "common/rasterize.h"
#include "gridloc/engine.hpp"
#include "gridloc/error.hpp"
#include "gridloc/grid.hpp"
#include "gridloc/map_manager.hpp"
#include "gridloc/map_store.hpp"
#include "gridloc/tiled_map.hpp"
#include "host/raster_prep.hpp"
#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

namespace fs = std::filesystem;

// A fresh folder under the test temp dir, named after the running test.
std::string FreshDir(const std::string& tag = "") {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const fs::path p = fs::path(::testing::TempDir()) /
                     ("gridloc_" + std::string(info->test_suite_name()) + "_" + info->name() + tag);
  fs::remove_all(p);
  return p.string();
}

MapGeoreference SmallGeoref(int tile_cells = 32) {
  MapGeoreference g;
  g.origin_x = 1000.25;
  g.origin_y = -2000.5;
  g.resolution = 0.1;
  g.tile_cells = tile_cells;
  g.frame = "utm32n-test";
  return g;
}

GridOptions SomeOptions() {
  GridOptions o;
  o.min_points = 3;
  o.gap_unit = 0.5;
  o.knee = 2.0;
  return o;
}

// Random accumulators in about `share` of the cells (the rest stay empty), including the
// extremes and inconsistent cells (count 0 with a weight), so the round trip is tested on
// arbitrary bits, not only on what rasterization produces.
void FillRandom(Grid* g, std::mt19937* rng, double share) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::uniform_int_distribution<int32_t> any32(std::numeric_limits<int32_t>::min(),
                                               std::numeric_limits<int32_t>::max());
  std::uniform_int_distribution<int64_t> any64(std::numeric_limits<int64_t>::min(),
                                               std::numeric_limits<int64_t>::max());
  for (int64_t c = 0; c < g->cells(); ++c) {
    if (u(*rng) >= share) continue;
    if (u(*rng) < 0.05) {
      g->count()[c] = any32(*rng);
      g->weight_q()[c] = any64(*rng);
      g->zmax_q()[c] = any32(*rng);
      g->zmin_q()[c] = any32(*rng);
      g->value()[c] = static_cast<uint8_t>(any32(*rng));
      continue;
    }
    const int32_t n = 1 + static_cast<int32_t>(200 * u(*rng));
    g->count()[c] = n;
    g->weight_q()[c] = static_cast<int64_t>(n * 65536.0 * (0.1 + u(*rng)));
    g->zmax_q()[c] = static_cast<int32_t>(4096 * (-1.0 + 15.0 * u(*rng)));
    g->zmin_q()[c] = g->zmax_q()[c] - static_cast<int32_t>(4096 * 10.0 * u(*rng));
    g->value()[c] = static_cast<uint8_t>(1 + 254 * u(*rng));
  }
}

void ExpectSameGrid(const Grid& a, const Grid& b, const std::string& what = "") {
  ASSERT_EQ(a.geometry(), b.geometry()) << what;
  EXPECT_EQ(a.count(), b.count()) << what;
  EXPECT_EQ(a.weight_q(), b.weight_q()) << what;
  EXPECT_EQ(a.zmax_q(), b.zmax_q()) << what;
  EXPECT_EQ(a.zmin_q(), b.zmin_q()) << what;
  EXPECT_EQ(a.value(), b.value()) << what;
}

bool AllEmpty(const Grid& g) {
  for (int64_t c = 0; c < g.cells(); ++c)
    if (g.count()[c] != 0 || g.weight_q()[c] != 0 || g.zmax_q()[c] != GL_ZMAX_EMPTY ||
        g.zmin_q()[c] != GL_ZMIN_EMPTY || g.value()[c] != 0)
      return false;
  return true;
}

// The cells of `region` cut from `whole` (both on one lattice), by index arithmetic alone.
Grid Cut(const Grid& whole, const GridGeometry& region, const GridOptions& o) {
  Grid out(region, o);
  const double res = whole.geometry().resolution;
  const int64_t ox = std::llround((region.origin_x - whole.geometry().origin_x) / res);
  const int64_t oy = std::llround((region.origin_y - whole.geometry().origin_y) / res);
  for (int y = 0; y < region.height; ++y)
    for (int x = 0; x < region.width; ++x) {
      const int64_t sx = ox + x, sy = oy + y;
      if (sx < 0 || sy < 0 || sx >= whole.geometry().width || sy >= whole.geometry().height)
        continue;
      const size_t s = static_cast<size_t>(sy * whole.geometry().width + sx);
      const size_t d = static_cast<size_t>(y) * region.width + x;
      out.count()[d] = whole.count()[s];
      out.weight_q()[d] = whole.weight_q()[s];
      out.zmax_q()[d] = whole.zmax_q()[s];
      out.zmin_q()[d] = whole.zmin_q()[s];
      out.value()[d] = whole.value()[s];
    }
  return out;
}

// One random grid over tiles [tx0, tx0 + nx) x [ty0, ty0 + ny) on the lattice, and the same
// grid split into tiles with PutTile.
struct SplitMap {
  Grid whole;
  TiledMap map;
};

SplitMap MakeSplitMap(uint32_t seed, int tx0, int ty0, int nx, int ny, double share = 0.3) {
  SplitMap s{Grid(), TiledMap(SmallGeoref(), SomeOptions())};
  const int tc = s.map.georef().tile_cells;
  GridGeometry g = s.map.TileGeometry(TileKey{tx0, ty0});
  g.width = nx * tc;
  g.height = ny * tc;
  s.whole = Grid(g, SomeOptions());
  std::mt19937 rng(seed);
  FillRandom(&s.whole, &rng, share);
  const double res = g.resolution;
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j) {
      const TileKey key{tx0 + i, ty0 + j};
      const GridGeometry tg = s.map.TileGeometry(key);
      s.map.PutTile(key, Cut(s.whole, tg, SomeOptions()));
      EXPECT_NEAR(tg.origin_x, g.origin_x + i * tc * res, 1e-9);
    }
  return s;
}

std::vector<uint8_t> ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<uint8_t>(std::istreambuf_iterator<char>(in), {});
}

void WriteBytes(const std::string& path, const std::vector<uint8_t>& b) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}

// Runs `f`, expecting Error(kIo) whose message names `file`.
template <class F>
void ExpectIoErrorNaming(F f, const std::string& file, const std::string& what) {
  try {
    f();
    ADD_FAILURE() << what << ": no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kIo) << what << ": " << e.what();
    EXPECT_NE(std::string(e.what()).find(fs::path(file).filename().string()), std::string::npos)
        << what << ": message does not name " << file << ": " << e.what();
  }
}

// ---- TiledMap -------------------------------------------------------------------------------

TEST(TiledMap, TilesLieOnOneLatticeWithNegativeKeys) {
  const TiledMap map(SmallGeoref(), SomeOptions());
  const double t = map.tile_size_m();
  EXPECT_DOUBLE_EQ(t, 3.2);
  const MapGeoreference& g = map.georef();
  EXPECT_EQ(map.TileAt(g.origin_x + 0.01, g.origin_y + 0.01), (TileKey{0, 0}));
  EXPECT_EQ(map.TileAt(g.origin_x - 0.01, g.origin_y - 0.01), (TileKey{-1, -1}));
  EXPECT_EQ(map.TileAt(g.origin_x - t - 0.01, g.origin_y + 2 * t + 0.01), (TileKey{-2, 2}));
  const GridGeometry tg = map.TileGeometry(TileKey{-3, 5});
  EXPECT_EQ(tg.width, 32);
  EXPECT_EQ(tg.height, 32);
  EXPECT_NEAR(tg.origin_x, g.origin_x - 3 * t, 1e-9);
  EXPECT_NEAR(tg.origin_y, g.origin_y + 5 * t, 1e-9);
  // The centre of every tile maps back to it.
  for (int tx = -4; tx <= 4; ++tx)
    for (int ty = -4; ty <= 4; ++ty) {
      const GridGeometry q = map.TileGeometry(TileKey{tx, ty});
      EXPECT_EQ(map.TileAt(q.origin_x + 0.5 * t, q.origin_y + 0.5 * t), (TileKey{tx, ty}));
    }
  const auto keys = map.TilesOverlapping(g.origin_x - 0.5 * t, g.origin_y - 0.5 * t,
                                         g.origin_x + 1.5 * t, g.origin_y + 0.5 * t);
  EXPECT_EQ(keys.size(), 6u);  // tx -1..1, ty -1..0
  EXPECT_THROW(map.TilesOverlapping(1, 0, 0, 0), Error);
  EXPECT_THROW(TiledMap(MapGeoreference{0, 0, 0.0, 10, "m"}, GridOptions{}), Error);
  EXPECT_THROW(TiledMap(MapGeoreference{0, 0, 0.1, 0, "m"}, GridOptions{}), Error);
}

TEST(TiledMap, TileCreatesAndPutTileChecksGeometry) {
  TiledMap map(SmallGeoref(), SomeOptions());
  Grid& t = map.Tile(TileKey{-1, 2});
  EXPECT_EQ(t.geometry(), map.TileGeometry(TileKey{-1, 2}));
  EXPECT_TRUE(AllEmpty(t));
  EXPECT_EQ(map.tile_count(), 1u);
  EXPECT_NE(map.FindTile(TileKey{-1, 2}), nullptr);
  EXPECT_EQ(map.FindTile(TileKey{2, -1}), nullptr);
  EXPECT_THROW(map.PutTile(TileKey{0, 0}, Grid(map.TileGeometry(TileKey{1, 0}), SomeOptions())),
               Error);
  EXPECT_THROW(map.PutTile(TileKey{0, 0}, Grid(map.TileGeometry(TileKey{0, 0}), GridOptions{})),
               Error);
  map.PutTile(TileKey{0, 0}, Grid(map.TileGeometry(TileKey{0, 0}), SomeOptions()));
  EXPECT_EQ(map.tile_count(), 2u);
  EXPECT_EQ(map.Keys(), (std::vector<TileKey>{{-1, 2}, {0, 0}}));
}

TEST(TiledMap, AlignedRegionRoundsOutwardToWholeCells) {
  const TiledMap map(SmallGeoref(), SomeOptions());
  const MapGeoreference& g = map.georef();
  const GridGeometry r =
      map.AlignedRegion(g.origin_x - 0.33, g.origin_y + 0.21, g.origin_x + 0.47, g.origin_y + 0.5);
  EXPECT_NEAR(r.origin_x, g.origin_x - 0.4, 1e-9);
  EXPECT_NEAR(r.origin_y, g.origin_y + 0.2, 1e-9);
  EXPECT_EQ(r.width, 9);   // cells -4 .. 4
  EXPECT_EQ(r.height, 4);  // cells 2 .. 5 (0.5 lies in cell 5)
  EXPECT_LE(r.origin_x, g.origin_x - 0.33);
  EXPECT_GE(r.origin_x + r.width * r.resolution, g.origin_x + 0.47);
  EXPECT_NO_THROW(map.Extract(r));
}

TEST(TiledMap, ExtractAcrossTileBordersMatchesTheUntiledGrid) {
  const SplitMap s = MakeSplitMap(11, -2, -1, 3, 3);
  std::mt19937 rng(5);
  const GridGeometry& w = s.whole.geometry();
  std::uniform_int_distribution<int> cell(-20, 3 * 32 + 10);
  for (int trial = 0; trial < 20; ++trial) {
    GridGeometry r;
    r.resolution = w.resolution;
    r.origin_x = w.origin_x + cell(rng) * w.resolution;
    r.origin_y = w.origin_y + cell(rng) * w.resolution;
    r.width = 1 + cell(rng) + 20;
    r.height = 1 + cell(rng) + 20;
    ExpectSameGrid(s.map.Extract(r), Cut(s.whole, r, SomeOptions()), std::to_string(trial));
  }
}

TEST(TiledMap, ExtractOfAMisalignedRegionThrows) {
  const SplitMap s = MakeSplitMap(3, 0, 0, 1, 1);
  GridGeometry r = s.map.TileGeometry(TileKey{0, 0});
  r.origin_x += 0.05;  // half a cell
  EXPECT_THROW(s.map.Extract(r), Error);
  r = s.map.TileGeometry(TileKey{0, 0});
  r.resolution = 0.2;
  EXPECT_THROW(s.map.Extract(r), Error);
  r = s.map.TileGeometry(TileKey{0, 0});
  r.width = 0;
  EXPECT_THROW(s.map.Extract(r), Error);
  try {
    GridGeometry q = s.map.TileGeometry(TileKey{0, 0});
    q.origin_y -= 0.03;
    s.map.Extract(q);
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
  }
}

// ---- MapStore -------------------------------------------------------------------------------

TEST(MapStore, RoundTripIsBitExact) {
  TiledMap map(SmallGeoref(), SomeOptions());
  std::mt19937 rng(7);
  const std::vector<TileKey> keys = {{-3, -1}, {-1, 0}, {0, -2}, {0, 0}, {2, 5}, {-100000, 70000}};
  for (const TileKey& k : keys) FillRandom(&map.Tile(k), &rng, k.tx == 0 ? 0.9 : 0.1);
  map.Tile(TileKey{1, 1});  // an empty tile is kept too
  const std::string dir = FreshDir();
  const MapSizeStats written = MapStore::Write(map, dir);
  EXPECT_EQ(written.tiles, map.tile_count());

  const MapStore store = MapStore::Open(dir);
  EXPECT_EQ(store.generation(), 1u);
  EXPECT_EQ(store.Keys(), map.Keys());
  EXPECT_EQ(store.georef().frame, "utm32n-test");
  EXPECT_EQ(store.georef().origin_x, map.georef().origin_x);
  EXPECT_EQ(store.georef().origin_y, map.georef().origin_y);
  EXPECT_EQ(store.georef().resolution, map.georef().resolution);
  EXPECT_EQ(store.georef().tile_cells, map.georef().tile_cells);
  EXPECT_EQ(store.options().min_points, 3);
  EXPECT_EQ(store.options().gap_unit, 0.5);
  EXPECT_EQ(store.options().knee, 2.0);
  for (const TileKey& k : map.Keys()) {
    const Grid t = store.LoadTile(k);
    ExpectSameGrid(t, *map.FindTile(k), std::to_string(k.tx) + "," + std::to_string(k.ty));
    EXPECT_EQ(t.options().min_points, 3);
  }
  EXPECT_TRUE(AllEmpty(store.LoadTile(TileKey{1, 1})));
  const TiledMap back = store.ReadAll();
  ASSERT_EQ(back.Keys(), map.Keys());
  for (const TileKey& k : map.Keys()) ExpectSameGrid(*back.FindTile(k), *map.FindTile(k));

  const MapSizeStats st = store.SizeStats();
  EXPECT_EQ(st.total_bytes, written.total_bytes);
  uint64_t on_disk = fs::file_size(fs::path(dir) / MapStore::kIndexFile);
  for (const TileKey& k : map.Keys()) {
    EXPECT_EQ(fs::file_size(store.TilePath(k)), store.Find(k)->stored_bytes);
    on_disk += fs::file_size(store.TilePath(k));
  }
  EXPECT_EQ(st.total_bytes, on_disk);
  EXPECT_THROW(store.LoadTile(TileKey{9, 9}), Error);
  EXPECT_FALSE(store.Contains(TileKey{9, 9}));
}

TEST(MapStore, EmptyMapRoundTrips) {
  const std::string dir = FreshDir();
  MapStore::Write(TiledMap(SmallGeoref(), SomeOptions()), dir);
  const MapStore s = MapStore::Open(dir);
  EXPECT_EQ(s.tile_count(), 0u);
  EXPECT_EQ(s.SizeStats().bytes_per_km2, 0.0);
  EXPECT_EQ(s.ReadAll().tile_count(), 0u);
}

TEST(MapStore, FlippedByteInATileIsDetected) {
  SplitMap s = MakeSplitMap(21, -1, -1, 2, 2);
  const std::string dir = FreshDir();
  MapStore::Write(s.map, dir);
  const MapStore store = MapStore::Open(dir);
  const TileKey bad{0, -1};
  const std::string path = store.TilePath(bad);
  const std::vector<uint8_t> good = ReadBytes(path);
  std::mt19937 rng(3);
  // Header bytes, the first payload bytes and random payload bytes.
  std::vector<size_t> positions = {0, 9, 17, 40, 60, 64, 65, good.size() - 1};
  for (int i = 0; i < 8; ++i) positions.push_back(64 + rng() % (good.size() - 64));
  for (size_t pos : positions) {
    std::vector<uint8_t> b = good;
    b[pos] ^= static_cast<uint8_t>(1u << (rng() % 8));
    WriteBytes(path, b);
    ExpectIoErrorNaming([&] { store.LoadTile(bad); }, path, "flip at " + std::to_string(pos));
  }

  // In a submap over the four tiles the bad one is degraded and its cells stay empty.
  MapManager mgr(MapStore::Open(dir));
  const GridGeometry tg = store.EmptyMap().TileGeometry(TileKey{0, 0});
  const SubmapResult r = mgr.Submap(tg.origin_x, tg.origin_y, 1.0);
  ASSERT_EQ(r.tiles.size(), 4u);
  ASSERT_EQ(r.degraded, (std::vector<TileKey>{bad}));
  ASSERT_EQ(r.errors.size(), 1u);
  EXPECT_NE(r.errors[0].find(fs::path(path).filename().string()), std::string::npos) << r.errors[0];
  EXPECT_TRUE(r.unmapped.empty());
  const Grid expect = Cut(s.whole, r.grid.geometry(), SomeOptions());
  // The degraded tile's cells are empty; the other three tiles' equal the untiled grid.
  int64_t in_bad = 0;
  for (int y = 0; y < r.grid.geometry().height; ++y)
    for (int x = 0; x < r.grid.geometry().width; ++x) {
      const double cx = r.grid.geometry().origin_x + (x + 0.5) * 0.1;
      const double cy = r.grid.geometry().origin_y + (y + 0.5) * 0.1;
      const size_t c = static_cast<size_t>(y) * r.grid.geometry().width + x;
      if (s.map.TileAt(cx, cy) == bad) {
        ++in_bad;
        ASSERT_EQ(r.grid.count()[c], 0);
        ASSERT_EQ(r.grid.zmax_q()[c], GL_ZMAX_EMPTY);
        ASSERT_EQ(r.grid.value()[c], 0);
      } else {
        ASSERT_EQ(r.grid.count()[c], expect.count()[c]);
        ASSERT_EQ(r.grid.weight_q()[c], expect.weight_q()[c]);
        ASSERT_EQ(r.grid.value()[c], expect.value()[c]);
      }
    }
  EXPECT_GT(in_bad, 0);
  EXPECT_EQ(r.degraded_cells, in_bad);
  EXPECT_DOUBLE_EQ(r.degraded_share, static_cast<double>(in_bad) / r.grid.cells());
  // The values-only submap reports the same and holds the same values.
  const SubmapValues v = mgr.SubmapCellValues(tg.origin_x, tg.origin_y, 1.0);
  EXPECT_EQ(v.tiles, r.tiles);
  EXPECT_EQ(v.degraded, r.degraded);
  EXPECT_EQ(v.errors, r.errors);
  EXPECT_EQ(v.degraded_cells, in_bad);
  EXPECT_DOUBLE_EQ(v.degraded_share, r.degraded_share);
  EXPECT_EQ(v.geometry.width, r.grid.geometry().width);
  EXPECT_EQ(v.geometry.origin_y, r.grid.geometry().origin_y);
  EXPECT_EQ(v.value, r.grid.value());
  EXPECT_TRUE(v.weight_sum.empty()) << "weight sums only when asked for";
  // With the weight sums: Grid::WeightSum per cell as floats (0 in the degraded tile).
  const SubmapValues vw = mgr.SubmapCellValues(tg.origin_x, tg.origin_y, 1.0, true);
  EXPECT_EQ(vw.value, v.value);
  ASSERT_EQ(vw.weight_sum.size(), v.value.size());
  int64_t weighted = 0;
  for (int64_t c = 0; c < r.grid.cells(); ++c) {
    ASSERT_EQ(vw.weight_sum[c], static_cast<float>(r.grid.WeightSum(c))) << c;
    weighted += vw.weight_sum[c] > 0.0f;
  }
  EXPECT_GT(weighted, 0);
  EXPECT_THROW(mgr.Tile(bad), Error);
  EXPECT_EQ(mgr.counters().load_failures, 1u);  // remembered, not re-read
  // Into the arrays of an earlier submap (another place's values and weight sums): the same
  // values and coverage, and no weight sums where none are asked for.
  SubmapValues elsewhere = mgr.SubmapCellValues(tg.origin_x + 3.0, tg.origin_y - 2.0, 1.5, true);
  for (uint8_t& m : elsewhere.value) m = 201;
  const SubmapValues again =
      mgr.SubmapCellValues(tg.origin_x, tg.origin_y, 1.0, false, std::move(elsewhere));
  EXPECT_EQ(again.value, v.value);
  EXPECT_EQ(again.tiles, v.tiles);
  EXPECT_EQ(again.degraded, v.degraded);
  EXPECT_EQ(again.degraded_cells, v.degraded_cells);
  EXPECT_EQ(again.geometry.origin_x, v.geometry.origin_x);
  EXPECT_TRUE(again.weight_sum.empty()) << "weight sums only when asked for";
}

TEST(MapStore, MissingAndTruncatedTilesAreRefused) {
  SplitMap s = MakeSplitMap(31, 0, 0, 2, 1);
  const std::string dir = FreshDir();
  MapStore::Write(s.map, dir);
  const MapStore store = MapStore::Open(dir);
  const std::string path = store.TilePath(TileKey{1, 0});
  const std::vector<uint8_t> good = ReadBytes(path);
  for (size_t keep :
       {size_t{0}, size_t{10}, size_t{63}, size_t{64}, good.size() / 2, good.size() - 1}) {
    WriteBytes(path, std::vector<uint8_t>(good.begin(), good.begin() + keep));
    ExpectIoErrorNaming(
        [&] {
          store.LoadTile(TileKey{1, 0});
        },
        path, "truncated to " + std::to_string(keep));
  }
  std::vector<uint8_t> longer = good;
  longer.push_back(0);
  WriteBytes(path, longer);
  ExpectIoErrorNaming([&] { store.LoadTile(TileKey{1, 0}); }, path, "one byte too many");
  fs::remove(path);
  ExpectIoErrorNaming([&] { store.LoadTile(TileKey{1, 0}); }, path, "missing");
  // Another tile's (valid) file under this tile's name is refused too.
  fs::copy_file(store.TilePath(TileKey{0, 0}), path);
  ExpectIoErrorNaming([&] { store.LoadTile(TileKey{1, 0}); }, path, "swapped");
  EXPECT_NO_THROW(store.LoadTile(TileKey{0, 0}));
  EXPECT_THROW(store.ReadAll(), Error);
}

TEST(MapStore, TruncatedGarbledOrForeignIndexIsRefused) {
  SplitMap s = MakeSplitMap(41, -1, 0, 2, 1);
  const std::string dir = FreshDir();
  MapStore::Write(s.map, dir);
  const std::string index = (fs::path(dir) / MapStore::kIndexFile).string();
  const std::vector<uint8_t> good = ReadBytes(index);
  // Every truncation.
  for (size_t keep = 0; keep < good.size(); ++keep) {
    WriteBytes(index, std::vector<uint8_t>(good.begin(), good.begin() + keep));
    ExpectIoErrorNaming([&] { MapStore::Open(dir); }, index,
                        "truncated to " + std::to_string(keep));
  }
  // Every single flipped byte.
  for (size_t pos = 0; pos < good.size(); ++pos) {
    std::vector<uint8_t> b = good;
    b[pos] ^= 0x5a;
    WriteBytes(index, b);
    ExpectIoErrorNaming([&] { MapStore::Open(dir); }, index, "flip at " + std::to_string(pos));
  }
  std::vector<uint8_t> trailing = good;
  trailing.push_back(0);
  WriteBytes(index, trailing);
  ExpectIoErrorNaming([&] { MapStore::Open(dir); }, index, "trailing byte");
  // A newer version is refused with a message saying so.
  std::vector<uint8_t> v2 = good;
  v2[8] = 2;
  WriteBytes(index, v2);
  try {
    MapStore::Open(dir);
    ADD_FAILURE() << "version 2 accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kIo);
    EXPECT_NE(std::string(e.what()).find("version 2"), std::string::npos) << e.what();
  }
  fs::remove(index);
  ExpectIoErrorNaming([&] { MapStore::Open(dir); }, index, "missing");
  WriteBytes(index, good);
  EXPECT_NO_THROW(MapStore::Open(dir));
}

TEST(MapStore, RefusesToOverwriteAForeignFolderAndReplacesAMap) {
  const SplitMap a = MakeSplitMap(51, 0, 0, 2, 2);
  const std::string foreign = FreshDir("_foreign");
  fs::create_directories(foreign);
  WriteBytes((fs::path(foreign) / "notes.txt").string(), {'h', 'i'});
  EXPECT_THROW(MapStore::Write(a.map, foreign), Error);
  EXPECT_EQ(ReadBytes((fs::path(foreign) / "notes.txt").string()).size(), 2u);
  // A file named like the index but holding something else is not a map either.
  const std::string fake = FreshDir("_fake");
  fs::create_directories(fake);
  WriteBytes((fs::path(fake) / MapStore::kIndexFile).string(), {'x', 'y', 'z'});
  EXPECT_THROW(MapStore::Write(a.map, fake), Error);
  const std::string file = FreshDir("_file");
  WriteBytes(file, {'x'});
  EXPECT_THROW(MapStore::Write(a.map, file), Error);

  // Rewriting a map: a new generation, the old tile files are gone, the new map reads back.
  const std::string dir = FreshDir();
  MapStore::Write(a.map, dir);
  const MapStore first = MapStore::Open(dir);
  const SplitMap b = MakeSplitMap(52, 5, 5, 1, 1);
  MapStore::Write(b.map, dir);
  const MapStore second = MapStore::Open(dir);
  EXPECT_EQ(second.generation(), first.generation() + 1);
  EXPECT_EQ(second.Keys(), b.map.Keys());
  for (const TileRecord& r : first.records())
    EXPECT_FALSE(fs::exists(fs::path(dir) / r.file)) << r.file;
  size_t files = 0;
  for (const auto& e : fs::directory_iterator(dir)) files += e.is_regular_file();
  EXPECT_EQ(files, 2u);  // index + one tile, no temporaries
  ExpectSameGrid(second.LoadTile(TileKey{5, 5}), *b.map.FindTile(TileKey{5, 5}));
}

// ---- MapManager -----------------------------------------------------------------------------

TEST(MapManager, SubmapStraddlingFourTilesEqualsTheUntiledGrid) {
  const SplitMap s = MakeSplitMap(61, -1, -1, 2, 2);
  const std::string dir = FreshDir();
  MapStore::Write(s.map, dir);
  MapManager mgr(MapStore::Open(dir));
  const GridGeometry corner = s.map.TileGeometry(TileKey{0, 0});
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> off(-0.6, 0.6);
  for (int trial = 0; trial < 10; ++trial) {
    const double x = corner.origin_x + off(rng), y = corner.origin_y + off(rng);
    const double radius = 0.8 + 0.5 * (trial % 3);
    const SubmapResult r = mgr.Submap(x, y, radius);
    EXPECT_EQ(r.tiles.size(), 4u);
    EXPECT_FALSE(r.is_degraded());
    EXPECT_TRUE(r.unmapped.empty());
    EXPECT_EQ(r.degraded_share, 0.0);
    const GridGeometry& g = r.grid.geometry();
    EXPECT_LE(g.origin_x, x - radius);
    EXPECT_LE(g.origin_y, y - radius);
    EXPECT_GE(g.origin_x + g.width * g.resolution, x + radius);
    EXPECT_GE(g.origin_y + g.height * g.resolution, y + radius);
    EXPECT_LE(g.width * g.resolution, 2 * radius + 2 * g.resolution + 1e-9);
    const Grid expect = Cut(s.whole, g, SomeOptions());
    ExpectSameGrid(r.grid, expect, "submap " + std::to_string(trial));
    ExpectSameGrid(s.map.Extract(g), expect, "extract " + std::to_string(trial));
    ExpectSameGrid(mgr.store().ReadAll().Extract(g), expect, "reread " + std::to_string(trial));
  }
  const MapManagerCounters c = mgr.counters();
  EXPECT_EQ(c.loads, 4u);
  EXPECT_EQ(c.misses, 4u);
  EXPECT_EQ(c.hits, 36u);
}

TEST(MapManager, SubmapReportsNeverMappedTilesAsEmptyNotDegraded) {
  const SplitMap s = MakeSplitMap(71, 0, 0, 1, 1);
  const std::string dir = FreshDir();
  MapStore::Write(s.map, dir);
  MapManager mgr(MapStore::Open(dir));
  const GridGeometry t = s.map.TileGeometry(TileKey{0, 0});
  const SubmapResult r = mgr.Submap(t.origin_x, t.origin_y + 0.5 * s.map.tile_size_m(), 1.0);
  EXPECT_EQ(r.tiles.size(), 2u);
  EXPECT_EQ(r.unmapped, (std::vector<TileKey>{{-1, 0}}));
  EXPECT_FALSE(r.is_degraded());
  int64_t west_columns = 0;  // cells west of the tile's edge lie in the unmapped tile (-1, 0)
  for (int x = 0; x < r.grid.geometry().width; ++x)
    west_columns += r.grid.geometry().origin_x + (x + 0.5) * 0.1 < t.origin_x;
  EXPECT_GT(west_columns, 0);
  EXPECT_EQ(r.unmapped_cells, west_columns * r.grid.geometry().height);
  ExpectSameGrid(r.grid, Cut(s.whole, r.grid.geometry(), SomeOptions()));
  EXPECT_EQ(mgr.Tile(TileKey{-1, 0}), nullptr);
  EXPECT_THROW(mgr.Submap(0, 0, -1.0), Error);
  EXPECT_THROW(mgr.Submap(std::nan(""), 0, 1.0), Error);
  // The values-only submap: the same coverage and values, the same refusals (also of a region
  // larger than any Grid: 1e5 m at 0.1 m is 2e6 cells a side).
  const SubmapValues v =
      mgr.SubmapCellValues(t.origin_x, t.origin_y + 0.5 * s.map.tile_size_m(), 1.0);
  EXPECT_EQ(v.unmapped, r.unmapped);
  EXPECT_EQ(v.unmapped_cells, r.unmapped_cells);
  EXPECT_EQ(v.value, r.grid.value());
  EXPECT_THROW(mgr.SubmapCellValues(0, 0, -1.0), Error);
  EXPECT_THROW(mgr.SubmapCellValues(std::nan(""), 0, 1.0), Error);
  EXPECT_EQ(testing::ErrorCodeOf([&] { mgr.SubmapCellValues(0, 0, 1e5); }),
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(testing::ErrorCodeOf([&] { mgr.Submap(0, 0, 1e5); }), ErrorCode::kInvalidArgument);
}

TEST(MapManager, LruEvictsTheLeastRecentlyUsedTile) {
  const SplitMap s = MakeSplitMap(81, 0, 0, 4, 1, 0.05);
  const std::string dir = FreshDir();
  MapStore::Write(s.map, dir);
  MapManagerOptions o;
  o.cache_tiles = 2;
  MapManager mgr(MapStore::Open(dir), o);
  const TileKey a{0, 0}, b{1, 0}, c{2, 0};
  const auto ta = mgr.Tile(a);
  mgr.Tile(b);
  mgr.Tile(a);  // a is now more recent than b
  mgr.Tile(c);  // evicts b
  EXPECT_TRUE(mgr.IsCached(a));
  EXPECT_FALSE(mgr.IsCached(b));
  EXPECT_TRUE(mgr.IsCached(c));
  EXPECT_EQ(mgr.cached_tiles(), 2u);
  MapManagerCounters k = mgr.counters();
  EXPECT_EQ(k.hits, 1u);
  EXPECT_EQ(k.misses, 3u);
  EXPECT_EQ(k.loads, 3u);
  EXPECT_EQ(k.evictions, 1u);
  mgr.Tile(b);  // evicts a; the caller's copy of a stays valid
  EXPECT_FALSE(mgr.IsCached(a));
  ExpectSameGrid(*ta, *s.map.FindTile(a));
  k = mgr.counters();
  EXPECT_EQ(k.loads, 4u);
  EXPECT_EQ(k.evictions, 2u);
  ExpectSameGrid(*mgr.Tile(b), *s.map.FindTile(b));
  mgr.ClearCache();
  EXPECT_EQ(mgr.cached_tiles(), 0u);
  EXPECT_THROW(MapManager(MapStore::Open(dir), MapManagerOptions{0, 8}), Error);
}

TEST(MapManager, PrefetchLoadsTheTilesAheadInTheBackground) {
  // A corridor of 10 tiles along +x; the vehicle sits in tile 2 heading east.
  const SplitMap s = MakeSplitMap(91, 0, 0, 10, 1, 0.05);
  const std::string dir = FreshDir();
  MapStore::Write(s.map, dir);
  MapManagerOptions o;
  o.cache_tiles = 8;
  MapManager mgr(MapStore::Open(dir), o);
  const double t = s.map.tile_size_m();
  const GridGeometry g2 = s.map.TileGeometry(TileKey{2, 0});
  const Pose2 pose{g2.origin_x + 0.5 * t, g2.origin_y + 0.5 * t, 0.0};
  // 3 tiles ahead in 2 s at 1.5 tiles per second, radius well inside the corridor.
  const size_t queued = mgr.Prefetch(pose, 1.5 * t, 2.0, 0.2 * t);
  EXPECT_EQ(queued, 4u);  // tiles 2, 3, 4, 5
  ASSERT_TRUE(mgr.WaitPrefetchIdle(10.0));
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (mgr.counters().prefetched < 4 && std::chrono::steady_clock::now() < deadline)
    std::this_thread::yield();
  const MapManagerCounters c = mgr.counters();
  EXPECT_EQ(c.prefetched, 4u);
  EXPECT_EQ(c.loads, 4u);
  EXPECT_EQ(c.misses, 0u);
  for (int tx = 0; tx < 10; ++tx) EXPECT_EQ(mgr.IsCached(TileKey{tx, 0}), tx >= 2 && tx <= 5) << tx;
  // Driving on: the submaps ahead are served from the cache.
  const SubmapResult r = mgr.Submap(pose.x + 2.0 * t, pose.y, 0.2 * t);
  EXPECT_EQ(r.tiles, (std::vector<TileKey>{{4, 0}}));
  EXPECT_EQ(mgr.counters().hits, 1u);
  EXPECT_EQ(mgr.counters().misses, 0u);
  // Asking again queues nothing new; heading west queues the tiles behind.
  EXPECT_EQ(mgr.Prefetch(pose, 1.5 * t, 2.0, 0.2 * t), 0u);
  EXPECT_EQ(mgr.Prefetch(Pose2{pose.x, pose.y, 3.14159265358979}, 1.5 * t, 2.0, 0.2 * t),
            2u);  // 1, 0
  EXPECT_TRUE(mgr.WaitPrefetchIdle(10.0));
  EXPECT_TRUE(mgr.IsCached(TileKey{0, 0}));
  EXPECT_EQ(mgr.counters().prefetched, 6u);
}

TEST(MapManager, ConcurrentSubmapsWithEvictionAndPrefetchStayExact) {
  const SplitMap s = MakeSplitMap(95, -2, -2, 4, 4, 0.2);
  const std::string dir = FreshDir();
  MapStore::Write(s.map, dir);
  MapManagerOptions o;
  o.cache_tiles = 3;  // far fewer than the 16 tiles: constant eviction
  MapManager mgr(MapStore::Open(dir), o);
  const GridGeometry& w = s.whole.geometry();
  const double span = w.width * w.resolution;
  std::vector<std::thread> threads;
  std::vector<int> bad(4, 0);
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&, t] {
      std::mt19937 rng(100 + t);
      std::uniform_real_distribution<double> u(0.0, 1.0);
      for (int i = 0; i < 25; ++i) {
        const double x = w.origin_x + span * u(rng), y = w.origin_y + span * u(rng);
        mgr.Prefetch(Pose2{x, y, 6.28 * u(rng)}, 2.0, 1.0, 0.5);
        const double radius = 0.3 + 1.5 * u(rng);
        const SubmapResult r = mgr.Submap(x, y, radius);
        const Grid expect = Cut(s.whole, r.grid.geometry(), SomeOptions());
        bad[t] += r.is_degraded() || r.grid.count() != expect.count() ||
                  r.grid.weight_q() != expect.weight_q() || r.grid.zmin_q() != expect.zmin_q() ||
                  r.grid.value() != expect.value();
        const SubmapValues v = mgr.SubmapCellValues(x, y, radius);
        bad[t] += v.is_degraded() || v.value != expect.value() ||
                  v.geometry.cells() != expect.cells() || v.tiles != r.tiles ||
                  v.content != GridContent::kAccumulators;
      }
    });
  for (auto& th : threads) th.join();
  for (int t = 0; t < 4; ++t) EXPECT_EQ(bad[t], 0) << "thread " << t;
  EXPECT_TRUE(mgr.WaitPrefetchIdle(10.0));
  const MapManagerCounters c = mgr.counters();
  EXPECT_LE(mgr.cached_tiles(), 3u);
  EXPECT_GT(c.evictions, 0u);
  EXPECT_EQ(c.load_failures, 0u);
  EXPECT_EQ(c.loads - c.evictions, mgr.cached_tiles());
}

TEST(MapManager, DestructorStopsAPendingPrefetch) {
  const SplitMap s = MakeSplitMap(93, 0, 0, 6, 1, 0.05);
  const std::string dir = FreshDir();
  MapStore::Write(s.map, dir);
  for (int i = 0; i < 5; ++i) {
    MapManager mgr(MapStore::Open(dir));
    mgr.PrefetchTiles(mgr.store().Keys());
  }  // joins without waiting for the queue
  SUCCEED();
}

TEST(MapManager, RadiusIsSensorRangePlusThreeSigma) {
  EXPECT_DOUBLE_EQ(SubmapRadius(80.0, 2.0), 86.0);
  EXPECT_DOUBLE_EQ(SubmapRadius(80.0, 0.0), 80.0);
  Eigen::Matrix2d cov;
  cov << 4.0, 0.0, 0.0, 1.0;
  EXPECT_DOUBLE_EQ(SubmapRadius(50.0, cov), 56.0);
  cov << 2.0, 1.0, 1.0, 2.0;  // eigenvalues 3 and 1
  EXPECT_NEAR(SubmapRadius(50.0, cov), 50.0 + 3.0 * std::sqrt(3.0), 1e-12);
  EXPECT_THROW(SubmapRadius(-1.0, 1.0), Error);
  EXPECT_THROW(SubmapRadius(10.0, std::nan("")), Error);
}

// ---- sizes ----------------------------------------------------------------------------------

// A 100 m x 100 m tile at 0.1 m as rasterized streets look: facades (long lines 1-2 cells thick,
// tall height gaps, many points), curbs (thin, low gaps), poles and tree trunks (small blobs),
// and sparse clutter; accumulators built from per-point weights, values from Guo's f.
Grid StreetTile(const GridGeometry& g, const GridOptions& o, uint32_t seed) {
  Grid grid(g, o);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const int n = g.width;
  auto add = [&](int x, int y, int points, double z_lo, double z_hi) {
    if (x < 0 || y < 0 || x >= n || y >= n) return;
    const size_t c = static_cast<size_t>(y) * n + x;
    for (int p = 0; p < points; ++p) {
      const double z = z_lo + (z_hi - z_lo) * u(rng);
      const int32_t zq = static_cast<int32_t>(std::lrint(z * Grid::kHeightScale));
      grid.count()[c] += 1;
      grid.weight_q()[c] += std::lrint((0.2 + 0.8 * u(rng)) * Grid::kWeightScale);
      grid.zmax_q()[c] = std::max(grid.zmax_q()[c], zq);
      grid.zmin_q()[c] = std::min(grid.zmin_q()[c], zq);
    }
  };
  // Two streets crossing (one along x, one along y), each with curbs and facades on both sides.
  for (int axis = 0; axis < 2; ++axis) {
    const int centre = 300 + 400 * axis;
    for (int side : {-1, 1}) {
      for (double offset : {55.0, 85.0 + 30.0 * u(rng)}) {  // curb, facade line
        const bool facade = offset > 60.0;
        const int base = centre + side * static_cast<int>(offset);
        double wiggle = 0.0;
        for (int s = 0; s < n; ++s) {
          if (facade && u(rng) < 0.003) s += 50 + static_cast<int>(150 * u(rng));  // a gap
          wiggle = std::clamp(wiggle + 0.15 * (u(rng) - 0.5), -1.5, 1.5);
          const int across = base + static_cast<int>(std::lrint(wiggle));
          const int thick = facade ? 1 + (u(rng) < 0.5) : 1 + (u(rng) < 0.3);
          for (int k = 0; k < thick; ++k) {
            const int pts =
                facade ? 5 + static_cast<int>(60 * u(rng)) : 2 + static_cast<int>(8 * u(rng));
            const double top = facade ? 6.0 + 10.0 * u(rng) : 0.15;
            if (axis == 0)
              add(s, across + k, pts, -0.1, top);
            else
              add(across + k, s, pts, -0.1, top);
          }
        }
      }
    }
  }
  // Building outlines set back from the streets (more facade lines), poles and clutter.
  for (int b = 0; b < 90; ++b) {
    const int x0 = static_cast<int>(n * u(rng)), y0 = static_cast<int>(n * u(rng));
    const int len = 50 + static_cast<int>(250 * u(rng));
    const bool along_x = u(rng) < 0.5;
    for (int s = 0; s < len; ++s)
      along_x ? add(x0 + s, y0, 5 + static_cast<int>(40 * u(rng)), 0.0, 8.0)
              : add(x0, y0 + s, 5 + static_cast<int>(40 * u(rng)), 0.0, 8.0);
  }
  for (int p = 0; p < 400; ++p) {
    const int x = static_cast<int>(n * u(rng)), y = static_cast<int>(n * u(rng));
    for (int dx = 0; dx < 3; ++dx)
      for (int dy = 0; dy < 3; ++dy)
        add(x + dx, y + dy, 3 + static_cast<int>(20 * u(rng)), 0.0, 4.0);
  }
  for (int p = 0; p < 8000; ++p)
    add(static_cast<int>(n * u(rng)), static_cast<int>(n * u(rng)), 1 + (u(rng) < 0.3), 0.0, 0.5);
  // Guo's f, as Engine::Finalize computes it.
  const GlFinalizeParams fp = internal::MakeFinalizeParams(grid);
  for (int64_t c = 0; c < grid.cells(); ++c)
    grid.value()[c] = static_cast<uint8_t>(gl_cell_value(&fp, grid.count()[c], grid.weight_q()[c],
                                                         grid.zmax_q()[c], grid.zmin_q()[c]));
  return grid;
}

TEST(MapStoreSize, SparseStreetTilesCompressWell) {
  MapGeoreference g;
  g.resolution = 0.1;
  g.tile_cells = 1000;  // 100 m tiles
  TiledMap map(g, GridOptions{});
  for (int i = 0; i < 2; ++i) {
    const TileKey key{i - 1, 0};
    map.PutTile(key, StreetTile(map.TileGeometry(key), GridOptions{}, 100 + i));
  }
  int64_t nonempty = 0, occupied = 0;
  for (const TileKey& k : map.Keys()) {
    const Grid& t = *map.FindTile(k);
    for (int64_t c = 0; c < t.cells(); ++c) nonempty += t.count()[c] > 0;
    occupied += t.OccupiedCells();
  }
  const double cells = 2.0 * 1000 * 1000;
  const std::string dir = FreshDir();
  const MapSizeStats st = MapStore::Write(map, dir);
  const double raw_planar = cells * 21.0;
  std::printf(
      "[ sizes    ] street tiles, 100 m at 0.1 m: %.2f %% cells with points, %.2f %% occupied "
      "(M>0)\n"
      "[ sizes    ] %.0f bytes per tile (raw arrays %.0f, sparse payload %.0f), %.0f bytes per "
      "non-empty cell\n"
      "[ sizes    ] %.2f MB per km^2 of mapped tiles (Guo Table I: 45.2 MB / 4.5 km^2 = 10.0 "
      "MB/km^2, values only)\n",
      100.0 * nonempty / cells, 100.0 * occupied / cells, st.mean_tile_bytes, raw_planar / 2,
      st.raw_bytes / 2.0, static_cast<double>(st.tile_bytes) / nonempty, st.bytes_per_km2 / 1e6);
  ::testing::Test::RecordProperty("bytes_per_tile", std::to_string(st.mean_tile_bytes));
  ::testing::Test::RecordProperty("bytes_per_km2", std::to_string(st.bytes_per_km2));
  EXPECT_GT(nonempty / cells, 0.03);
  EXPECT_LT(nonempty / cells, 0.06);
  // All accumulators of every non-empty cell in well under 10 bytes each, and the whole map in
  // under 1/50 of its raw arrays.
  EXPECT_LT(static_cast<double>(st.tile_bytes) / nonempty, 10.0);
  EXPECT_LT(static_cast<double>(st.total_bytes), raw_planar / 50.0);
  EXPECT_NEAR(st.mapped_area_km2, 0.02, 1e-12);
  EXPECT_NEAR(st.bytes_per_km2, st.total_bytes / 0.02, 1e-6);
  EXPECT_NEAR(BytesPerKm2(st.total_bytes, 2, g), st.bytes_per_km2, 1e-6);
  const MapStore store = MapStore::Open(dir);
  for (const TileKey& k : map.Keys()) ExpectSameGrid(store.LoadTile(k), *map.FindTile(k));
}

// ---- values-only maps -----------------------------------------------------------------------

MapWriteOptions ValuesOnly(bool height_gaps) {
  MapWriteOptions o;
  o.values_only = true;
  o.height_gaps = height_gaps;
  return o;
}

// The height gap (m) a values-only map with gaps gives back for a cell, from MAP_FORMAT.md
// written out again: the gap as Grid::HeightGap has it, to the nearest 1/64 m up to 2 m, to the
// nearest 1/4 m above, within [0, 33.75] m.
double StoredGap(const Grid& g, int64_t c) {
  const double gap =
      g.count()[c] == 0 ? 0.0 : (static_cast<double>(g.zmax_q()[c]) - g.zmin_q()[c]) / 4096.0;
  if (gap <= 0.0) return 0.0;
  if (gap <= 2.0) return std::round(gap * 64.0) / 64.0;
  return std::min(33.75, 2.0 + std::round((gap - 2.0) * 4.0) / 4.0);
}

// Rewrites the flags word of a map's index (bytes 12-15) and its checksum.
void PatchIndexFlags(const std::string& dir, uint32_t flags) {
  const std::string path = (fs::path(dir) / MapStore::kIndexFile).string();
  std::vector<uint8_t> b = ReadBytes(path);
  for (int i = 0; i < 4; ++i) b[12 + i] = static_cast<uint8_t>(flags >> (8 * i));
  const uint32_t crc = static_cast<uint32_t>(crc32(0L, b.data(), static_cast<uInt>(b.size() - 4)));
  for (int i = 0; i < 4; ++i) b[b.size() - 4 + i] = static_cast<uint8_t>(crc >> (8 * i));
  WriteBytes(path, b);
}

TEST(MapStoreValues, RoundTripKeepsEveryValueAndDropsTheAccumulators) {
  TiledMap map(SmallGeoref(), SomeOptions());
  std::mt19937 rng(17);
  for (const TileKey& k : std::vector<TileKey>{{-3, -1}, {0, 0}, {2, 5}, {-100000, 70000}})
    FillRandom(&map.Tile(k), &rng, k.tx == 0 ? 0.9 : 0.2);
  map.Tile(TileKey{1, 1});  // an empty tile is kept too
  // Cells with points but M = 0 (free) are not stored; cells with M > 0 whatever they hold are.
  Grid& t0 = map.Tile(TileKey{0, 0});
  t0.count()[5] = 7;
  t0.value()[5] = 0;
  t0.count()[6] = 0;
  t0.value()[6] = 9;
  for (const bool gaps : {true, false}) {
    SCOPED_TRACE(gaps ? "with gaps" : "values only");
    const std::string dir = FreshDir(gaps ? "_gaps" : "_values");
    const MapSizeStats written = MapStore::Write(map, dir, ValuesOnly(gaps));
    EXPECT_EQ(written.tiles, map.tile_count());
    const MapStore store = MapStore::Open(dir);
    EXPECT_TRUE(store.values_only());
    EXPECT_EQ(store.has_height_gaps(), gaps);
    EXPECT_EQ(store.content(), gaps ? GridContent::kValuesAndGaps : GridContent::kValues);
    EXPECT_EQ(store.georef().frame, "utm32n-test");
    EXPECT_EQ(store.georef().origin_x, map.georef().origin_x);
    EXPECT_EQ(store.options().min_points, 3);
    EXPECT_EQ(store.options().knee, 2.0);
    EXPECT_EQ(store.Keys(), map.Keys());
    EXPECT_EQ(ReadBytes((fs::path(dir) / MapStore::kIndexFile).string())[12], gaps ? 3 : 1);
    int64_t occupied = 0, gaps_checked = 0;
    for (const TileKey& k : map.Keys()) {
      const Grid t = store.LoadTile(k);
      const Grid& m = *map.FindTile(k);
      ASSERT_EQ(t.geometry(), m.geometry());
      EXPECT_EQ(t.content(), store.content());
      EXPECT_EQ(t.value(), m.value());  // the value plane, bit for bit
      EXPECT_EQ(t.OccupiedCells(), m.OccupiedCells());
      EXPECT_EQ(store.Find(k)->nonempty_cells, static_cast<uint64_t>(m.OccupiedCells()));
      occupied += m.OccupiedCells();
      for (int64_t c = 0; c < t.cells(); ++c) {
        if (m.value()[c] == 0) {  // free: empty, whatever the accumulators held
          ASSERT_TRUE(t.count()[c] == 0 && t.weight_q()[c] == 0 && t.zmax_q()[c] == GL_ZMAX_EMPTY &&
                      t.zmin_q()[c] == GL_ZMIN_EMPTY)
              << c;
          continue;
        }
        // Occupied: the stand-ins of GridContent.
        ASSERT_EQ(t.count()[c], 3) << c;
        ASSERT_EQ(t.weight_q()[c], 0) << c;
        ASSERT_EQ(t.zmin_q()[c], 0) << c;
        ASSERT_EQ(t.HeightGap(c), gaps ? StoredGap(m, c) : 0.0) << c;
        const double gap = m.HeightGap(c);
        if (gaps && gap >= 0.0 && gap <= 33.75) {  // the cells FillRandom makes consistent
          ASSERT_LE(std::fabs(t.HeightGap(c) - gap), gap <= 2.0 ? 1.0 / 128 : 1.0 / 8) << c;
          ++gaps_checked;
        }
      }
    }
    EXPECT_GT(occupied, 900);
    EXPECT_GT(gaps_checked, gaps ? 800 : -1);
    const TiledMap back = store.ReadAll();
    ASSERT_EQ(back.Keys(), map.Keys());
    for (const TileKey& k : map.Keys()) {
      EXPECT_EQ(back.FindTile(k)->value(), map.FindTile(k)->value());
      EXPECT_EQ(back.FindTile(k)->content(), store.content());
    }
  }
  // A full map says so.
  const std::string full = FreshDir("_full");
  MapStore::Write(map, full);
  const MapStore f = MapStore::Open(full);
  EXPECT_FALSE(f.values_only());
  EXPECT_TRUE(f.has_height_gaps());
  EXPECT_EQ(f.content(), GridContent::kAccumulators);
  EXPECT_EQ(f.LoadTile(TileKey{0, 0}).content(), GridContent::kAccumulators);
}

TEST(MapStoreValues, FlippedTruncatedOrExtendedTilesAreRefused) {
  const SplitMap s = MakeSplitMap(29, 0, 0, 2, 1);
  for (const bool gaps : {true, false}) {
    SCOPED_TRACE(gaps ? "with gaps" : "values only");
    const std::string dir = FreshDir(gaps ? "_gaps" : "_values");
    MapStore::Write(s.map, dir, ValuesOnly(gaps));
    const MapStore store = MapStore::Open(dir);
    const TileKey bad{1, 0};
    const std::string path = store.TilePath(bad);
    const std::vector<uint8_t> good = ReadBytes(path);
    ASSERT_GT(good.size(), 100u);
    std::mt19937 rng(gaps ? 5 : 6);
    std::vector<size_t> positions = {0, 9, 17, 28, 40, 60, 64, 65, good.size() - 1};
    for (int i = 0; i < 8; ++i) positions.push_back(64 + rng() % (good.size() - 64));
    for (size_t pos : positions) {
      std::vector<uint8_t> b = good;
      b[pos] ^= static_cast<uint8_t>(1u << (rng() % 8));
      WriteBytes(path, b);
      ExpectIoErrorNaming([&] { store.LoadTile(bad); }, path, "flip at " + std::to_string(pos));
    }
    for (size_t keep :
         {size_t{0}, size_t{10}, size_t{63}, size_t{64}, good.size() / 2, good.size() - 1}) {
      WriteBytes(path, std::vector<uint8_t>(good.begin(), good.begin() + keep));
      ExpectIoErrorNaming([&] { store.LoadTile(bad); }, path,
                          "truncated to " + std::to_string(keep));
    }
    std::vector<uint8_t> longer = good;
    longer.push_back(0);
    WriteBytes(path, longer);
    ExpectIoErrorNaming([&] { store.LoadTile(bad); }, path, "one byte too many");
    // The other tile's valid file under this tile's name.
    fs::remove(path);
    fs::copy_file(store.TilePath(TileKey{0, 0}), path);
    ExpectIoErrorNaming([&] { store.LoadTile(bad); }, path, "swapped");
    WriteBytes(path, good);
    EXPECT_EQ(store.LoadTile(bad).value(), s.map.FindTile(bad)->value());
  }
}

TEST(MapStoreValues, TileEncodingsMustMatchTheIndexFlags) {
  const SplitMap s = MakeSplitMap(37, 0, 0, 1, 1);
  const TileKey k{0, 0};
  // Values-only tiles under an index that claims a full map, or the other kind of values-only.
  const std::string dir = FreshDir();
  MapStore::Write(s.map, dir, ValuesOnly(true));
  const std::string tile = MapStore::Open(dir).TilePath(k);
  PatchIndexFlags(dir, 0);
  const MapStore as_full = MapStore::Open(dir);
  EXPECT_FALSE(as_full.values_only());
  ExpectIoErrorNaming([&] { as_full.LoadTile(k); }, tile, "values tile in a full map");
  PatchIndexFlags(dir, 1);
  ExpectIoErrorNaming([&] { MapStore::Open(dir).LoadTile(k); }, tile, "gaps tile, no gaps");
  PatchIndexFlags(dir, 3);
  EXPECT_EQ(MapStore::Open(dir).LoadTile(k).value(), s.map.FindTile(k)->value());
  // A full tile under an index that claims values only.
  const std::string full = FreshDir("_full");
  MapStore::Write(s.map, full);
  PatchIndexFlags(full, 3);
  ExpectIoErrorNaming([&] { MapStore::Open(full).LoadTile(k); }, MapStore::Open(full).TilePath(k),
                      "full tile in a values-only map");
  // Flags no writer sets: gaps without values-only, unknown bits.
  const std::string index = (fs::path(dir) / MapStore::kIndexFile).string();
  for (uint32_t flags : {2u, 4u, 5u, 0x80000001u}) {
    PatchIndexFlags(dir, flags);
    ExpectIoErrorNaming([&] { MapStore::Open(dir); }, index, "flags " + std::to_string(flags));
  }
}

TEST(MapStoreValues, NothingIsWrittenBackWithMoreThanItHolds) {
  const SplitMap s = MakeSplitMap(23, -1, 0, 2, 1);
  const std::string dir = FreshDir();
  MapStore::Write(s.map, dir, ValuesOnly(true));
  const MapStore store = MapStore::Open(dir);
  const TiledMap back = store.ReadAll();
  const std::string index = (fs::path(dir) / MapStore::kIndexFile).string();
  const std::vector<uint8_t> index_bytes = ReadBytes(index);

  // As a full map: refused, into its own folder or a new one, before anything is written.
  EXPECT_EQ(testing::ErrorCodeOf([&] { MapStore::Write(back, dir); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(ReadBytes(index), index_bytes);
  const std::string fresh = FreshDir("_full");
  EXPECT_EQ(testing::ErrorCodeOf([&] { MapStore::Write(back, fresh); }),
            ErrorCode::kInvalidArgument);
  EXPECT_FALSE(fs::exists(fresh));
  // One values-only tile among full ones is enough to refuse.
  TiledMap mixed = s.map;
  mixed.PutTile(TileKey{0, 0}, store.LoadTile(TileKey{0, 0}));
  try {
    MapStore::Write(mixed, fresh);
    ADD_FAILURE() << "a values-only tile was written as a full one";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("(0, 0)"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("values_only"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(fresh));

  // Values-only again: lossless, the very same tile files (the gaps re-quantize to themselves).
  MapStore::Write(back, dir, ValuesOnly(true));
  const MapStore again = MapStore::Open(dir);
  EXPECT_EQ(again.generation(), store.generation() + 1);
  const std::string other = FreshDir("_again");
  MapStore::Write(back, other, ValuesOnly(true));
  for (const TileKey& k : back.Keys()) {
    EXPECT_EQ(again.Find(k)->crc32, store.Find(k)->crc32);
    EXPECT_EQ(ReadBytes(MapStore::Open(other).TilePath(k)), ReadBytes(again.TilePath(k)));
  }
  // Dropping the gaps is allowed; putting them back is not (they are gone).
  const std::string no_gaps = FreshDir("_nogaps");
  MapStore::Write(back, no_gaps, ValuesOnly(false));
  const TiledMap values = MapStore::Open(no_gaps).ReadAll();
  const std::string with_gaps = FreshDir("_withgaps");
  EXPECT_EQ(testing::ErrorCodeOf([&] { MapStore::Write(values, with_gaps, ValuesOnly(true)); }),
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(testing::ErrorCodeOf([&] { MapStore::Write(values, with_gaps); }),
            ErrorCode::kInvalidArgument);
  EXPECT_FALSE(fs::exists(with_gaps));
  EXPECT_NO_THROW(MapStore::Write(values, with_gaps, ValuesOnly(false)));
  for (const TileKey& k : back.Keys())
    EXPECT_EQ(MapStore::Open(with_gaps).LoadTile(k).value(), s.map.FindTile(k)->value());
}

TEST(MapStoreValues, ValuesOnlyGridsRefuseMergeRasterizeAndFinalize) {
  const SplitMap s = MakeSplitMap(43, 0, 0, 2, 2);
  const std::string dir = FreshDir();
  MapStore::Write(s.map, dir, ValuesOnly(true));
  const MapStore store = MapStore::Open(dir);
  Grid t = store.LoadTile(TileKey{0, 0});
  ASSERT_TRUE(t.values_only());
  Grid plain(t.geometry(), t.options());
  EXPECT_EQ(testing::ErrorCodeOf([&] { plain.Merge(t); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(testing::ErrorCodeOf([&] { t.Merge(plain); }), ErrorCode::kInvalidArgument);
  const Engine engine = testing::MakeEngine("cpu");
  WeightedCloud cloud;
  const GridGeometry& g = t.geometry();
  cloud.points.push_back(WeightedPoint{static_cast<float>(g.origin_x + 0.55),
                                       static_cast<float>(g.origin_y + 0.55), 1.0f, 1.0f});
  EXPECT_EQ(
      testing::ErrorCodeOf([&] { engine.Rasterize(cloud, Eigen::Isometry3d::Identity(), &t); }),
      ErrorCode::kInvalidArgument);
  EXPECT_EQ(testing::ErrorCodeOf([&] { engine.Finalize(&t); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(t.value(), s.map.FindTile(TileKey{0, 0})->value());  // untouched
  // Copies into submaps are values-only too, wherever they cover a values-only tile.
  const GridGeometry corner = s.map.TileGeometry(TileKey{1, 1});
  const GridGeometry region = s.map.AlignedRegion(corner.origin_x - 0.5, corner.origin_y - 0.5,
                                                  corner.origin_x + 0.5, corner.origin_y + 0.5);
  const Grid extract = store.ReadAll().Extract(region);
  EXPECT_EQ(extract.content(), GridContent::kValuesAndGaps);
  EXPECT_EQ(extract.value(), Cut(s.whole, region, SomeOptions()).value());
  EXPECT_EQ(s.map.Extract(region).content(), GridContent::kAccumulators);
  MapManager mgr(MapStore::Open(dir));
  const SubmapResult r = mgr.Submap(corner.origin_x, corner.origin_y, 0.5);
  EXPECT_EQ(r.tiles.size(), 4u);
  EXPECT_EQ(r.grid.content(), GridContent::kValuesAndGaps);
  EXPECT_EQ(r.grid.value(), Cut(s.whole, r.grid.geometry(), SomeOptions()).value());
  const SubmapValues v = mgr.SubmapCellValues(corner.origin_x, corner.origin_y, 0.5);
  EXPECT_EQ(v.content, GridContent::kValuesAndGaps);
  EXPECT_EQ(v.value, r.grid.value());
  // Asked for weight sums, a values-only submap holds none (zeros) and says so.
  const SubmapValues vw = mgr.SubmapCellValues(corner.origin_x, corner.origin_y, 0.5, true);
  EXPECT_EQ(vw.content, GridContent::kValuesAndGaps);
  EXPECT_EQ(vw.value, r.grid.value());
  ASSERT_EQ(vw.weight_sum.size(), vw.value.size());
  EXPECT_TRUE(
      std::all_of(vw.weight_sum.begin(), vw.weight_sum.end(), [](float w) { return w == 0.0f; }));
  // Cleared, a grid holds accumulators again and takes points.
  t.Clear();
  EXPECT_EQ(t.content(), GridContent::kAccumulators);
  EXPECT_EQ(engine.Rasterize(cloud, Eigen::Isometry3d::Identity(), &t).rasterized, 1);
  EXPECT_NO_THROW(engine.Finalize(&t));
  EXPECT_NO_THROW(plain.Merge(t));
}

TEST(MapStoreSize, ValuesOnlyStreetTilesAreSeveralTimesSmaller) {
  MapGeoreference g;
  g.resolution = 0.1;
  g.tile_cells = 1000;  // 100 m tiles
  TiledMap map(g, GridOptions{});
  for (int i = 0; i < 2; ++i) {
    const TileKey key{i - 1, 0};
    map.PutTile(key, StreetTile(map.TileGeometry(key), GridOptions{}, 100 + i));
  }
  int64_t occupied = 0;
  for (const TileKey& k : map.Keys()) occupied += map.FindTile(k)->OccupiedCells();
  const MapSizeStats full = MapStore::Write(map, FreshDir("_full"));
  const std::string gaps_dir = FreshDir("_gaps"), values_dir = FreshDir("_values");
  const MapSizeStats gaps = MapStore::Write(map, gaps_dir, ValuesOnly(true));
  const MapSizeStats values = MapStore::Write(map, values_dir, ValuesOnly(false));
  for (const auto& [name, st] : {std::pair<const char*, const MapSizeStats&>{"full", full},
                                 {"values + gaps", gaps},
                                 {"values only", values}})
    std::printf(
        "[ sizes    ] street tiles, %-13s %7.0f bytes per tile, %5.2f bytes per occupied cell, "
        "%5.2f MB per km^2 (%4.1f x smaller than full)\n",
        name, st.mean_tile_bytes, static_cast<double>(st.tile_bytes) / occupied,
        st.bytes_per_km2 / 1e6, static_cast<double>(full.total_bytes) / st.total_bytes);
  ::testing::Test::RecordProperty("values_bytes_per_km2", std::to_string(values.bytes_per_km2));
  ::testing::Test::RecordProperty("values_gaps_bytes_per_km2", std::to_string(gaps.bytes_per_km2));
  // Measured 7.9 and 5.1 times smaller; the values cost about a byte per occupied cell, the gaps
  // half a byte more. Even these dense tiles (3 % occupied, 3 times the share of the simulated
  // streets) stay under Guo Table I's 10 MB/km^2.
  EXPECT_GT(static_cast<double>(full.total_bytes) / values.total_bytes, 6.0);
  EXPECT_GT(static_cast<double>(full.total_bytes) / gaps.total_bytes, 4.0);
  EXPECT_LT(static_cast<double>(values.tile_bytes) / occupied, 1.5);
  EXPECT_LT(gaps.bytes_per_km2, 10e6);
  EXPECT_LT(values.total_bytes, gaps.total_bytes);
  for (const std::string& dir : {gaps_dir, values_dir}) {
    const MapStore store = MapStore::Open(dir);
    for (const TileKey& k : map.Keys())
      EXPECT_EQ(store.LoadTile(k).value(), map.FindTile(k)->value());
  }
}

}  // namespace
}  // namespace gridloc
