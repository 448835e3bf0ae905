/* Candidate-pose scoring (Guo §IV-B eqs. 9-10; Olson 2009 correlative matching), shared by
 * kernels/score_candidates.cl and fallback-cpu/score_candidates.cpp: the parameter block, the
 * cell of a point rotated to one candidate heading, and the integer score of one candidate. */
#ifndef GRIDLOC_KERNELS_COMMON_SCORE_CANDIDATES_H_
#define GRIDLOC_KERNELS_COMMON_SCORE_CANDIDATES_H_

#include "common/cl_compat.h"

/* A rotated point outside every field (|cell| >= 2^24): never inside the grid. */
#define GL_SCORE_OUTSIDE (-1073741824)

/* One scoring launch. Candidate c = (a * ny + jy) * nx + jx has heading index a (angle table
 * entry a) and the cell offset ((jx - half_x) * step, (jy - half_y) * step) from the prediction.
 * Cells are those of the likelihood field (row-major, width x height, row 0 at its origin). */
typedef struct {
  float px0;             /* prediction position in field cells from the field origin (x) */
  float py0;             /* ... (y) */
  float inv_resolution;  /* field cells per metre */
  gl_int num_points;     /* weighted points (w > 0) */
  gl_int num_angles;     /* headings, = 2 * half_a + 1 */
  gl_int nx;             /* linear candidates along x, = 2 * half_x + 1 */
  gl_int ny;             /* ... along y */
  gl_int half_x;         /* linear steps each side of the prediction */
  gl_int half_y;
  gl_int step;           /* linear step in cells */
  gl_int width;          /* field cells along x */
  gl_int height;         /* field cells along y */
  gl_int num_candidates; /* num_angles * ny * nx */
  gl_int pad0;
} GlScoreParams;

/* The field cell (*ix, *iy) of sensor-frame point (x, y) rotated by the heading with cosine c
 * and sine s (host-computed table) and put at the prediction position. Plain multiplies and adds
 * with contraction off: every device rounds identically. Far-away results get GL_SCORE_OUTSIDE. */
GL_INLINE void gl_rotated_cell(const GlScoreParams* p, float c, float s, float x, float y,
                               gl_int* ix, gl_int* iy) {
  float gx = (c * x - s * y) * p->inv_resolution + p->px0;
  float gy = (s * x + c * y) * p->inv_resolution + p->py0;
  float fx = GL_FLOORF(gx);
  float fy = GL_FLOORF(gy);
  int ok = fx > -16777216.0f && fx < 16777216.0f && fy > -16777216.0f && fy < 16777216.0f;
  *ix = ok ? (gl_int)fx : GL_SCORE_OUTSIDE;
  *iy = ok ? (gl_int)fy : GL_SCORE_OUTSIDE;
}

/* Guo eq. (10), unnormalized: sum over the points of w_q * L(cell + (ox, oy)) for the points
 * rotated to heading a, in exact 64-bit integer arithmetic (cells outside the field count 0).
 * `cells` holds 2 ints per (angle, point), angle-major; `wq` the quantized weights; `field` the
 * likelihood L per cell, p->width x p->height. */
GL_INLINE gl_long gl_score_offset(const GlScoreParams* p, GL_GLOBAL const gl_int* cells,
                                  GL_GLOBAL const gl_int* wq, GL_GLOBAL const gl_ushort* field,
                                  gl_int a, gl_int ox, gl_int oy) {
  GL_GLOBAL const gl_int* base = cells + 2 * (gl_long)a * p->num_points;
  gl_long sum = 0;
  for (gl_int i = 0; i < p->num_points; ++i) {
    const gl_int x = base[2 * i] + ox;
    const gl_int y = base[2 * i + 1] + oy;
    if (x >= 0 && y >= 0 && x < p->width && y < p->height)
      sum += (gl_long)wq[i] * (gl_long)field[(gl_long)y * p->width + x];
  }
  return sum;
}

/* The score of window candidate c (heading a, offset ((jx - half_x) step, (jy - half_y) step)). */
GL_INLINE gl_long gl_score_candidate(const GlScoreParams* p, GL_GLOBAL const gl_int* cells,
                                     GL_GLOBAL const gl_int* wq,
                                     GL_GLOBAL const gl_ushort* field, gl_int c) {
  const gl_int per_angle = p->nx * p->ny;
  const gl_int a = c / per_angle;
  const gl_int r = c - a * per_angle;
  const gl_int jy = r / p->nx;
  const gl_int jx = r - jy * p->nx;
  return gl_score_offset(p, cells, wq, field, a, (jx - p->half_x) * p->step,
                         (jy - p->half_y) * p->step);
}

/* The score of listed candidate k: heading list[4k], offset (list[4k + 1], list[4k + 2]) cells
 * (list[4k + 3] unused). Branch and bound scores its nodes with it: on a level field of the
 * likelihood pyramid the offset includes the level's padding. */
GL_INLINE gl_long gl_score_listed(const GlScoreParams* p, GL_GLOBAL const gl_int* cells,
                                  GL_GLOBAL const gl_int* wq, GL_GLOBAL const gl_ushort* field,
                                  GL_GLOBAL const gl_int* list, gl_int k) {
  return gl_score_offset(p, cells, wq, field, list[4 * k], list[4 * k + 1], list[4 * k + 2]);
}

#endif /* GRIDLOC_KERNELS_COMMON_SCORE_CANDIDATES_H_ */
