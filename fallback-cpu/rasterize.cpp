// CPU twin of kernels/rasterize.cl.
#include "fallback-cpu/atomics.hpp"
#include "fallback-cpu/cpu_kernels.hpp"

namespace gridloc::cpu {

void gl_rasterize_points(const GlRasterParams& p, const float* points4, int32_t* count,
                         int64_t* weight_q, int32_t* zmax_q, int32_t* zmin_q, int32_t* dropped) {
#pragma omp parallel for schedule(static)
  for (int i = 0; i < p.num_points; ++i) {
    const float* q = &points4[4 * i];
    gl_int zq;
    gl_long wq;
    const int cell = gl_raster_point(&p, q[0], q[1], q[2], q[3], &zq, &wq);
    if (cell < 0) {
      if (q[3] > 0.0f) AtomicAdd<int32_t>(dropped, 1);
      continue;
    }
    AtomicAdd<int32_t>(&count[cell], 1);
    AtomicAdd<int64_t>(&weight_q[cell], wq);
    AtomicMax<int32_t>(&zmax_q[cell], zq);
    AtomicMin<int32_t>(&zmin_q[cell], zq);
  }
}

void gl_finalize_grid(const GlFinalizeParams& p, const int32_t* count, const int64_t* weight_q,
                      const int32_t* zmax_q, const int32_t* zmin_q, uint8_t* value) {
#pragma omp parallel for schedule(static)
  for (int c = 0; c < p.num_cells; ++c)
    value[c] = static_cast<uint8_t>(gl_cell_value(&p, count[c], weight_q[c], zmax_q[c], zmin_q[c]));
}

}  // namespace gridloc::cpu
