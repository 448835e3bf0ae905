/* Grid rasterization, shared by kernels/rasterize.cl and fallback-cpu/rasterize.cpp (Guo
 * Algorithm 1): the parameter blocks, the fixed-point quantization of a weighted point into its
 * cell and the integer cell-value function M = f(heightGap, weightSum). */
#ifndef GRIDLOC_KERNELS_COMMON_RASTERIZE_H_
#define GRIDLOC_KERNELS_COMMON_RASTERIZE_H_

#include "common/cl_compat.h"

/* Fixed-point scales: heights in 1/4096 m (int32 covers +-524 km), weights in 1/65536. Integer
 * atomics on these make a grid bit-identical on every device and in every order of points. */
#define GL_HEIGHT_SCALE 4096.0f
#define GL_WEIGHT_SCALE 65536.0f
#define GL_ZMAX_EMPTY (-2147483647 - 1)
#define GL_ZMIN_EMPTY 2147483647

/* One rasterization launch: points (x, y, z, w) in the sensor frame, the row-major 3x4 transform
 * T_frame_sensor into the metres of a lattice frame whose cell (0,0) has its lower-left corner at
 * the frame origin, and the grid's place on that lattice: its cell (0,0) is lattice cell
 * (cell_x0, cell_y0). Tiles of one map share the frame, so every point lands in exactly one. */
typedef struct {
  float t[12];
  float inv_resolution; /* cells per metre */
  gl_int width;         /* cells along x */
  gl_int height;        /* cells along y */
  gl_int num_points;
  gl_int cell_x0;       /* lattice cell of the grid's cell (0,0); |offsets| < 2^24 */
  gl_int cell_y0;
} GlRasterParams;

/* Cell value f: s = heightGap[m] * gap_per_m + weightSum, both in weight units (1/65536);
 * M = 0 for a free cell (count < min_points), else 1 + 254 s / (s + knee). Monotone in both
 * arguments, integer-only so that every device computes the same byte. */
typedef struct {
  gl_long gap_per_m; /* weight units per metre of height gap */
  gl_long knee;      /* s at which M is half way, in weight units */
  gl_int min_points; /* T_cell */
  gl_int num_cells;
} GlFinalizeParams;

/* Quantizes point i: its cell index (or -1 outside the grid or with w <= 0), height and weight in
 * fixed point. Plain multiplies and adds only: with contraction off they round identically. */
GL_INLINE gl_int gl_raster_point(const GlRasterParams* p, float x, float y, float z, float w,
                                 gl_int* zq, gl_long* wq) {
  if (!(w > 0.0f)) return -1;
  float gx = p->t[0] * x + p->t[1] * y + p->t[2] * z + p->t[3];
  float gy = p->t[4] * x + p->t[5] * y + p->t[6] * z + p->t[7];
  float gz = p->t[8] * x + p->t[9] * y + p->t[10] * z + p->t[11];
  float fx = GL_FLOORF(gx * p->inv_resolution) - (float)p->cell_x0; /* exact: integers < 2^24 */
  float fy = GL_FLOORF(gy * p->inv_resolution) - (float)p->cell_y0;
  if (!(fx >= 0.0f) || !(fy >= 0.0f) || !(fx < (float)p->width) || !(fy < (float)p->height))
    return -1;
  float hz = GL_RINTF(gz * GL_HEIGHT_SCALE);
  if (!(hz > -2147483000.0f) || !(hz < 2147483000.0f)) return -1;
  *zq = (gl_int)hz;
  *wq = (gl_long)GL_RINTF(w * GL_WEIGHT_SCALE);
  return (gl_int)fy * p->width + (gl_int)fx;
}

/* Guo Algorithm 1, second loop: the 8-bit value of one cell from its accumulators. */
GL_INLINE gl_uint gl_cell_value(const GlFinalizeParams* p, gl_int count, gl_long weight_q,
                                gl_int zmax_q, gl_int zmin_q) {
  if (count < p->min_points || count <= 0) return 0;
  gl_long gap_q = (gl_long)zmax_q - (gl_long)zmin_q; /* 1/4096 m */
  gl_long s = (gap_q * p->gap_per_m) / 4096 + (weight_q > 0 ? weight_q : 0);
  return (gl_uint)(1 + (254 * s) / (s + p->knee));
}

#endif /* GRIDLOC_KERNELS_COMMON_RASTERIZE_H_ */
