/* Candidate-pose scoring (Guo §IV-B eqs. 9-10; Olson 2009 correlative matching), shared by
 * kernels/score_candidates.cl and fallback-cpu/score_candidates.cpp: the parameter block, the
 * cell of a point rotated to one candidate heading, and the integer scores of a run of window
 * candidates and of a listed candidate. */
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

/* Window scoring by runs of candidates (gl_score_candidates and its twin). A work-item scores
 * the GL_SCORE_LANES candidates (a, jy + r, jx0 + k), k < GL_SCORE_LANES, of two window rows
 * r = 0, 1 of heading a. For each point it reads the rotated cell once, and for step 1 the
 * field cells of a row's run are consecutive: one short vector load each instead of
 * GL_SCORE_LANES scattered gathers. The sums are those of gl_score_offset, exact integers in
 * any order. */
#define GL_SCORE_LANES 8
/* Points whose products w_q * L (w_q <= 2^12, L < 2^16: below 2^28) are summed in 32 bits
 * before they are widened: 16 of them stay below 2^32. */
#define GL_SCORE_BLOCK 16

/* *sum += w times the field values of the run of GL_SCORE_LANES cells (x + k step, y),
 * k < GL_SCORE_LANES, of field row y (inside the field), the cells outside it 0. */
GL_INLINE void gl_add_field_run(const GlScoreParams* p, GL_GLOBAL const gl_ushort* field, gl_int x,
                                gl_int y, gl_uint w, gl_u32x8* sum) {
  const gl_int s = p->step;
  const gl_long at = (gl_long)y * p->width + x;
  if (s == 1 && x >= 0 && x + GL_SCORE_LANES - 1 < p->width) {
    *sum += GL_LOAD_U16X8(field + at) * w;
    return;
  }
  gl_uint lane[GL_SCORE_LANES];
  for (int k = 0; k < GL_SCORE_LANES; ++k) {
    const gl_int xk = x + k * s;
    lane[k] = xk >= 0 && xk < p->width ? (gl_uint)field[at + k * s] : 0u;
  }
  *sum += GL_LOAD_U32X8(lane) * w;
}

/* Work-items of a window scoring launch: one per heading, pair of window rows and run of
 * GL_SCORE_LANES columns. */
GL_INLINE gl_int gl_score_run_items(const GlScoreParams* p) {
  return p->num_angles * ((p->ny + 1) / 2) * ((p->nx + GL_SCORE_LANES - 1) / GL_SCORE_LANES);
}

/* Work-item g of that launch: its candidates' scores into scores[c], c = (a ny + jy) nx + jx,
 * for those inside the window (lanes beyond nx and a second row beyond ny are dropped). */
GL_INLINE void gl_score_run_item(const GlScoreParams* p, GL_GLOBAL const gl_int* cells,
                                 GL_GLOBAL const gl_int* wq, GL_GLOBAL const gl_ushort* field,
                                 gl_int g, GL_GLOBAL gl_long* scores) {
  const gl_int runs = (p->nx + GL_SCORE_LANES - 1) / GL_SCORE_LANES;
  const gl_int pairs = (p->ny + 1) / 2;
  const gl_int ap = g / runs;
  const gl_int a = ap / pairs;
  const gl_int jy = 2 * (ap - a * pairs);
  const gl_int jx0 = (g - ap * runs) * GL_SCORE_LANES;
  GL_GLOBAL const gl_int* base = cells + 2 * (gl_long)a * p->num_points;
  const gl_int s = p->step;
  const gl_int ox = (jx0 - p->half_x) * s;
  const gl_int oy = (jy - p->half_y) * s;
  const gl_int span = (GL_SCORE_LANES - 1) * s;
  gl_u64x8 acc0 = GL_ZERO_U64X8, acc1 = GL_ZERO_U64X8;
  for (gl_int i0 = 0; i0 < p->num_points; i0 += GL_SCORE_BLOCK) {
    const gl_int i1 = i0 + GL_SCORE_BLOCK < p->num_points ? i0 + GL_SCORE_BLOCK : p->num_points;
    gl_u32x8 sum0 = GL_ZERO_U32X8, sum1 = GL_ZERO_U32X8;
    for (gl_int i = i0; i < i1; ++i) {
      const gl_int x = base[2 * i] + ox;
      const gl_int y = base[2 * i + 1] + oy;
      if (x >= p->width || x < -span) continue;
      const gl_uint w = (gl_uint)wq[i];
      if (y >= 0 && y < p->height) gl_add_field_run(p, field, x, y, w, &sum0);
      if (y + s >= 0 && y + s < p->height) gl_add_field_run(p, field, x, y + s, w, &sum1);
    }
    acc0 += GL_WIDEN_U32X8(sum0);
    acc1 += GL_WIDEN_U32X8(sum1);
  }
  gl_ulong run0[GL_SCORE_LANES], run1[GL_SCORE_LANES];
  GL_STORE_U64X8(acc0, run0);
  GL_STORE_U64X8(acc1, run1);
  const gl_long c0 = ((gl_long)a * p->ny + jy) * p->nx + jx0;
  for (int k = 0; k < GL_SCORE_LANES && jx0 + k < p->nx; ++k) {
    scores[c0 + k] = (gl_long)run0[k];
    if (jy + 1 < p->ny) scores[c0 + p->nx + k] = (gl_long)run1[k];
  }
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
