/* Point weighting (Guo §III-A eqs. 1-4, Rohde §III-A): range-image scatter, then per-cell weights.
 * CPU twin: fallback-cpu/weight_points.cpp; the per-item math is in common/weight_points.h. */
#pragma OPENCL EXTENSION cl_khr_int64_base_atomics : enable
#pragma OPENCL EXTENSION cl_khr_int64_extended_atomics : enable
#pragma OPENCL FP_CONTRACT OFF

#include "common/weight_points.h"

/* One work-item per scan point: keep the nearest point of each range-image cell (atomic min of
 * the packed range/index key; the image is filled with GL_EMPTY_KEY before the launch). */
__kernel void gl_range_image_scatter(const GlWeightParams p, __global const float* points,
                                     __global const int* rows, __global const float* border_xy,
                                     __global ulong* image) {
  const int i = get_global_id(0);
  if (i >= p.num_points) return;
  ulong key;
  const int cell = gl_scatter_key(&p, points[4 * i], points[4 * i + 1], points[4 * i + 2], rows[i],
                                  i, border_xy, &key);
  if (cell >= 0) atom_min(&image[cell], key);
}

/* One work-item per range-image cell (row-major, rows = beams by elevation): the weighted point
 * (x, y, z, w) of the cell, or zeros, and its flags (GL_CELL_*). */
__kernel void gl_weight_points(const GlWeightParams p, __global const float* points,
                               __global const ulong* image, __global const float* row_params,
                               __global float4* out, __global uchar* flags) {
  const int cell = get_global_id(0);
  if (cell >= p.num_rows * p.azimuth_bins) return;
  const int row = cell / p.azimuth_bins;
  const int col = cell - row * p.azimuth_bins;
  float o[4];
  const int f = gl_weight_cell(&p, row_params, points, image, row, col, o);
  out[cell] = (float4)(o[0], o[1], o[2], o[3]);
  flags[cell] = (uchar)f;
}
