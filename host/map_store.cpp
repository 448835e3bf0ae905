// gridloc::MapStore: writing, validating and reading the on-disk tiled map (index + one
// zlib-compressed sparse tile file per tile, full or values-only); docs/MAP_FORMAT.md describes
// every byte.
#include "gridloc/map_store.hpp"

#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <set>
#include <system_error>
#include <utility>

#include "common/rasterize.h"
#include "gridloc/error.hpp"

namespace gridloc {
namespace {

namespace fs = std::filesystem;
using Bytes = std::vector<uint8_t>;

constexpr char kIndexMagic[8] = {'G', 'L', 'M', 'A', 'P', 'I', 'D', 'X'};
constexpr char kTileMagic[8] = {'G', 'L', 'M', 'A', 'P', 'T', 'I', 'L'};
constexpr uint32_t kTileHeaderBytes = 64;
// Tile encodings: all accumulators (full maps), or the values of the cells with M > 0 without /
// with their 8-bit height gaps (values-only maps).
constexpr uint32_t kEncodingSparseShuffledZlib = 1;
constexpr uint32_t kEncodingSparseValuesZlib = 2;
constexpr uint32_t kEncodingSparseValuesGapsZlib = 3;
// Index flags: the tiles are values-only (encoding 2), and also hold height gaps (encoding 3).
constexpr uint32_t kIndexFlagValuesOnly = 1u << 0;
constexpr uint32_t kIndexFlagHeightGaps = 1u << 1;
constexpr uint32_t kMaxFrameBytes = 1024;
constexpr size_t kMaxFileName = 255;
// Per-entry index bytes without the name: tx, ty, raw, stored, nonempty, crc, name length.
constexpr size_t kIndexEntryFixedBytes = 4 + 4 + 8 + 8 + 8 + 4 + 2;
// Bytes per non-empty cell in the planes: count 4, weight 8, zmax 4, gap 4, value 1.
constexpr uint64_t kPlaneBytesPerCell = 21;
// 8-bit height gaps (values-only maps), in the 1/4096 m units of Grid::kHeightScale: level q
// stands for q * 64 (1/64 m steps) up to q = 128 (2 m), then for 2 m + (q - 128) * 1024 (1/4 m
// steps) up to q = 255 (33.75 m).
constexpr int64_t kGapFineStep = 64;
constexpr int64_t kGapCoarseStep = 1024;
constexpr int64_t kGapFineLevels = 128;
constexpr int64_t kGapFineTop = kGapFineLevels * kGapFineStep;

// ---- little-endian bytes ---------------------------------------------------------------------

class Writer {
 public:
  Bytes& bytes() { return b_; }
  void U8(uint8_t v) { b_.push_back(v); }
  void U16(uint16_t v) { Le(v, 2); }
  void U32(uint32_t v) { Le(v, 4); }
  void U64(uint64_t v) { Le(v, 8); }
  void I32(int32_t v) { U32(static_cast<uint32_t>(v)); }
  void F64(double v) {
    uint64_t u;
    std::memcpy(&u, &v, 8);
    U64(u);
  }
  void Raw(const void* p, size_t n) {
    const uint8_t* c = static_cast<const uint8_t*>(p);
    b_.insert(b_.end(), c, c + n);
  }
  void Varint(uint64_t v) {
    while (v >= 0x80) {
      b_.push_back(static_cast<uint8_t>(v) | 0x80);
      v >>= 7;
    }
    b_.push_back(static_cast<uint8_t>(v));
  }

 private:
  void Le(uint64_t v, int n) {
    for (int i = 0; i < n; ++i) b_.push_back(static_cast<uint8_t>(v >> (8 * i)));
  }
  Bytes b_;
};

// Bounds-checked reads; running past the end throws Error(kIo) "<what>: truncated".
class Reader {
 public:
  Reader(const uint8_t* p, size_t n, std::string what) : p_(p), n_(n), what_(std::move(what)) {}
  size_t offset() const { return o_; }
  size_t left() const { return n_ - o_; }
  uint8_t U8() { return static_cast<uint8_t>(Le(1)); }
  uint16_t U16() { return static_cast<uint16_t>(Le(2)); }
  uint32_t U32() { return static_cast<uint32_t>(Le(4)); }
  uint64_t U64() { return Le(8); }
  int32_t I32() { return static_cast<int32_t>(U32()); }
  double F64() {
    const uint64_t u = U64();
    double v;
    std::memcpy(&v, &u, 8);
    return v;
  }
  const uint8_t* Take(size_t n) {
    Need(n);
    const uint8_t* p = p_ + o_;
    o_ += n;
    return p;
  }
  uint64_t Varint() {
    uint64_t v = 0;
    for (int shift = 0; shift < 64; shift += 7) {
      const uint8_t b = U8();
      v |= static_cast<uint64_t>(b & 0x7f) << shift;
      if (!(b & 0x80)) return v;
    }
    throw Error(ErrorCode::kIo, what_ + ": malformed variable-length integer");
  }

 private:
  void Need(size_t n) {
    if (n > left())
      throw Error(ErrorCode::kIo, what_ + ": truncated (needs " + std::to_string(o_ + n) +
                                      " bytes, has " + std::to_string(n_) + ")");
  }
  uint64_t Le(int n) {
    const uint8_t* p = Take(static_cast<size_t>(n));
    uint64_t v = 0;
    for (int i = 0; i < n; ++i) v |= static_cast<uint64_t>(p[i]) << (8 * i);
    return v;
  }
  const uint8_t* p_;
  size_t n_;
  size_t o_ = 0;
  std::string what_;
};

uint32_t Crc32(const uint8_t* p, size_t n) {
  uLong crc = crc32(0L, Z_NULL, 0);
  while (n > 0) {
    const uInt chunk = static_cast<uInt>(std::min<size_t>(n, 1u << 30));
    crc = crc32(crc, p, chunk);
    p += chunk;
    n -= chunk;
  }
  return static_cast<uint32_t>(crc);
}

uint32_t ZigZag32(int32_t v) {
  return (static_cast<uint32_t>(v) << 1) ^ static_cast<uint32_t>(v >> 31);
}
int32_t UnZigZag32(uint32_t u) { return static_cast<int32_t>((u >> 1) ^ (~(u & 1) + 1)); }
uint64_t ZigZag64(int64_t v) {
  return (static_cast<uint64_t>(v) << 1) ^ static_cast<uint64_t>(v >> 63);
}
int64_t UnZigZag64(uint64_t u) { return static_cast<int64_t>((u >> 1) ^ (~(u & 1) + 1)); }
// Two's-complement differences, so every int32 pair maps to one int32 and back.
int32_t WrapSub(int32_t a, int32_t b) {
  return static_cast<int32_t>(static_cast<uint32_t>(a) - static_cast<uint32_t>(b));
}
int32_t WrapAdd(int32_t a, int32_t b) {
  return static_cast<int32_t>(static_cast<uint32_t>(a) + static_cast<uint32_t>(b));
}

// ---- tile payload -----------------------------------------------------------------------------
// Both encodings start with a sparse mask: run lengths of cells outside / inside a set (the
// non-empty cells of a full tile, the cells with M > 0 of a values-only tile), then planes with
// one element per cell inside, in cell order.
//
// Full tiles (encoding 1): five planes, each split into byte planes (byte 0 of every element,
// then byte 1, ...) so that deflate sees long runs of equal high bytes: count (u32),
// zigzag(weight_q) (u64), zigzag(zmax_q - previous zmax_q) (u32), zigzag(zmax_q - zmin_q) (u32),
// value (u8). Measured on KITTI and simulated street tiles this is about half the size of zlib
// over the plain planar arrays.
//
// Values-only tiles (encodings 2 and 3): the values (u8), then for encoding 3 the quantized
// height gaps (u8). Measured on simulated streets and city districts, about 1 byte per occupied
// cell (1.5 with gaps) against 7 for the full tile.

bool IsEmptyCell(const Grid& g, size_t c) {
  return g.count()[c] == 0 && g.weight_q()[c] == 0 && g.zmax_q()[c] == GL_ZMAX_EMPTY &&
         g.zmin_q()[c] == GL_ZMIN_EMPTY && g.value()[c] == 0;
}

// Nearest 8-bit level of a height gap (1/4096 m), saturating at 0 and 33.75 m.
uint8_t QuantizeGap(int64_t gap_q) {
  if (gap_q <= 0) return 0;
  if (gap_q <= kGapFineTop) return static_cast<uint8_t>((gap_q + kGapFineStep / 2) / kGapFineStep);
  const int64_t q = kGapFineLevels + (gap_q - kGapFineTop + kGapCoarseStep / 2) / kGapCoarseStep;
  return static_cast<uint8_t>(std::min<int64_t>(q, 255));
}

int32_t DequantizeGap(uint8_t q) {
  return q <= kGapFineLevels
             ? static_cast<int32_t>(q * kGapFineStep)
             : static_cast<int32_t>(kGapFineTop + (q - kGapFineLevels) * kGapCoarseStep);
}

// The height gap a cell holds, as Grid::HeightGap (0 without points), in 1/4096 m.
int64_t CellGap(const Grid& g, size_t c) {
  return g.count()[c] == 0 ? 0 : static_cast<int64_t>(g.zmax_q()[c]) - g.zmin_q()[c];
}

template <class T>
void PutBytePlanes(const std::vector<T>& v, Bytes* out) {
  const size_t n = v.size(), at = out->size();
  out->resize(at + n * sizeof(T));
  uint8_t* dst = out->data() + at;
  for (size_t k = 0; k < sizeof(T); ++k)
    for (size_t i = 0; i < n; ++i) dst[k * n + i] = static_cast<uint8_t>(v[i] >> (8 * k));
}

template <class T>
void GetBytePlanes(const uint8_t* src, size_t n, std::vector<T>* v) {
  v->assign(n, 0);
  for (size_t k = 0; k < sizeof(T); ++k)
    for (size_t i = 0; i < n; ++i) (*v)[i] |= static_cast<T>(src[k * n + i]) << (8 * k);
}

// The mask of the cells c < n with inside(c): varint lengths of alternating runs, the first run
// outside (of length 0 when cell 0 is inside). Returns the number of cells inside.
template <class Inside>
uint64_t PutMask(size_t n, Inside inside, Writer* mask) {
  bool in = false;
  uint64_t run = 0, cells = 0;
  for (size_t c = 0; c < n; ++c) {
    const bool here = inside(c);
    if (here != in) {
      mask->Varint(run);
      run = 0;
      in = here;
    }
    ++run;
    cells += here;
  }
  mask->Varint(run);
  return cells;
}

// The runs of cells inside a mask.
struct MaskRuns {
  std::vector<uint32_t> starts, lengths;
  uint64_t cells = 0;
};

// Reads a mask of exactly n cells and checks that it has `expect` cells inside (the header's
// count); Error(kIo) with `what` otherwise.
MaskRuns GetMask(Reader* r, uint64_t n, uint64_t expect, const std::string& what) {
  MaskRuns m;
  uint64_t at = 0;
  bool inside = false;
  while (at < n) {
    const uint64_t run = r->Varint();
    if (run > n - at) throw Error(ErrorCode::kIo, what + ": cell runs exceed the tile");
    if (inside && run > 0) {
      m.starts.push_back(static_cast<uint32_t>(at));
      m.lengths.push_back(static_cast<uint32_t>(run));
      m.cells += run;
    }
    at += run;
    inside = !inside;
  }
  if (m.cells != expect)
    throw Error(ErrorCode::kIo, what + ": " + std::to_string(m.cells) +
                                    " non-empty cells where the header says " +
                                    std::to_string(expect));
  return m;
}

Bytes EncodePayload(const Grid& g, uint64_t* nonempty) {
  const size_t n = static_cast<size_t>(g.cells());
  Writer mask;
  *nonempty = PutMask(
      n, [&](size_t c) { return !IsEmptyCell(g, c); }, &mask);
  const size_t m = static_cast<size_t>(*nonempty);
  std::vector<uint32_t> count, dz, gap;
  std::vector<uint64_t> weight;
  std::vector<uint8_t> value;
  count.reserve(m);
  weight.reserve(m);
  dz.reserve(m);
  gap.reserve(m);
  value.reserve(m);
  int32_t prev_zmax = 0;
  for (size_t c = 0; c < n; ++c) {
    if (IsEmptyCell(g, c)) continue;
    count.push_back(static_cast<uint32_t>(g.count()[c]));
    weight.push_back(ZigZag64(g.weight_q()[c]));
    dz.push_back(ZigZag32(WrapSub(g.zmax_q()[c], prev_zmax)));
    gap.push_back(ZigZag32(WrapSub(g.zmax_q()[c], g.zmin_q()[c])));
    value.push_back(g.value()[c]);
    prev_zmax = g.zmax_q()[c];
  }
  Bytes out = std::move(mask.bytes());
  out.reserve(out.size() + m * kPlaneBytesPerCell);
  PutBytePlanes(count, &out);
  PutBytePlanes(weight, &out);
  PutBytePlanes(dz, &out);
  PutBytePlanes(gap, &out);
  PutBytePlanes(value, &out);
  return out;
}

// Values-only payload: the mask of the cells with M > 0, their values, and with `gaps` their
// quantized height gaps.
Bytes EncodeValuesPayload(const Grid& g, bool gaps, uint64_t* occupied) {
  const size_t n = static_cast<size_t>(g.cells());
  const GridArray<uint8_t>& v = g.value();
  Writer w;
  *occupied = PutMask(
      n, [&](size_t c) { return v[c] > 0; }, &w);
  Bytes out = std::move(w.bytes());
  const size_t at = out.size(), m = static_cast<size_t>(*occupied);
  out.resize(at + (gaps ? 2 : 1) * m);
  uint8_t* values = out.data() + at;
  uint8_t* levels = values + m;
  size_t i = 0;
  for (size_t c = 0; c < n; ++c) {
    if (v[c] == 0) continue;
    values[i] = v[c];
    if (gaps) levels[i] = QuantizeGap(CellGap(g, c));
    ++i;
  }
  return out;
}

// Decodes into `g` (already of the tile's geometry, cleared). Throws Error(kIo) with `what`
// unless the payload describes exactly g.cells() cells and ends where it should.
void DecodePayload(const Bytes& raw, const std::string& what, uint64_t expect_nonempty, Grid* g) {
  const uint64_t n = static_cast<uint64_t>(g->cells());
  Reader r(raw.data(), raw.size(), what);
  const MaskRuns mask = GetMask(&r, n, expect_nonempty, what);
  if (r.left() != mask.cells * kPlaneBytesPerCell)
    throw Error(ErrorCode::kIo, what + ": payload size does not match its cell count");
  const size_t m = static_cast<size_t>(mask.cells);
  std::vector<uint32_t> count, dz, gap;
  std::vector<uint64_t> weight;
  std::vector<uint8_t> value;
  GetBytePlanes(r.Take(m * 4), m, &count);
  GetBytePlanes(r.Take(m * 8), m, &weight);
  GetBytePlanes(r.Take(m * 4), m, &dz);
  GetBytePlanes(r.Take(m * 4), m, &gap);
  GetBytePlanes(r.Take(m), m, &value);
  size_t i = 0;
  int32_t prev_zmax = 0;
  for (size_t s = 0; s < mask.starts.size(); ++s) {
    for (uint32_t c = mask.starts[s], e = mask.starts[s] + mask.lengths[s]; c < e; ++c, ++i) {
      const int32_t zmax = WrapAdd(prev_zmax, UnZigZag32(dz[i]));
      g->count()[c] = static_cast<int32_t>(count[i]);
      g->weight_q()[c] = UnZigZag64(weight[i]);
      g->zmax_q()[c] = zmax;
      g->zmin_q()[c] = WrapSub(zmax, UnZigZag32(gap[i]));
      g->value()[c] = value[i];
      prev_zmax = zmax;
    }
  }
}

// Decodes a values-only payload into `g` (cleared) and gives it the stand-in accumulators of
// GridContent: count = min_points, weight_q = 0, zmin_q = 0, zmax_q = the gap (or 0).
void DecodeValuesPayload(const Bytes& raw, const std::string& what, uint64_t expect_occupied,
                         bool gaps, Grid* g) {
  const uint64_t n = static_cast<uint64_t>(g->cells());
  Reader r(raw.data(), raw.size(), what);
  const MaskRuns mask = GetMask(&r, n, expect_occupied, what);
  if (r.left() != mask.cells * (gaps ? 2 : 1))
    throw Error(ErrorCode::kIo, what + ": payload size does not match its cell count");
  const size_t m = static_cast<size_t>(mask.cells);
  const uint8_t* values = r.Take(m);
  const uint8_t* levels = gaps ? r.Take(m) : nullptr;
  const int32_t points = g->options().min_points;
  size_t i = 0;
  for (size_t s = 0; s < mask.starts.size(); ++s) {
    for (uint32_t c = mask.starts[s], e = mask.starts[s] + mask.lengths[s]; c < e; ++c, ++i) {
      if (values[i] == 0)
        throw Error(ErrorCode::kIo, what + ": cell value 0 inside the mask of occupied cells");
      g->count()[c] = points;
      g->weight_q()[c] = 0;
      g->zmax_q()[c] = gaps ? DequantizeGap(levels[i]) : 0;
      g->zmin_q()[c] = 0;
      g->value()[c] = values[i];
    }
  }
  g->set_content(gaps ? GridContent::kValuesAndGaps : GridContent::kValues);
}

uint32_t EncodingOf(GridContent content) {
  switch (content) {
    case GridContent::kAccumulators:
      return kEncodingSparseShuffledZlib;
    case GridContent::kValuesAndGaps:
      return kEncodingSparseValuesGapsZlib;
    case GridContent::kValues:
      return kEncodingSparseValuesZlib;
  }
  return 0;
}

uint32_t IndexFlagsOf(GridContent content) {
  switch (content) {
    case GridContent::kAccumulators:
      return 0;
    case GridContent::kValuesAndGaps:
      return kIndexFlagValuesOnly | kIndexFlagHeightGaps;
    case GridContent::kValues:
      return kIndexFlagValuesOnly;
  }
  return 0;
}

// ---- files ------------------------------------------------------------------------------------

std::string TileFileName(const TileKey& key, uint64_t generation) {
  return "tile_" + std::to_string(key.tx) + "_" + std::to_string(key.ty) + ".g" +
         std::to_string(generation) + ".glt";
}

bool ValidFileName(const std::string& name) {
  if (name.empty() || name.size() > kMaxFileName || name == "." || name == ".." ||
      name == MapStore::kIndexFile)
    return false;
  for (char c : name)
    if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' ||
          c == '_' || c == '-'))
      return false;
  return true;
}

std::string KeyText(const TileKey& key) {
  return "(" + std::to_string(key.tx) + ", " + std::to_string(key.ty) + ")";
}

// Reads a whole file; `exists` tells a missing file from a read error.
bool ReadFile(const std::string& path, Bytes* out, std::string* why) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    std::error_code ec;
    *why = fs::exists(path, ec) ? "cannot be opened" : "is missing";
    return false;
  }
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  if (size < 0) {
    *why = "cannot be read";
    return false;
  }
  in.seekg(0, std::ios::beg);
  out->resize(static_cast<size_t>(size));
  if (size > 0 && !in.read(reinterpret_cast<char*>(out->data()), size)) {
    *why = "cannot be read";
    return false;
  }
  return true;
}

void WriteFile(const std::string& path, const Bytes& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw Error(ErrorCode::kIo, "map store: cannot create " + path);
  out.write(reinterpret_cast<const char*>(bytes.data()),
            static_cast<std::streamsize>(bytes.size()));
  out.close();
  if (!out) throw Error(ErrorCode::kIo, "map store: cannot write " + path + " (disk full?)");
}

void RenameFile(const std::string& from, const std::string& to) {
  std::error_code ec;
  fs::rename(from, to, ec);
  if (ec)
    throw Error(ErrorCode::kIo,
                "map store: cannot rename " + from + " to " + to + ": " + ec.message());
}

// The tile file of `tile` stored as `content` (the caller checked that the tile holds it).
Bytes EncodeTileFile(const Grid& tile, const TileKey& key, int tile_cells, int level,
                     GridContent content, TileRecord* record) {
  const size_t n = static_cast<size_t>(tile.cells());
  if (tile.geometry().width != tile_cells || tile.geometry().height != tile_cells ||
      tile.count().size() != n || tile.weight_q().size() != n || tile.zmax_q().size() != n ||
      tile.zmin_q().size() != n || tile.value().size() != n)
    throw Error(ErrorCode::kInvalidArgument,
                "map store: tile " + KeyText(key) + " is not a whole tile (size or arrays)");
  uint64_t nonempty = 0;
  const Bytes raw =
      content == GridContent::kAccumulators
          ? EncodePayload(tile, &nonempty)
          : EncodeValuesPayload(tile, content == GridContent::kValuesAndGaps, &nonempty);
  uLongf zsize = compressBound(static_cast<uLong>(raw.size()));
  Bytes z(zsize);
  const int rc = compress2(z.data(), &zsize, raw.data(), static_cast<uLong>(raw.size()), level);
  if (rc != Z_OK)
    throw Error(ErrorCode::kIo, "map store: zlib failed to compress tile " + KeyText(key) +
                                    " (zlib error " + std::to_string(rc) + ")");
  z.resize(zsize);
  Writer w;
  w.Raw(kTileMagic, 8);
  w.U32(MapStore::kFormatVersion);
  w.U32(kTileHeaderBytes);
  w.I32(key.tx);
  w.I32(key.ty);
  w.I32(tile_cells);
  w.U32(EncodingOf(content));
  w.U64(nonempty);
  w.U64(raw.size());
  w.U64(z.size());
  w.U32(Crc32(raw.data(), raw.size()));
  w.U32(Crc32(w.bytes().data(), w.bytes().size()));
  w.Raw(z.data(), z.size());
  Bytes file = std::move(w.bytes());
  record->key = key;
  record->raw_bytes = raw.size();
  record->stored_bytes = file.size();
  record->nonempty_cells = nonempty;
  record->crc32 = Crc32(file.data(), file.size());
  return file;
}

Bytes EncodeIndex(const MapGeoreference& g, const GridOptions& o, uint64_t generation,
                  GridContent content, const std::vector<TileRecord>& records) {
  Writer w;
  w.Raw(kIndexMagic, 8);
  w.U32(MapStore::kFormatVersion);
  w.U32(IndexFlagsOf(content));
  w.U64(generation);
  w.F64(g.origin_x);
  w.F64(g.origin_y);
  w.F64(g.resolution);
  w.I32(g.tile_cells);
  w.I32(o.min_points);
  w.F64(o.gap_unit);
  w.F64(o.knee);
  w.U32(static_cast<uint32_t>(g.frame.size()));
  w.U32(static_cast<uint32_t>(records.size()));
  w.Raw(g.frame.data(), g.frame.size());
  for (const TileRecord& r : records) {
    w.I32(r.key.tx);
    w.I32(r.key.ty);
    w.U64(r.raw_bytes);
    w.U64(r.stored_bytes);
    w.U64(r.nonempty_cells);
    w.U32(r.crc32);
    w.U16(static_cast<uint16_t>(r.file.size()));
    w.Raw(r.file.data(), r.file.size());
  }
  w.U32(Crc32(w.bytes().data(), w.bytes().size()));
  return std::move(w.bytes());
}

bool HasIndexMagic(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  char m[8];
  return in && in.read(m, 8) && std::memcmp(m, kIndexMagic, 8) == 0;
}

}  // namespace

double BytesPerKm2(uint64_t bytes, size_t tiles, const MapGeoreference& georef) {
  const double side_km = georef.resolution * georef.tile_cells / 1000.0;
  const double area = static_cast<double>(tiles) * side_km * side_km;
  return area > 0.0 ? static_cast<double>(bytes) / area : 0.0;
}

MapSizeStats MapStore::Write(const TiledMap& map, const std::string& dir,
                             const MapWriteOptions& options) {
  if (options.zlib_level < 0 || options.zlib_level > 9)
    throw Error(ErrorCode::kInvalidArgument, "map store: zlib_level must be 0..9");
  const MapGeoreference& g = map.georef();
  if (!(g.resolution > 0.0) || g.tile_cells <= 0)
    throw Error(ErrorCode::kInvalidArgument, "map store: the map has no valid georeference");
  if (g.frame.size() > kMaxFrameBytes)
    throw Error(ErrorCode::kInvalidArgument, "map store: frame name longer than 1024 bytes");
  if (map.tile_count() > std::numeric_limits<uint32_t>::max())
    throw Error(ErrorCode::kInvalidArgument, "map store: too many tiles");
  // Never store more than the tiles hold (GridContent runs from more to less information).
  const GridContent content = !options.values_only  ? GridContent::kAccumulators
                              : options.height_gaps ? GridContent::kValuesAndGaps
                                                    : GridContent::kValues;
  for (const TileKey& key : map.Keys()) {
    const GridContent has = map.FindTile(key)->content();
    if (has <= content) continue;
    throw Error(ErrorCode::kInvalidArgument,
                has == GridContent::kValues && content == GridContent::kValuesAndGaps
                    ? "map store: tile " + KeyText(key) +
                          " holds no height gaps (read from a values-only map without them); "
                          "write it with MapWriteOptions::height_gaps = false"
                    : "map store: tile " + KeyText(key) +
                          " holds only cell values (read from a values-only map), not the "
                          "accumulators of a full map; write it with "
                          "MapWriteOptions::values_only");
  }

  // The folder: new, empty, or holding a map (whose files we replace). Anything else is refused.
  const fs::path root(dir);
  const std::string index_path = (root / kIndexFile).string();
  std::error_code ec;
  uint64_t generation = 1;
  std::vector<std::string> old_files;
  if (fs::exists(root, ec)) {
    if (!fs::is_directory(root, ec))
      throw Error(ErrorCode::kIo, "map store: " + dir + " exists and is not a folder");
    if (fs::exists(index_path, ec)) {
      if (!HasIndexMagic(index_path))
        throw Error(ErrorCode::kIo, "map store: " + index_path +
                                        " is not a gridloc map index; refusing to overwrite " +
                                        dir);
      try {
        const MapStore old = Open(dir);
        generation = old.generation() + 1;
        for (const TileRecord& r : old.records()) old_files.push_back(r.file);
      } catch (const Error&) {
        // A damaged map: overwrite it; its tile files cannot be told apart, so they stay.
      }
    } else if (!fs::is_empty(root, ec)) {
      throw Error(ErrorCode::kIo, "map store: " + dir +
                                      " is not empty and holds no gridloc map (no " + kIndexFile +
                                      "); refusing to overwrite it");
    }
  } else {
    fs::create_directories(root, ec);
    if (ec)
      throw Error(ErrorCode::kIo, "map store: cannot create folder " + dir + ": " + ec.message());
  }

  std::vector<TileRecord> records;
  std::vector<std::string> written;  // removed again when anything fails
  try {
    for (const TileKey& key : map.Keys()) {
      const Grid* tile = map.FindTile(key);
      TileRecord rec;
      const Bytes file =
          EncodeTileFile(*tile, key, g.tile_cells, options.zlib_level, content, &rec);
      rec.file = TileFileName(key, generation);
      const std::string path = (root / rec.file).string();
      WriteFile(path + ".tmp", file);
      written.push_back(path + ".tmp");
      RenameFile(path + ".tmp", path);
      written.back() = path;
      records.push_back(std::move(rec));
    }
    const Bytes index = EncodeIndex(g, map.options(), generation, content, records);
    WriteFile(index_path + ".tmp", index);
    written.push_back(index_path + ".tmp");
    RenameFile(index_path + ".tmp", index_path);
    written.pop_back();
  } catch (...) {
    for (const std::string& f : written) fs::remove(f, ec);
    throw;
  }
  std::set<std::string> keep;
  for (const TileRecord& r : records) keep.insert(r.file);
  for (const std::string& f : old_files)
    if (!keep.count(f)) fs::remove(root / f, ec);  // best effort: an orphan is harmless
  return Open(dir).SizeStats();
}

MapStore MapStore::Open(const std::string& dir) {
  const std::string path = (fs::path(dir) / kIndexFile).string();
  const std::string what = "map index " + path;
  Bytes b;
  std::string why;
  if (!ReadFile(path, &b, &why)) throw Error(ErrorCode::kIo, what + " " + why);
  if (b.size() < 8 || std::memcmp(b.data(), kIndexMagic, 8) != 0)
    throw Error(ErrorCode::kIo, what + ": not a gridloc map index (wrong magic)");
  Reader r(b.data(), b.size(), what);
  r.Take(8);
  const uint32_t version = r.U32();
  if (version != kFormatVersion)
    throw Error(ErrorCode::kIo, what + ": unsupported format version " + std::to_string(version) +
                                    " (this build reads version " + std::to_string(kFormatVersion) +
                                    ")");
  MapStore s;
  s.dir_ = dir;
  s.index_bytes_ = b.size();
  const uint32_t flags = r.U32();
  s.generation_ = r.U64();
  s.georef_.origin_x = r.F64();
  s.georef_.origin_y = r.F64();
  s.georef_.resolution = r.F64();
  s.georef_.tile_cells = r.I32();
  s.options_.min_points = r.I32();
  s.options_.gap_unit = r.F64();
  s.options_.knee = r.F64();
  const uint32_t frame_len = r.U32();
  const uint32_t count = r.U32();
  if (frame_len > kMaxFrameBytes)
    throw Error(ErrorCode::kIo, what + ": frame name of " + std::to_string(frame_len) + " bytes");
  const uint8_t* frame = r.Take(frame_len);
  s.georef_.frame.assign(reinterpret_cast<const char*>(frame), frame_len);
  if (count > r.left() / (kIndexEntryFixedBytes + 1))
    throw Error(ErrorCode::kIo, what + ": truncated (" + std::to_string(count) +
                                    " tiles cannot fit in " + std::to_string(b.size()) + " bytes)");
  s.tiles_.reserve(count);
  std::set<std::string> names;
  for (uint32_t i = 0; i < count; ++i) {
    TileRecord t;
    t.key.tx = r.I32();
    t.key.ty = r.I32();
    t.raw_bytes = r.U64();
    t.stored_bytes = r.U64();
    t.nonempty_cells = r.U64();
    t.crc32 = r.U32();
    const uint16_t name_len = r.U16();
    const uint8_t* name = r.Take(name_len);
    t.file.assign(reinterpret_cast<const char*>(name), name_len);
    if (!ValidFileName(t.file))
      throw Error(ErrorCode::kIo, what + ": tile " + KeyText(t.key) + " has an invalid file name");
    if (!names.insert(t.file).second)
      throw Error(ErrorCode::kIo, what + ": two tiles share the file " + t.file);
    if (!s.tiles_.empty() && !(s.tiles_.back().key < t.key))
      throw Error(ErrorCode::kIo,
                  what + ": tiles not in ascending key order or duplicated at " + KeyText(t.key));
    s.tiles_.push_back(std::move(t));
  }
  const size_t body = r.offset();
  const uint32_t crc = r.U32();
  if (r.left() != 0)
    throw Error(ErrorCode::kIo, what + ": " + std::to_string(r.left()) + " bytes after the end");
  if (crc != Crc32(b.data(), body))
    throw Error(ErrorCode::kIo, what + ": corrupt (checksum mismatch)");
  // Semantic checks after the checksum: a clean index that still makes no sense.
  if ((flags & ~(kIndexFlagValuesOnly | kIndexFlagHeightGaps)) != 0 ||
      flags == kIndexFlagHeightGaps)
    throw Error(ErrorCode::kIo, what + ": unknown flags " + std::to_string(flags));
  s.content_ = flags == 0                       ? GridContent::kAccumulators
               : (flags & kIndexFlagHeightGaps) ? GridContent::kValuesAndGaps
                                                : GridContent::kValues;
  const MapGeoreference& g = s.georef_;
  if (!(g.resolution > 0.0) || !std::isfinite(g.resolution) || g.tile_cells <= 0 ||
      static_cast<int64_t>(g.tile_cells) * g.tile_cells > (int64_t{1} << 31) - 1 ||
      !std::isfinite(g.origin_x) || !std::isfinite(g.origin_y))
    throw Error(ErrorCode::kIo, what + ": invalid georeference (resolution, tile size, origin)");
  if (s.options_.min_points < 1 || !(s.options_.gap_unit > 0.0) || !(s.options_.knee > 0.0))
    throw Error(ErrorCode::kIo, what + ": invalid grid options");
  const uint64_t cells = static_cast<uint64_t>(g.tile_cells) * g.tile_cells;
  for (const TileRecord& t : s.tiles_)
    if (t.nonempty_cells > cells || t.stored_bytes < kTileHeaderBytes ||
        t.raw_bytes > cells * (kPlaneBytesPerCell + 10) + 16)
      throw Error(ErrorCode::kIo, what + ": impossible sizes for tile " + KeyText(t.key));
  return s;
}

std::vector<TileKey> MapStore::Keys() const {
  std::vector<TileKey> keys;
  keys.reserve(tiles_.size());
  for (const TileRecord& t : tiles_) keys.push_back(t.key);
  return keys;
}

const TileRecord* MapStore::Find(const TileKey& key) const {
  const auto it = std::lower_bound(tiles_.begin(), tiles_.end(), key,
                                   [](const TileRecord& t, const TileKey& k) { return t.key < k; });
  return it != tiles_.end() && it->key == key ? &*it : nullptr;
}

std::string MapStore::TilePath(const TileKey& key) const {
  const TileRecord* t = Find(key);
  if (!t) throw Error(ErrorCode::kInvalidArgument, "map store: no tile " + KeyText(key));
  return (fs::path(dir_) / t->file).string();
}

Grid MapStore::LoadTile(const TileKey& key) const {
  const TileRecord* t = Find(key);
  if (!t)
    throw Error(ErrorCode::kInvalidArgument,
                "map store: tile " + KeyText(key) + " is not in the map " + dir_);
  const std::string path = (fs::path(dir_) / t->file).string();
  const std::string what = "map tile " + path;
  Bytes b;
  std::string why;
  if (!ReadFile(path, &b, &why)) throw Error(ErrorCode::kIo, what + " " + why);
  if (b.size() != t->stored_bytes)
    throw Error(ErrorCode::kIo, what + ": " +
                                    (b.size() < t->stored_bytes ? "truncated" : "wrong size") +
                                    " (" + std::to_string(b.size()) + " bytes, the index says " +
                                    std::to_string(t->stored_bytes) + ")");
  if (Crc32(b.data(), b.size()) != t->crc32)
    throw Error(ErrorCode::kIo, what + ": corrupt (checksum mismatch)");

  // The file is the one the index describes; still check its own header fully.
  Reader r(b.data(), b.size(), what);
  if (std::memcmp(r.Take(8), kTileMagic, 8) != 0)
    throw Error(ErrorCode::kIo, what + ": not a gridloc map tile (wrong magic)");
  const uint32_t version = r.U32();
  if (version != kFormatVersion)
    throw Error(ErrorCode::kIo, what + ": unsupported format version " + std::to_string(version));
  const uint32_t header_bytes = r.U32();
  TileKey k;
  k.tx = r.I32();
  k.ty = r.I32();
  const int32_t tile_cells = r.I32();
  const uint32_t encoding = r.U32();
  const uint64_t nonempty = r.U64();
  const uint64_t raw_size = r.U64();
  const uint64_t zsize = r.U64();
  const uint32_t raw_crc = r.U32();
  const uint32_t header_crc = r.U32();
  if (header_bytes != kTileHeaderBytes || header_crc != Crc32(b.data(), kTileHeaderBytes - 4))
    throw Error(ErrorCode::kIo, what + ": corrupt header");
  if (!(k == key) || tile_cells != georef_.tile_cells)
    throw Error(ErrorCode::kIo, what + ": holds tile " + KeyText(k) + " of " +
                                    std::to_string(tile_cells) + " cells, not tile " +
                                    KeyText(key) + " of " + std::to_string(georef_.tile_cells));
  if (encoding != kEncodingSparseShuffledZlib && encoding != kEncodingSparseValuesZlib &&
      encoding != kEncodingSparseValuesGapsZlib)
    throw Error(ErrorCode::kIo, what + ": unknown encoding " + std::to_string(encoding));
  if (encoding != EncodingOf(content_))
    throw Error(ErrorCode::kIo, what + ": encoding " + std::to_string(encoding) +
                                    " where the index says " +
                                    std::to_string(EncodingOf(content_)));
  if (zsize != r.left() || raw_size != t->raw_bytes || nonempty != t->nonempty_cells)
    throw Error(ErrorCode::kIo, what + ": header sizes disagree with the file or the index");

  Bytes raw(static_cast<size_t>(raw_size));
  uLongf got = static_cast<uLongf>(raw_size);
  const int rc =
      uncompress(raw.data(), &got, r.Take(static_cast<size_t>(zsize)), static_cast<uLong>(zsize));
  if (rc != Z_OK || got != raw_size)
    throw Error(ErrorCode::kIo, what + ": compressed payload does not decode (zlib error " +
                                    std::to_string(rc) + ")");
  if (Crc32(raw.data(), raw.size()) != raw_crc)
    throw Error(ErrorCode::kIo, what + ": corrupt payload (checksum mismatch)");
  Grid grid(EmptyMap().TileGeometry(key), options_);
  if (content_ == GridContent::kAccumulators)
    DecodePayload(raw, what, nonempty, &grid);
  else
    DecodeValuesPayload(raw, what, nonempty, content_ == GridContent::kValuesAndGaps, &grid);
  return grid;
}

TiledMap MapStore::ReadAll() const {
  TiledMap map = EmptyMap();
  for (const TileRecord& t : tiles_) map.PutTile(t.key, LoadTile(t.key));
  return map;
}

MapSizeStats MapStore::SizeStats() const {
  MapSizeStats s;
  s.tiles = tiles_.size();
  s.index_bytes = index_bytes_;
  if (!tiles_.empty()) s.min_tile_bytes = std::numeric_limits<uint64_t>::max();
  int64_t tx0 = 0, tx1 = -1, ty0 = 0, ty1 = -1;
  for (const TileRecord& t : tiles_) {
    s.tile_bytes += t.stored_bytes;
    s.raw_bytes += t.raw_bytes;
    s.nonempty_cells += t.nonempty_cells;
    s.min_tile_bytes = std::min(s.min_tile_bytes, t.stored_bytes);
    s.max_tile_bytes = std::max(s.max_tile_bytes, t.stored_bytes);
    if (tx1 < tx0) {
      tx0 = tx1 = t.key.tx;
      ty0 = ty1 = t.key.ty;
    }
    tx0 = std::min<int64_t>(tx0, t.key.tx);
    tx1 = std::max<int64_t>(tx1, t.key.tx);
    ty0 = std::min<int64_t>(ty0, t.key.ty);
    ty1 = std::max<int64_t>(ty1, t.key.ty);
  }
  s.total_bytes = s.index_bytes + s.tile_bytes;
  if (s.tiles > 0) s.mean_tile_bytes = static_cast<double>(s.tile_bytes) / s.tiles;
  const double side_km = georef_.resolution * georef_.tile_cells / 1000.0;
  s.mapped_area_km2 = static_cast<double>(s.tiles) * side_km * side_km;
  const double bbox_tiles = static_cast<double>(tx1 - tx0 + 1) * static_cast<double>(ty1 - ty0 + 1);
  s.bounding_box_km2 = s.tiles > 0 ? bbox_tiles * side_km * side_km : 0.0;
  s.bytes_per_km2 = BytesPerKm2(s.total_bytes, s.tiles, georef_);
  if (s.bounding_box_km2 > 0.0) s.bytes_per_km2_bbox = s.total_bytes / s.bounding_box_km2;
  return s;
}

}  // namespace gridloc
