/* Candidate-pose scoring (Guo §IV-B eqs. 9-10): points rotated once per heading, then each
 * candidate is a pure integer gather from the likelihood field.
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

/* One work-item per candidate pose: its integer score (Guo eq. 10 before normalization).
 * Neighbouring work-items share the heading and read the same point cells, their gathers hit
 * neighbouring field cells. */
__kernel void gl_score_candidates(const GlScoreParams p, __global const int* cells,
                                  __global const int* wq, __global const ushort* field,
                                  __global long* scores) {
  const int c = get_global_id(0);
  if (c >= p.num_candidates) return;
  scores[c] = gl_score_candidate(&p, cells, wq, field, c);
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
