/* Point weighting, shared by kernels/weight_points.cl and fallback-cpu/weight_points.cpp:
 * the parameter block and the per-item math of the range-image scatter and both extractors
 * (Guo §III-A ring compression, eqs. 1-4; Rohde §III-A vertical-surface normals). */
#ifndef GRIDLOC_KERNELS_COMMON_WEIGHT_POINTS_H_
#define GRIDLOC_KERNELS_COMMON_WEIGHT_POINTS_H_

#include "common/cl_compat.h"

#define GL_EXTRACT_RING 1
#define GL_EXTRACT_VERTICAL 2
#define GL_EXTRACT_ALL 4 /* every return is vertical structure (a 2D scanner) */

/* Per-cell flags written by gl_weight_points (one byte per range-image cell). */
#define GL_CELL_OCCUPIED 1
#define GL_CELL_RING 2
#define GL_CELL_VERTICAL 4

/* Empty range-image cell: no point scattered into it. */
#define GL_EMPTY_KEY 0xFFFFFFFFFFFFFFFFUL

/* Parameters of one weighting launch. All lengths in metres, sensor frame (x fwd, y left, z up). */
typedef struct {
  gl_int num_points;   /* points in the scan */
  gl_int num_rows;     /* range-image rows = beams, sorted by ascending elevation */
  gl_int azimuth_bins; /* range-image columns over 360 degrees */
  gl_int extractors;   /* GL_EXTRACT_RING | GL_EXTRACT_VERTICAL | GL_EXTRACT_ALL */
  float mount_height;  /* h: sensor height above the ground plane */
  float alpha;         /* feature when alpha * dr_plane <= dr < beta_row * dr_plane (Guo eq. 3) */
  float min_range2;    /* squared horizontal+vertical range limits */
  float max_range2;
  float neighbor_abs; /* normal neighbours must lie within neighbor_abs + neighbor_rel*range */
  float neighbor_rel;
  float max_normal_z;    /* |n_z| <= sin(max angle of the normal from horizontal) */
  float vertical_weight; /* weight of a vertical-surface point */
  float range_quant;     /* squared range -> integer key units (keys must fit 32 bits) */
  float min_height;      /* ring features need z + h >= min_height */
  float min_tangent_z;   /* vertical: the across-beam tangent within the angle of vertical */
  gl_int pad0;
  gl_int pad1;
} GlWeightParams;

/* atan2 in (-pi, pi] from a degree-9 odd polynomial of the octant-reduced ratio (max error about
 * 1e-5 rad): plain arithmetic, so every device computes the same value, and much faster than the
 * OpenCL builtin on PoCL. */
GL_INLINE float gl_fast_atan2(float y, float x) {
  const float kPi = 3.14159265358979323846f;
  const float kHalfPi = 1.57079632679489661923f;
  float ax = GL_FABSF(x), ay = GL_FABSF(y);
  float mx = ax > ay ? ax : ay;
  float mn = ax > ay ? ay : ax;
  if (mx == 0.0f) return 0.0f;
  float z = mn / mx;
  float z2 = z * z;
  float r = z * (0.99986600f +
                 z2 * (-0.33029950f + z2 * (0.18014100f + z2 * (-0.08513300f + z2 * 0.02083510f))));
  if (ay > ax) r = kHalfPi - r;
  if (x < 0.0f) r = kPi - r;
  return y < 0.0f ? -r : r;
}

/* Range-image column of a point: first guess from gl_fast_atan2, then corrected with exact cross
 * products against the column borders `border_xy` (2 * (azimuth_bins + 1) floats, border b at angle
 * -pi + 2 pi b / bins), so every device agrees on the column whatever the first guess.
 * Returns -1 for a point on the z axis. */
GL_INLINE gl_int gl_azimuth_column(float x, float y, gl_int bins,
                                   GL_GLOBAL const float* border_xy) {
  if (x == 0.0f && y == 0.0f) return -1;
  const float kTwoPi = 6.28318530717958647692f;
  const float kPi = 3.14159265358979323846f;
  gl_int c = (gl_int)GL_FLOORF((gl_fast_atan2(y, x) + kPi) * ((float)bins / kTwoPi));
  if (c < 0) c = 0;
  if (c >= bins) c = bins - 1;
  /* Point is in column c iff it is counter-clockwise of border c and clockwise of border c+1. */
  for (int iter = 0; iter < 4; ++iter) {
    float lo = border_xy[2 * c] * y - border_xy[2 * c + 1] * x;
    float hi = border_xy[2 * (c + 1)] * y - border_xy[2 * (c + 1) + 1] * x;
    if (lo < 0.0f && c > 0) {
      c -= 1;
    } else if (hi >= 0.0f && c < bins - 1) {
      c += 1;
    } else {
      break;
    }
  }
  return c;
}

/* Range-image cell and the scatter key of point i (-1 when the point takes no cell). The key packs
 * the quantized squared range above the point index, so an atomic min keeps the nearest point of a
 * cell and breaks ties by the lower index, identically on every device. */
GL_INLINE gl_int gl_scatter_key(const GlWeightParams* p, float x, float y, float z, gl_int row,
                                gl_int index, GL_GLOBAL const float* border_xy, gl_ulong* key) {
  if (row < 0 || row >= p->num_rows) return -1;
  float r2 = x * x + y * y + z * z;
  if (!(r2 >= p->min_range2) || !(r2 <= p->max_range2)) return -1;
  gl_int col = gl_azimuth_column(x, y, p->azimuth_bins, border_xy);
  if (col < 0) return -1;
  gl_uint q = (gl_uint)(r2 * p->range_quant);
  *key = ((gl_ulong)q << 32) | (gl_ulong)(gl_uint)index;
  return row * p->azimuth_bins + col;
}

/* Index of the point in cell (row, col), or -1 (empty or outside the image). Columns wrap. */
GL_INLINE gl_int gl_cell_point(const GlWeightParams* p, GL_GLOBAL const gl_ulong* image, gl_int row,
                               gl_int col) {
  if (row < 0 || row >= p->num_rows) return -1;
  if (col < 0) col += p->azimuth_bins;
  if (col >= p->azimuth_bins) col -= p->azimuth_bins;
  gl_ulong k = image[row * p->azimuth_bins + col];
  if (k == GL_EMPTY_KEY) return -1;
  return (gl_int)(gl_uint)(k & 0xFFFFFFFFUL);
}

/* Nearest populated cell of row `row` at column col, col-1 or col+1 (beams of one sensor are not
 * exactly aligned in azimuth, and columns may be empty). */
GL_INLINE gl_int gl_row_neighbor(const GlWeightParams* p, GL_GLOBAL const gl_ulong* image,
                                 gl_int row, gl_int col) {
  gl_int j = gl_cell_point(p, image, row, col);
  if (j < 0) j = gl_cell_point(p, image, row, col - 1);
  if (j < 0) j = gl_cell_point(p, image, row, col + 1);
  return j;
}

/* Guo eqs. (2)-(4) for the point of row i+1 (the outer ring): its horizontal spacing dr to the
 * ring of row i below it, compared with row_params[2i] = dr_plane_i = h (cot th_{i+1} - cot th_i)
 * (0 when row i is not used) and the row's upper bound row_params[2i+1] = beta_i. An obstacle lifts
 * the outer ring and compresses the spacing. The feature point is the outer one, so the lowest
 * point on a wall or on top of a curb is the one weighted; the weight is (1 - dr/dr_plane) * (z +
 * h), the height above the ground plane, for points at least min_height above it. Returns 0 when
 * not a feature. */
GL_INLINE float gl_ring_weight(const GlWeightParams* p, GL_GLOBAL const float* row_params,
                               GL_GLOBAL const float* points, GL_GLOBAL const gl_ulong* image,
                               gl_int row, gl_int col, gl_int self) {
  if (row < 1) return 0.0f;
  float plane = row_params[2 * (row - 1)];
  float beta = row_params[2 * (row - 1) + 1];
  if (!(plane > 0.0f)) return 0.0f;
  gl_int j = gl_row_neighbor(p, image, row - 1, col);
  if (j < 0) return 0.0f;
  float xo = points[4 * self], yo = points[4 * self + 1], zo = points[4 * self + 2];
  float xi = points[4 * j], yi = points[4 * j + 1];
  float dr = GL_SQRTF(xo * xo + yo * yo) - GL_SQRTF(xi * xi + yi * yi);
  float ratio = dr / plane;
  if (!(ratio >= p->alpha) || !(ratio < beta)) return 0.0f;
  float height = zo + p->mount_height;
  if (!(height >= p->min_height)) return 0.0f;
  float w = (1.0f - ratio) * height;
  return w > 0.0f ? w : 0.0f;
}

/* Loads neighbour j into (ox, oy, oz) when it lies within the allowed distance of the centre. */
GL_INLINE int gl_near_neighbor(GL_GLOBAL const float* points, gl_int j, float cx, float cy,
                               float cz, float max_d2, float* ox, float* oy, float* oz) {
  if (j < 0) return 0;
  float dx = points[4 * j] - cx, dy = points[4 * j + 1] - cy, dz = points[4 * j + 2] - cz;
  if (dx * dx + dy * dy + dz * dz > max_d2) return 0;
  *ox = points[4 * j];
  *oy = points[4 * j + 1];
  *oz = points[4 * j + 2];
  return 1;
}

/* Rohde §III-A: normal of the point from its range-image neighbourhood (central differences
 * along the ring and across beams, one-sided where a neighbour is missing or too far away);
 * a vertical surface when the normal is within the configured angle of horizontal. */
GL_INLINE int gl_is_vertical(const GlWeightParams* p, GL_GLOBAL const float* points,
                             GL_GLOBAL const gl_ulong* image, gl_int row, gl_int col, gl_int self) {
  float cx = points[4 * self], cy = points[4 * self + 1], cz = points[4 * self + 2];
  float range = GL_SQRTF(cx * cx + cy * cy + cz * cz);
  float lim = p->neighbor_abs + p->neighbor_rel * range;
  float max_d2 = lim * lim;
  float lx = cx, ly = cy, lz = cz, rx = cx, ry = cy, rz = cz;
  float dx = cx, dy = cy, dz = cz, ux = cx, uy = cy, uz = cz;
  int hl = gl_near_neighbor(points, gl_cell_point(p, image, row, col - 1), cx, cy, cz, max_d2, &lx,
                            &ly, &lz);
  int hr = gl_near_neighbor(points, gl_cell_point(p, image, row, col + 1), cx, cy, cz, max_d2, &rx,
                            &ry, &rz);
  int vd = gl_near_neighbor(points, gl_row_neighbor(p, image, row - 1, col), cx, cy, cz, max_d2,
                            &dx, &dy, &dz);
  int vu = gl_near_neighbor(points, gl_row_neighbor(p, image, row + 1, col), cx, cy, cz, max_d2,
                            &ux, &uy, &uz);
  if (!(hl || hr) || !(vd || vu)) return 0;
  float ax = rx - lx, ay = ry - ly, az = rz - lz; /* along the ring */
  float bx = ux - dx, by = uy - dy, bz = uz - dz; /* across beams */
  /* On a vertical surface the beams of one azimuth stack vertically: this rejects the ground
   * point at the foot of a wall, whose only near neighbour across beams is on the wall. */
  if (!(GL_FABSF(bz) >= p->min_tangent_z * GL_SQRTF(bx * bx + by * by + bz * bz))) return 0;
  float nx = ay * bz - az * by;
  float ny = az * bx - ax * bz;
  float nz = ax * by - ay * bx;
  float n2 = nx * nx + ny * ny + nz * nz;
  if (!(n2 > 0.0f)) return 0;
  return GL_FABSF(nz) <= p->max_normal_z * GL_SQRTF(n2);
}

/* Weight of the point in cell (row, col): max over the enabled extractors. Writes the point
 * (x, y, z, w) to out4 and returns the cell flags. */
GL_INLINE int gl_weight_cell(const GlWeightParams* p, GL_GLOBAL const float* row_params,
                             GL_GLOBAL const float* points, GL_GLOBAL const gl_ulong* image,
                             gl_int row, gl_int col, float* out4) {
  out4[0] = 0.0f;
  out4[1] = 0.0f;
  out4[2] = 0.0f;
  out4[3] = 0.0f;
  gl_int self = gl_cell_point(p, image, row, col);
  if (self < 0) return 0;
  int flags = GL_CELL_OCCUPIED;
  float w = 0.0f;
  if (p->extractors & GL_EXTRACT_RING) {
    float wr = gl_ring_weight(p, row_params, points, image, row, col, self);
    if (wr > 0.0f) {
      flags |= GL_CELL_RING;
      w = wr;
    }
  }
  if (((p->extractors & GL_EXTRACT_ALL) != 0) ||
      ((p->extractors & GL_EXTRACT_VERTICAL) && gl_is_vertical(p, points, image, row, col, self))) {
    flags |= GL_CELL_VERTICAL;
    if (p->vertical_weight > w) w = p->vertical_weight;
  }

  out4[0] = points[4 * self];
  out4[1] = points[4 * self + 1];
  out4[2] = points[4 * self + 2];
  out4[3] = w;
  return flags;
}

#endif /* GRIDLOC_KERNELS_COMMON_WEIGHT_POINTS_H_ */
