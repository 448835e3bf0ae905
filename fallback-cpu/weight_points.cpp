// CPU twin of kernels/weight_points.cl.
#include "fallback-cpu/atomics.hpp"
#include "fallback-cpu/cpu_kernels.hpp"

namespace gridloc::cpu {

void gl_range_image_scatter(const GlWeightParams& p, const float* points, const int32_t* rows,
                            const float* border_xy, uint64_t* image) {
#pragma omp parallel for schedule(static)
  for (int i = 0; i < p.num_points; ++i) {
    gl_ulong key;
    const int cell = gl_scatter_key(&p, points[4 * i], points[4 * i + 1], points[4 * i + 2],
                                    rows[i], i, border_xy, &key);
    if (cell >= 0) AtomicMin<uint64_t>(&image[cell], key);
  }
}

void gl_weight_points(const GlWeightParams& p, const float* points, const uint64_t* image,
                      const float* row_params, float* out4, uint8_t* flags) {
  const int cells = p.num_rows * p.azimuth_bins;
#pragma omp parallel for schedule(static)
  for (int cell = 0; cell < cells; ++cell) {
    const int row = cell / p.azimuth_bins;
    const int col = cell - row * p.azimuth_bins;
    flags[cell] = static_cast<uint8_t>(
        gl_weight_cell(&p, row_params, points, image, row, col, &out4[4 * cell]));
  }
}

}  // namespace gridloc::cpu
