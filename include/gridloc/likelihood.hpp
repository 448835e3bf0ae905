// The likelihood field that candidate poses are scored against (Guo §IV-B eq. 10): per cell of
// an occupancy grid a quantized likelihood L of a weighted point falling there.
#pragma once

#include <cstdint>
#include <vector>

#include "gridloc/grid.hpp"

namespace gridloc {

// L(c) = max over occupied cells q with |qx - cx|, |qy - cy| <= radius_cells of
//        M(q) / 255 * exp(-d^2 / (2 sigma^2)),  d = distance between the cell centres in cells,
// quantized to 0..kLikelihoodMax (L = round(kLikelihoodMax * ...)). A blurred occupancy grid
// that keeps the peak value of each wall cell (a max, not a sum, so a dense wall is not worth more
// than its own cells) and falls off like AMCL's z_hit term within a few cells. The Gaussian
// factorizes, so the max is separable: a row pass and a column pass of (2 radius + 1) taps each,
// O(cells * (4 radius + 2)) on the host.
struct LikelihoodOptions {
  double sigma_cells = 1.5;  // sigma of the fall-off, in cells
  int radius_cells = 4;      // neighbourhood half-size, in cells (about 2.5-3 sigma)
};

struct LikelihoodField {
  static constexpr int kLikelihoodMax = 65535;
  GridGeometry geometry;      // the grid's geometry: same cells
  GridArray<uint16_t> value;  // L per cell, row-major like Grid::value()
  int64_t cells() const { return geometry.cells(); }
};

// Throws Error(kInvalidArgument) for an empty grid, sigma <= 0 or a radius outside [0, 64].
LikelihoodField MakeLikelihoodField(const Grid& grid, const LikelihoodOptions& options = {});
// The same from the cell values M of a grid of this geometry (geometry.cells() of them, row-major;
// MapManager::SubmapValues).
LikelihoodField MakeLikelihoodField(const GridGeometry& geometry, const GridArray<uint8_t>& value,
                                    const LikelihoodOptions& options = {});
// The same into `field`, its array reused (a localizer's previous submap's: no fresh pages to
// fault in, which took 0.6-1.0 ms of a 1 201^2 field's 4.4-4.8 ms).
void MakeLikelihoodField(const GridGeometry& geometry, const GridArray<uint8_t>& value,
                         const LikelihoodOptions& options, LikelihoodField* field);
// Rows y0 .. y1 - 1 of that field into `field` (its geometry set, its array sized to the cells
// where it holds another number; the other rows left as they are): the same values bit for bit,
// so that a field can be built a slice of rows at a time (a localizer's next submap, over the
// frames before it is needed). Also throws for rows outside 0 <= y0 <= y1 <= geometry.height.
void MakeLikelihoodFieldRows(const GridGeometry& geometry, const GridArray<uint8_t>& value,
                             const LikelihoodOptions& options, int y0, int y1,
                             LikelihoodField* field);

// The precomputation grids of branch-and-bound matching (Hess et al. 2016, Guo §IV-A): level h
// holds, for every cell offset x of a search node, the max of L over the 2^h x 2^h block of the
// field starting there, at full resolution (a sliding-window max, not a 2x2 pyramid: a node at
// any offset then bounds all of its children exactly). Level h has pad = 2^h - 1 extra cells on
// the low side of each axis, so blocks that start outside the field still see the part inside:
// value at (X, Y) = max of L(x, y) over x in [X - pad, X], y in [Y - pad, Y] (0 outside).
struct LikelihoodLevel {
  int pad = 0;                // 2^h - 1
  int width = 0, height = 0;  // field width + pad, field height + pad
  GridArray<uint16_t> value;  // row-major, width x height
};

struct LikelihoodPyramid {
  GridGeometry geometry;                // the level-0 field's geometry
  std::vector<LikelihoodLevel> levels;  // levels[0] is the field itself (pad 0)
  int depth() const { return static_cast<int>(levels.size()) - 1; }
};

// The field on cells `factor` times larger (same origin; the last row and column may be
// partial): each coarse cell holds the max of its fine cells, so a score on it bounds the fine
// score of the same pose from above. Throws Error(kInvalidArgument) for an empty field or a
// factor outside [1, 64].
LikelihoodField CoarsenField(const LikelihoodField& field, int factor);

// Levels 0..depth of `field`. Throws Error(kInvalidArgument) for an empty field or a depth
// outside [0, 12].
LikelihoodPyramid MakeLikelihoodPyramid(const LikelihoodField& field, int depth);

}  // namespace gridloc
