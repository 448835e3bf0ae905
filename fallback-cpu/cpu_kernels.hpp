// The CPU twins of the OpenCL kernels: one function per kernel, same name, same parameter block,
// same per-item helper from kernels/common, parallelized over work-items with OpenMP.
#pragma once

#include <cstdint>

#include "common/rasterize.h"
#include "common/score_candidates.h"
#include "common/weight_points.h"

namespace gridloc::cpu {

// kernels/weight_points.cl
void gl_range_image_scatter(const GlWeightParams& p, const float* points, const int32_t* rows,
                            const float* border_xy, uint64_t* image);
void gl_weight_points(const GlWeightParams& p, const float* points, const uint64_t* image,
                      const float* row_params, float* out4, uint8_t* flags);

// kernels/rasterize.cl
void gl_rasterize_points(const GlRasterParams& p, const float* points4, int32_t* count,
                         int64_t* weight_q, int32_t* zmax_q, int32_t* zmin_q, int32_t* dropped);
void gl_finalize_grid(const GlFinalizeParams& p, const int32_t* count, const int64_t* weight_q,
                      const int32_t* zmax_q, const int32_t* zmin_q, uint8_t* value);

// kernels/score_candidates.cl
void gl_rotate_points(const GlScoreParams& p, const float* points4, const float* trig,
                      int32_t* cells);
void gl_score_candidates(const GlScoreParams& p, const int32_t* cells, const int32_t* wq,
                         const uint16_t* field, int64_t* scores);
void gl_score_candidate_list(const GlScoreParams& p, const int32_t* cells, const int32_t* wq,
                             const uint16_t* field, const int32_t* list, int64_t* scores);

}  // namespace gridloc::cpu
