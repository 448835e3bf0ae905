// gridloc::Grid and the small value helpers of types.hpp.
#include "gridloc/grid.hpp"

#include <cmath>
#include <numeric>

#include "common/rasterize.h"
#include "gridloc/error.hpp"
#include "gridloc/types.hpp"

namespace gridloc {

bool GridGeometry::operator==(const GridGeometry& o) const {
  return origin_x == o.origin_x && origin_y == o.origin_y && resolution == o.resolution &&
         width == o.width && height == o.height;
}

GridGeometry GridGeometry::Centered(double cx, double cy, double half_extent, double resolution) {
  GridGeometry g;
  g.resolution = resolution;
  const int n = static_cast<int>(std::ceil(2.0 * half_extent / resolution));
  g.width = g.height = n;
  g.origin_x = cx - 0.5 * n * resolution;
  g.origin_y = cy - 0.5 * n * resolution;
  return g;
}

void CheckGridGeometry(const GridGeometry& geometry) {
  if (!(geometry.resolution > 0.0) || geometry.width <= 0 || geometry.height <= 0)
    throw Error(ErrorCode::kInvalidArgument, "grid: resolution, width and height must be > 0");
  if (geometry.cells() > (int64_t{1} << 31) - 1)
    throw Error(ErrorCode::kInvalidArgument, "grid: more than 2^31 cells; use tiles");
  if (!std::isfinite(geometry.origin_x) || !std::isfinite(geometry.origin_y))
    throw Error(ErrorCode::kInvalidArgument, "grid: non-finite origin");
}

Grid::Grid(const GridGeometry& geometry, const GridOptions& options)
    : geometry_(geometry), options_(options) {
  CheckGridGeometry(geometry);
  if (options.min_points < 1 || !(options.gap_unit > 0.0) || !(options.knee > 0.0))
    throw Error(ErrorCode::kInvalidArgument, "grid: need min_points >= 1, gap_unit > 0, knee > 0");
  Clear();
}

void Grid::Clear() {
  const size_t n = static_cast<size_t>(cells());
  count_.assign(n, 0);
  weight_q_.assign(n, 0);
  zmax_q_.assign(n, GL_ZMAX_EMPTY);
  zmin_q_.assign(n, GL_ZMIN_EMPTY);
  value_.assign(n, 0);
  content_ = GridContent::kAccumulators;
}

void Grid::Merge(const Grid& other) {
  if (other.geometry_ != geometry_)
    throw Error(ErrorCode::kInvalidArgument, "grid: cannot merge grids of different geometry");
  if (values_only() || other.values_only())
    throw Error(ErrorCode::kInvalidArgument,
                "grid: cannot merge a grid read from a values-only map (its accumulators are "
                "stand-ins)");
  for (size_t c = 0; c < count_.size(); ++c) {
    count_[c] += other.count_[c];
    weight_q_[c] += other.weight_q_[c];
    zmax_q_[c] = std::max(zmax_q_[c], other.zmax_q_[c]);
    zmin_q_[c] = std::min(zmin_q_[c], other.zmin_q_[c]);
  }
}

int64_t Grid::TotalCount() const {
  return std::accumulate(count_.begin(), count_.end(), int64_t{0});
}

double Grid::TotalWeight() const {
  return static_cast<double>(std::accumulate(weight_q_.begin(), weight_q_.end(), int64_t{0})) /
         kWeightScale;
}

int64_t Grid::OccupiedCells() const {
  int64_t n = 0;
  for (uint8_t v : value_) n += v > 0;
  return n;
}

int64_t Grid::CellIndex(double x, double y) const {
  const double fx = std::floor((x - geometry_.origin_x) / geometry_.resolution);
  const double fy = std::floor((y - geometry_.origin_y) / geometry_.resolution);
  if (!(fx >= 0) || !(fy >= 0) || fx >= geometry_.width || fy >= geometry_.height) return -1;
  return static_cast<int64_t>(fy) * geometry_.width + static_cast<int64_t>(fx);
}

double Grid::HeightGap(int64_t cell) const {
  if (count_.at(cell) == 0) return 0.0;
  return (static_cast<double>(zmax_q_[cell]) - zmin_q_[cell]) / kHeightScale;
}

double Grid::WeightSum(int64_t cell) const { return weight_q_.at(cell) / kWeightScale; }

double WeightedCloud::TotalWeight() const {
  double s = 0.0;
  for (const auto& p : points) s += p.w;
  return s;
}

const char* RingSourceName(RingSource source) {
  switch (source) {
    case RingSource::kAuto:
      return "auto";
    case RingSource::kRingField:
      return "ring_field";
    case RingSource::kAzimuthWrap:
      return "azimuth_wrap";
    case RingSource::kElevation:
      return "elevation";
  }
  return "?";
}

}  // namespace gridloc
