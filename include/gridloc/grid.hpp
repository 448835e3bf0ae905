// The occupancy grid of Guo Algorithm 1: per-cell fixed-point accumulators (point count, weight
// sum, max and min height) that merge exactly in any order, and the 8-bit cell values M.
#pragma once

#include <cstdint>
#include <cstdlib>
#include <new>
#include <vector>

namespace gridloc {

// Page-aligned storage for grid arrays, so that an OpenCL device sharing host memory (PoCL,
// integrated GPUs) can work on them in place without copying.
template <typename T>
struct PageAlignedAllocator {
  using value_type = T;
  static constexpr size_t kAlignment = 4096;
  PageAlignedAllocator() = default;
  template <typename U>
  PageAlignedAllocator(const PageAlignedAllocator<U>&) {}
  T* allocate(size_t n) {
    const size_t bytes = (n * sizeof(T) + kAlignment - 1) / kAlignment * kAlignment;
    void* p = std::aligned_alloc(kAlignment, bytes == 0 ? kAlignment : bytes);
    if (p == nullptr) throw std::bad_alloc();
    return static_cast<T*>(p);
  }
  void deallocate(T* p, size_t) { std::free(p); }
  template <typename U>
  bool operator==(const PageAlignedAllocator<U>&) const {
    return true;
  }
  template <typename U>
  bool operator!=(const PageAlignedAllocator<U>&) const {
    return false;
  }
};
template <typename T>
using GridArray = std::vector<T, PageAlignedAllocator<T>>;

// Placement of a grid in the map frame: cell (ix, iy) covers
// [origin_x + ix * resolution, origin_x + (ix + 1) * resolution) and likewise in y.
// Cells are stored row-major, row iy = 0 at origin_y (y up).
struct GridGeometry {
  double origin_x = 0.0;  // metres, map frame
  double origin_y = 0.0;
  double resolution = 0.1;  // metres per cell
  int width = 0;            // cells along x
  int height = 0;           // cells along y

  int64_t cells() const { return static_cast<int64_t>(width) * height; }
  bool operator==(const GridGeometry& o) const;
  bool operator!=(const GridGeometry& o) const { return !(*this == o); }
  // A grid of `resolution` covering the square of half-size `half_extent` around (cx, cy).
  static GridGeometry Centered(double cx, double cy, double half_extent, double resolution);
};

// The cell value M = f(heightGap, weightSum) (Guo Algorithm 1). With
// s = heightGap / gap_unit + weightSum: M = 0 for cells under min_points points (free),
// otherwise M = 1 + floor(254 s / (s + knee)), monotone increasing in both arguments and
// saturating at 255; computed in integer arithmetic so every backend yields the same byte.
struct GridOptions {
  int min_points = 2;     // T_cell
  double gap_unit = 1.0;  // metres of height gap worth one unit of weight
  double knee = 1.0;      // s at which M reaches the middle of its range
};

// What the accumulators of a grid hold. Rasterizing builds real accumulators; a tile read from a
// values-only map (MapWriteOptions::values_only, docs/MAP_FORMAT.md) holds exact cell values M
// over stand-in accumulators: every cell with M > 0 has count = min_points, weight_q = 0,
// zmin_q = 0 and zmax_q = its height gap (quantized to 8 bits; kValuesAndGaps) or 0 (kValues),
// every other cell is empty. Such a grid is for matching only: Merge, Engine::Rasterize and
// Engine::Finalize refuse it, and MapStore::Write stores it only as a values-only map. The order
// of the enumerators is from more to less information.
enum class GridContent : uint8_t {
  kAccumulators = 0,   // the real sums; value() is f of them (after Engine::Finalize)
  kValuesAndGaps = 1,  // exact values, height gaps to 1/64 m (< 2 m) or 1/4 m, no weights
  kValues = 2,         // exact values only
};

// Throws Error(kInvalidArgument) for a geometry no Grid takes: resolution, width or height not
// > 0, 2^31 cells or more, a non-finite origin.
void CheckGridGeometry(const GridGeometry& geometry);

class Grid {
 public:
  // Fixed-point scales of the accumulators.
  static constexpr double kHeightScale = 4096.0;   // units per metre
  static constexpr double kWeightScale = 65536.0;  // units per unit of weight

  Grid() = default;
  explicit Grid(const GridGeometry& geometry, const GridOptions& options = {});

  const GridGeometry& geometry() const { return geometry_; }
  const GridOptions& options() const { return options_; }
  int64_t cells() const { return geometry_.cells(); }

  // What the accumulators hold (kAccumulators unless read from a values-only map).
  GridContent content() const { return content_; }
  bool values_only() const { return content_ != GridContent::kAccumulators; }
  // Declares what the cells hold (MapStore sets it on the tiles it decodes). Setting
  // kAccumulators on a values-only grid makes its stand-ins look real: only for a grid whose
  // cells were all rewritten since.
  void set_content(GridContent content) { content_ = content; }

  // Empties every cell (values and accumulators); the grid then holds kAccumulators.
  void Clear();
  // Adds another grid's accumulators (max of max, min of min, sum of sums and counts). Both must
  // have the same geometry and hold kAccumulators (Error kInvalidArgument otherwise). Values need
  // Engine::Finalize.
  void Merge(const Grid& other);

  // Accumulators, row-major, one entry per cell.
  GridArray<int32_t>& count() { return count_; }
  GridArray<int64_t>& weight_q() { return weight_q_; }
  GridArray<int32_t>& zmax_q() { return zmax_q_; }
  GridArray<int32_t>& zmin_q() { return zmin_q_; }
  GridArray<uint8_t>& value() { return value_; }
  const GridArray<int32_t>& count() const { return count_; }
  const GridArray<int64_t>& weight_q() const { return weight_q_; }
  const GridArray<int32_t>& zmax_q() const { return zmax_q_; }
  const GridArray<int32_t>& zmin_q() const { return zmin_q_; }
  const GridArray<uint8_t>& value() const { return value_; }

  int64_t TotalCount() const;
  double TotalWeight() const;     // sum of all weights, in weight units
  int64_t OccupiedCells() const;  // cells with M > 0 (after Finalize)
  // Cell of a map-frame point, or -1 outside.
  int64_t CellIndex(double x, double y) const;
  // Height gap (m) and weight sum of a cell.
  double HeightGap(int64_t cell) const;
  double WeightSum(int64_t cell) const;

 private:
  GridGeometry geometry_;
  GridOptions options_;
  GridArray<int32_t> count_;
  GridArray<int64_t> weight_q_;
  GridArray<int32_t> zmax_q_;
  GridArray<int32_t> zmin_q_;
  GridArray<uint8_t> value_;
  GridContent content_ = GridContent::kAccumulators;
};

// What one rasterization did with its points.
struct RasterStats {
  int64_t points = 0;      // weighted points given
  int64_t rasterized = 0;  // landed in a cell
  int64_t outside = 0;     // positive weight but outside the grid
};

}  // namespace gridloc
