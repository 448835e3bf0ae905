// The likelihood field of an occupancy grid (include/gridloc/likelihood.hpp): a separable
// Gaussian-weighted max of the cell values, quantized to 16 bits.
#include "gridloc/likelihood.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include "gridloc/error.hpp"

namespace gridloc {

LikelihoodField MakeLikelihoodField(const Grid& grid, const LikelihoodOptions& options) {
  const GridGeometry& g = grid.geometry();
  if (g.cells() == 0 || static_cast<int64_t>(grid.value().size()) != g.cells())
    throw Error(ErrorCode::kInvalidArgument, "likelihood field: empty grid");
  if (!(options.sigma_cells > 0.0) || !std::isfinite(options.sigma_cells))
    throw Error(ErrorCode::kInvalidArgument, "likelihood field: sigma_cells must be > 0");
  if (options.radius_cells < 0 || options.radius_cells > 64)
    throw Error(ErrorCode::kInvalidArgument, "likelihood field: radius_cells must be in [0, 64]");
  const int r = options.radius_cells;
  // exp(-d^2 / 2 sigma^2) = gauss(dx) * gauss(dy): the max over the square factorizes.
  std::vector<float> gauss(r + 1);
  for (int d = 0; d <= r; ++d)
    gauss[d] = static_cast<float>(
        std::exp(-0.5 * d * d / (options.sigma_cells * options.sigma_cells)));
  const int w = g.width, h = g.height;
  std::vector<float> rows(static_cast<size_t>(g.cells()));
  const uint8_t* m = grid.value().data();
#pragma omp parallel for schedule(static)
  for (int y = 0; y < h; ++y) {
    const uint8_t* row = m + static_cast<int64_t>(y) * w;
    float* out = rows.data() + static_cast<int64_t>(y) * w;
    for (int x = 0; x < w; ++x) {
      float best = 0.0f;
      for (int dx = std::max(-r, -x); dx <= std::min(r, w - 1 - x); ++dx)
        best = std::max(best, static_cast<float>(row[x + dx]) * gauss[dx < 0 ? -dx : dx]);
      out[x] = best;
    }
  }
  LikelihoodField field;
  field.geometry = g;
  field.value.assign(static_cast<size_t>(g.cells()), 0);
  const float scale = static_cast<float>(LikelihoodField::kLikelihoodMax) / 255.0f;
#pragma omp parallel for schedule(static)
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      float best = 0.0f;
      for (int dy = std::max(-r, -y); dy <= std::min(r, h - 1 - y); ++dy)
        best = std::max(best, rows[static_cast<int64_t>(y + dy) * w + x] * gauss[dy < 0 ? -dy : dy]);
      const float q = std::rint(best * scale);
      field.value[static_cast<int64_t>(y) * w + x] = static_cast<uint16_t>(
          std::min(q, static_cast<float>(LikelihoodField::kLikelihoodMax)));
    }
  }
  return field;
}

}  // namespace gridloc
