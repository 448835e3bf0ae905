/* Candidate-pose scoring (Guo §IV-B eqs. 9-10): points rotated once per heading, then each
 * candidate's score is a sum of integer products with the likelihood field.
 * CPU twin: fallback-cpu/score_candidates.cpp; the per-item math is in common/score_candidates.h. */
#pragma OPENCL FP_CONTRACT OFF

#include "common/score_candidates.h"

/* One work-item per (heading, point), heading-major: the field cell of the point rotated to that
 * heading at the prediction position (2 ints). `trig` holds cos, sin per heading. */
__kernel void gl_rotate_points(const GlScoreParams p, __global const float4* points,
                               __global const float* trig, __global int* cells) {
  const int g = get_global_id(0);
  if (g >= p.num_angles * p.num_points) return;
  const int a = g / p.num_points;
  const int i = g - a * p.num_points;
  const float4 q = points[i];
  int ix, iy;
  gl_rotated_cell(&p, trig[2 * a], trig[2 * a + 1], q.x, q.y, &ix, &iy);
  cells[2 * g] = ix;
  cells[2 * g + 1] = iy;
}

/* One work-item per run of GL_SCORE_LANES candidates in two window rows of one heading
 * (gl_score_run_item): each point's rotated cell is read once for all of them, and their field
 * cells are two short runs of field rows. The global size is gl_score_run_items. */
__kernel void gl_score_candidates(const GlScoreParams p, __global const int* cells,
                                  __global const int* wq, __global const ushort* field,
                                  __global long* scores) {
  const int g = get_global_id(0);
  if (g >= gl_score_run_items(&p)) return;
  gl_score_run_item(&p, cells, wq, field, g, scores);
}

#ifndef GL_SCORE_TILE
/* Points per local-memory tile of gl_score_candidates_tiled (a -D tunable; 3 ints each). */
#define GL_SCORE_TILE 256
#endif

/* The same scores, written for GPUs: a 2D range, dimension 0 the candidates of one heading
 * (padded to the work-group size, which the host takes from the device's preferred multiple),
 * dimension 1 the heading. A work-group shares one heading, so it stages GL_SCORE_TILE of that
 * heading's rotated cells and weights at a time in local memory (each read from global memory
 * once per group instead of once per candidate), and neighbouring work-items (neighbouring x
 * offsets) gather neighbouring field cells. The sum runs over the points in the same order as
 * gl_score_offset: the integer scores are identical. */
__kernel void gl_score_candidates_tiled(const GlScoreParams p, __global const int* cells,
                                        __global const int* wq, __global const ushort* field,
                                        __global long* scores) {
  __local int tile_x[GL_SCORE_TILE], tile_y[GL_SCORE_TILE], tile_w[GL_SCORE_TILE];
  const int per_angle = p.nx * p.ny;
  const int r = get_global_id(0);
  const int a = get_global_id(1);
  const int lid = get_local_id(0), lsize = get_local_size(0);
  const int active = r < per_angle;
  const int jy = active ? r / p.nx : 0;
  const int ox = ((active ? r - jy * p.nx : 0) - p.half_x) * p.step;
  const int oy = (jy - p.half_y) * p.step;
  __global const int* base = cells + 2 * (long)a * p.num_points;
  long sum = 0;
  for (int t0 = 0; t0 < p.num_points; t0 += GL_SCORE_TILE) {
    const int n = min(GL_SCORE_TILE, p.num_points - t0);
    for (int i = lid; i < n; i += lsize) {
      tile_x[i] = base[2 * (t0 + i)];
      tile_y[i] = base[2 * (t0 + i) + 1];
      tile_w[i] = wq[t0 + i];
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    if (active) {
      for (int i = 0; i < n; ++i) {
        const int x = tile_x[i] + ox;
        const int y = tile_y[i] + oy;
        if (x >= 0 && y >= 0 && x < p.width && y < p.height)
          sum += (long)tile_w[i] * (long)field[(long)y * p.width + x];
      }
    }
    barrier(CLK_LOCAL_MEM_FENCE);
  }
  if (active) scores[(long)a * per_angle + r] = sum;
}

/* One work-item per listed candidate (heading, x offset, y offset, unused): its integer score
 * against `field` (a likelihood pyramid level of p.width x p.height cells); p.num_candidates is
 * the list's length. The points were rotated by gl_rotate_points once for all levels. */
__kernel void gl_score_candidate_list(const GlScoreParams p, __global const int* cells,
                                      __global const int* wq, __global const ushort* field,
                                      __global const int* list, __global long* scores) {
  const int k = get_global_id(0);
  if (k >= p.num_candidates) return;
  scores[k] = gl_score_listed(&p, cells, wq, field, list, k);
}
