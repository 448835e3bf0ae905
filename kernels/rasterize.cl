/* Grid rasterization (Guo Algorithm 1) with fixed-point integer atomics, and the cell values.
 * CPU twin: fallback-cpu/rasterize.cpp; the per-item math is in common/rasterize.h. */
#pragma OPENCL EXTENSION cl_khr_int64_base_atomics : enable
#pragma OPENCL FP_CONTRACT OFF

#include "common/rasterize.h"

/* One work-item per weighted point: count, weight sum, max and min height of its cell.
 * dropped[0] counts points with positive weight that fall outside the grid. */
__kernel void gl_rasterize_points(const GlRasterParams p, __global const float4* points,
                                  __global int* count, __global long* weight_q,
                                  __global int* zmax_q, __global int* zmin_q,
                                  __global int* dropped) {
  const int i = get_global_id(0);
  if (i >= p.num_points) return;
  const float4 q = points[i];
  int zq;
  long wq;
  const int cell = gl_raster_point(&p, q.x, q.y, q.z, q.w, &zq, &wq);
  if (cell < 0) {
    if (q.w > 0.0f) atomic_inc(dropped);
    return;
  }
  atomic_inc(&count[cell]);
  atom_add(&weight_q[cell], wq);
  atomic_max(&zmax_q[cell], zq);
  atomic_min(&zmin_q[cell], zq);
}

/* One work-item per grid cell: M = f(heightGap, weightSum), 0 for cells under T_cell points. */
__kernel void gl_finalize_grid(const GlFinalizeParams p, __global const int* count,
                               __global const long* weight_q, __global const int* zmax_q,
                               __global const int* zmin_q, __global uchar* value) {
  const int c = get_global_id(0);
  if (c >= p.num_cells) return;
  value[c] = (uchar)gl_cell_value(&p, count[c], weight_q[c], zmax_q[c], zmin_q[c]);
}
