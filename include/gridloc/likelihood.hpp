// The likelihood field that candidate poses are scored against (Guo §IV-B eq. 10): per cell of
// an occupancy grid a quantized likelihood L of a weighted point falling there.
#pragma once

#include <cstdint>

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
  GridGeometry geometry;           // the grid's geometry: same cells
  GridArray<uint16_t> value;       // L per cell, row-major like Grid::value()
  int64_t cells() const { return geometry.cells(); }
};

// Throws Error(kInvalidArgument) for an empty grid, sigma <= 0 or a radius outside [0, 64].
LikelihoodField MakeLikelihoodField(const Grid& grid, const LikelihoodOptions& options = {});

}  // namespace gridloc
