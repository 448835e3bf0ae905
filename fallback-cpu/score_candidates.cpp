// CPU twin of kernels/score_candidates.cl. The work-items go out one at a time as threads free
// up (a window scoring work-item is 16 candidates, a listed one 16 in a chunk): a thread the
// machine preempts no longer holds back half of a call (identical tracking-window calls, 4
// alternated runs on the 2-core VM: p99 26-37 ms instead of 63-84 ms).
#include "fallback-cpu/cpu_kernels.hpp"

namespace gridloc::cpu {

void gl_rotate_points(const GlScoreParams& p, const float* points4, const float* trig,
                      int32_t* cells) {
  const int total = p.num_angles * p.num_points;
#pragma omp parallel for schedule(static)
  for (int g = 0; g < total; ++g) {
    const int a = g / p.num_points;
    const int i = g - a * p.num_points;
    gl_rotated_cell(&p, trig[2 * a], trig[2 * a + 1], points4[4 * i], points4[4 * i + 1],
                    &cells[2 * g], &cells[2 * g + 1]);
  }
}

void gl_score_candidates(const GlScoreParams& p, const int32_t* cells, const int32_t* wq,
                         const uint16_t* field, int64_t* scores) {
  const int items = gl_score_run_items(&p);
#pragma omp parallel for schedule(dynamic, 1)
  for (int g = 0; g < items; ++g) gl_score_run_item(&p, cells, wq, field, g, scores);
}

void gl_score_candidate_list(const GlScoreParams& p, const int32_t* cells, const int32_t* wq,
                             const uint16_t* field, const int32_t* list, int64_t* scores) {
#pragma omp parallel for schedule(dynamic, 16)
  for (int k = 0; k < p.num_candidates; ++k)
    scores[k] = gl_score_listed(&p, cells, wq, field, list, k);
}

}  // namespace gridloc::cpu
