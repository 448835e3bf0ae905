// The likelihood field of an occupancy grid (include/gridloc/likelihood.hpp): a separable
// Gaussian-weighted max of the cell values, quantized to 16 bits.
#include "gridloc/likelihood.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "gridloc/error.hpp"

namespace gridloc {
namespace {

// out[x] = max(out[x], src[k][x] * weight[k] over k < n) for x < count, four rows a pass: one
// store of out per four products (a store per product held the passes to the store rate).
void MaxOfProducts(float* __restrict out, const float* const* src, const float* weight, int n,
                   int count) {
  int k = 0;
  for (; k + 4 <= n; k += 4) {
    const float* __restrict a = src[k];
    const float* __restrict b = src[k + 1];
    const float* __restrict c = src[k + 2];
    const float* __restrict d = src[k + 3];
    const float wa = weight[k], wb = weight[k + 1], wc = weight[k + 2], wd = weight[k + 3];
    for (int x = 0; x < count; ++x)
      out[x] = std::max(out[x],
                        std::max(std::max(a[x] * wa, b[x] * wb), std::max(c[x] * wc, d[x] * wd)));
  }
  for (; k < n; ++k) {
    const float* __restrict a = src[k];
    const float wa = weight[k];
    for (int x = 0; x < count; ++x) out[x] = std::max(out[x], a[x] * wa);
  }
}

}  // namespace

LikelihoodField MakeLikelihoodField(const Grid& grid, const LikelihoodOptions& options) {
  return MakeLikelihoodField(grid.geometry(), grid.value(), options);
}

LikelihoodField MakeLikelihoodField(const GridGeometry& g, const GridArray<uint8_t>& value,
                                    const LikelihoodOptions& options) {
  LikelihoodField field;
  MakeLikelihoodField(g, value, options, &field);
  return field;
}

void MakeLikelihoodField(const GridGeometry& g, const GridArray<uint8_t>& value,
                         const LikelihoodOptions& options, LikelihoodField* field) {
  MakeLikelihoodFieldRows(g, value, options, 0, g.height, field);
}

void MakeLikelihoodFieldRows(const GridGeometry& g, const GridArray<uint8_t>& value,
                             const LikelihoodOptions& options, int y0, int y1,
                             LikelihoodField* field) {
  if (g.cells() == 0 || static_cast<int64_t>(value.size()) != g.cells())
    throw Error(ErrorCode::kInvalidArgument, "likelihood field: empty grid");
  if (!(options.sigma_cells > 0.0) || !std::isfinite(options.sigma_cells))
    throw Error(ErrorCode::kInvalidArgument, "likelihood field: sigma_cells must be > 0");
  if (options.radius_cells < 0 || options.radius_cells > 64)
    throw Error(ErrorCode::kInvalidArgument, "likelihood field: radius_cells must be in [0, 64]");
  if (y0 < 0 || y1 < y0 || y1 > g.height)
    throw Error(ErrorCode::kInvalidArgument,
                "likelihood field: rows " + std::to_string(y0) + " .. " + std::to_string(y1) +
                    " are not within the grid's " + std::to_string(g.height));
  const int r = options.radius_cells;
  // exp(-d^2 / 2 sigma^2) = gauss(dx) * gauss(dy): the max over the square factorizes.
  std::vector<float> gauss(r + 1);
  for (int d = 0; d <= r; ++d)
    gauss[d] =
        static_cast<float>(std::exp(-0.5 * d * d / (options.sigma_cells * options.sigma_cells)));
  const int w = g.width, h = g.height;
  field->geometry = g;
  field->value.resize(static_cast<size_t>(g.cells()));  // (not filled: each row's slice writes it)
  if (y0 == y1) return;
  const float scale = static_cast<float>(LikelihoodField::kLikelihoodMax) / 255.0f;
  // Blocks of output rows, each with a ring of the 2 r + 1 row-pass rows its rows need (2 r rows
  // computed twice at a block's start), so the row pass's floats stay in the cache instead of
  // making a float copy of the whole grid. Both passes take four offsets at a time over a whole
  // row (MaxOfProducts: contiguous, so the loops vectorize; the row pass reads its cells with r
  // zeros on each side); the maxima of the same products in any order are the same floats. At
  // most kBlockRows rows a block, and a multiple of the threads' number of blocks of equal size
  // (a slice of 300 rows in 128-row blocks on 2 threads left one waiting for a third of it).
  const int taps = 2 * r + 1;
  constexpr int kBlockRows = 128;
  const int rows = y1 - y0, threads = std::max(1, omp_get_max_threads());
  const int blocks =
      (std::max(threads, (rows + kBlockRows - 1) / kBlockRows) + threads - 1) / threads * threads;
  const int block_rows = (rows + blocks - 1) / blocks;
  const uint8_t* m = value.data();
  std::vector<float> weight_x(taps);
  for (int dx = -r; dx <= r; ++dx) weight_x[dx + r] = gauss[dx < 0 ? -dx : dx];
#pragma omp parallel
  {
    std::vector<float> ring(static_cast<size_t>(taps) * w), cells(w + 2 * r, 0.0f), best(w),
        weight_y(taps);
    std::vector<const float*> src(taps);
    for (int k = 0; k < taps; ++k) src[k] = cells.data() + k;  // cell x + k - r at x
    const auto row_pass = [&](int y) {
      const uint8_t* __restrict row = m + static_cast<int64_t>(y) * w;
      float* __restrict c = cells.data() + r;
      for (int x = 0; x < w; ++x) c[x] = static_cast<float>(row[x]);
      float* out = ring.data() + static_cast<int64_t>(y % taps) * w;
      std::fill(out, out + w, 0.0f);
      MaxOfProducts(out, src.data(), weight_x.data(), taps, w);
    };
    std::vector<const float*> ring_rows(taps);
#pragma omp for schedule(dynamic, 1)
    for (int block = 0; block < blocks; ++block) {
      const int b0 = y0 + block * block_rows, b1 = std::min(y1, b0 + block_rows);
      int next = std::max(0, b0 - r);  // the next row for the ring
      for (int y = b0; y < b1; ++y) {
        const int lo = std::max(0, y - r), hi = std::min(h - 1, y + r);
        for (; next <= hi; ++next) row_pass(next);
        float* __restrict b = best.data();
        std::fill(b, b + w, 0.0f);
        int n = 0;
        for (int yy = lo; yy <= hi; ++yy, ++n) {
          ring_rows[n] = ring.data() + static_cast<int64_t>(yy % taps) * w;
          weight_y[n] = gauss[yy < y ? y - yy : yy - y];
        }
        MaxOfProducts(b, ring_rows.data(), weight_y.data(), n, w);
        uint16_t* out = field->value.data() + static_cast<int64_t>(y) * w;
        for (int x = 0; x < w; ++x)
          out[x] = static_cast<uint16_t>(std::min(
              std::rint(b[x] * scale), static_cast<float>(LikelihoodField::kLikelihoodMax)));
      }
    }
  }
}

LikelihoodField CoarsenField(const LikelihoodField& field, int factor) {
  const GridGeometry& g = field.geometry;
  if (g.cells() == 0 || static_cast<int64_t>(field.value.size()) != g.cells())
    throw Error(ErrorCode::kInvalidArgument, "coarsen field: empty field");
  if (factor < 1 || factor > 64)
    throw Error(ErrorCode::kInvalidArgument, "coarsen field: factor must be in [1, 64]");
  LikelihoodField out;
  out.geometry = g;
  out.geometry.resolution = g.resolution * factor;
  out.geometry.width = (g.width + factor - 1) / factor;
  out.geometry.height = (g.height + factor - 1) / factor;
  out.value.assign(static_cast<size_t>(out.geometry.cells()), 0);
  for (int y = 0; y < g.height; ++y)
    for (int x = 0; x < g.width; ++x) {
      uint16_t& v = out.value[static_cast<int64_t>(y / factor) * out.geometry.width + x / factor];
      v = std::max(v, field.value[static_cast<int64_t>(y) * g.width + x]);
    }
  return out;
}

LikelihoodPyramid MakeLikelihoodPyramid(const LikelihoodField& field, int depth) {
  const GridGeometry& g = field.geometry;
  if (g.cells() == 0 || static_cast<int64_t>(field.value.size()) != g.cells())
    throw Error(ErrorCode::kInvalidArgument, "likelihood pyramid: empty field");
  if (depth < 0 || depth > 12)
    throw Error(ErrorCode::kInvalidArgument, "likelihood pyramid: depth must be in [0, 12]");
  LikelihoodPyramid pyr;
  pyr.geometry = g;
  pyr.levels.resize(depth + 1);
  pyr.levels[0].width = g.width;
  pyr.levels[0].height = g.height;
  pyr.levels[0].value.assign(field.value.begin(), field.value.end());
  // Level h from level h - 1 by doubling: with s = 2^(h-1), the block ending at (X, Y) is the
  // union of the four level h - 1 blocks ending at X or X - s and Y or Y - s (indices outside
  // the level hold blocks wholly outside the field: 0). Three maxima per cell and level.
  for (int h = 1; h <= depth; ++h) {
    const LikelihoodLevel& in = pyr.levels[h - 1];
    LikelihoodLevel& lv = pyr.levels[h];
    const int s = 1 << (h - 1);
    lv.pad = 2 * s - 1;
    lv.width = g.width + lv.pad;
    lv.height = g.height + lv.pad;
    lv.value.assign(static_cast<size_t>(lv.width) * lv.height, 0);
    const int iw = in.width, ih = in.height, ow = lv.width;
#pragma omp parallel
    {
      std::vector<uint16_t> both(static_cast<size_t>(iw));
#pragma omp for schedule(static)
      for (int y = 0; y < lv.height; ++y) {
        const uint16_t* __restrict r0 =
            y < ih ? in.value.data() + static_cast<int64_t>(y) * iw : nullptr;
        const uint16_t* __restrict r1 =
            y >= s ? in.value.data() + static_cast<int64_t>(y - s) * iw : nullptr;
        uint16_t* __restrict b = both.data();
        if (r0 && r1)
          for (int x = 0; x < iw; ++x) b[x] = std::max(r0[x], r1[x]);
        else
          std::copy(r0 ? r0 : r1, (r0 ? r0 : r1) + iw, b);
        uint16_t* __restrict out = lv.value.data() + static_cast<int64_t>(y) * ow;
        for (int x = 0; x < s; ++x) out[x] = b[x];
        for (int x = s; x < iw; ++x) out[x] = std::max(b[x], b[x - s]);
        for (int x = iw; x < ow; ++x) out[x] = b[x - s];
      }
    }
  }
  return pyr;
}

}  // namespace gridloc
