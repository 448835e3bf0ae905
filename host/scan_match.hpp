// Host side of candidate scoring (Guo §IV-B): the kernel inputs from a cloud, a field and a
// window, and the result (prior, argmax, surface statistics, refinement, covariance) from the
// integer scores.
#pragma once

#include "gridloc/likelihood.hpp"
#include "gridloc/scan_match.hpp"
#include "gridloc/types.hpp"
#include "host/backend.hpp"

namespace gridloc::internal {

// Quantized weights: the largest weight maps to this (sum w_q * L_max fits 64 bits for 2^31 points).
constexpr int32_t kScoreWeightMax = 4096;

// Throws Error(kInvalidInput) for a cloud without positive-weight points or with non-finite
// ones, Error(kInvalidArgument) for a bad window, prediction or field.
PreparedMatch PrepareMatch(const WeightedCloud& cloud, const LikelihoodField& field,
                           const Pose2& prediction, const SearchParameters& search);

// Candidate c's pose offset from the prediction: (dx m, dy m, dyaw rad).
void CandidateOffset(const GlScoreParams& p, double resolution, double angular_step, int64_t c,
                     double* dx, double* dy, double* dyaw);

ScanMatchResult SummarizeMatch(const PreparedMatch& in, const std::vector<int64_t>& scores,
                               const LikelihoodField& field, const Pose2& prediction,
                               const SearchParameters& search, const MotionPrior& prior);

}  // namespace gridloc::internal
