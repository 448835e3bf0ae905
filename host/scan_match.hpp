// Host side of candidate scoring (Guo §IV-B): the kernel inputs from a cloud, a field and a
// window, and the result (prior, argmax, surface statistics, refinement, covariance) from the
// integer scores.
#pragma once

#include <string>
#include <vector>

#include "gridloc/likelihood.hpp"
#include "gridloc/scan_match.hpp"
#include "gridloc/types.hpp"
#include "host/backend.hpp"

namespace gridloc::internal {

// Quantized weights: the largest weight maps to this (sum w_q * L_max fits 64 bits for 2^31
// points).
constexpr int32_t kScoreWeightMax = 4096;
// gl_score_run_item sums GL_SCORE_BLOCK products w_q * L in 32 bits.
static_assert(int64_t{kScoreWeightMax} * 65535 * GL_SCORE_BLOCK < (int64_t{1} << 32),
              "the window scoring's 32-bit block sums would overflow");

// The positive-weight points of `cloud` within max_range_m of the sensor (horizontally), merged
// per cell_m x cell_m cell of the sensor frame: weighted centroid, summed weight, z 0, sorted by
// cell (independent of the scan's order); empty when none is in range. cell_m = 0 keeps every
// point. Throws Error(kInvalidInput) for non-finite points (`what` starts the message).
WeightedCloud MergePoints(const WeightedCloud& cloud, double cell_m, double max_range_m,
                          const std::string& what);

// The kernel inputs for the positive-weight points of `cloud` placed at (x, y) of the field with
// geometry g and rotated to each of `headings` (a window of one candidate per heading). Throws
// Error(kInvalidInput) for a cloud without positive-weight points or with non-finite ones,
// Error(kInvalidArgument) for a non-finite position or heading or an empty field.
PreparedMatch PrepareHeadings(const WeightedCloud& cloud, const GridGeometry& g, double x, double y,
                              const std::vector<double>& headings);

// The same for the window `search` around `prediction`; also Error(kInvalidArgument) for a bad
// window.
PreparedMatch PrepareMatch(const WeightedCloud& cloud, const LikelihoodField& field,
                           const Pose2& prediction, const SearchParameters& search);
// The same for a field of geometry g.
PreparedMatch PrepareMatch(const WeightedCloud& cloud, const GridGeometry& g,
                           const Pose2& prediction, const SearchParameters& search);

// The match from every candidate's score (ScoreCandidates): the motion prior, the argmax, the
// surface statistics, the refinement and the covariance.
ScanMatchResult SummarizeMatch(const PreparedMatch& in, const std::vector<int64_t>& scores,
                               const LikelihoodField& field, const Pose2& prediction,
                               const SearchParameters& search, const MotionPrior& prior);

// The same match by branch and bound over `pyramid` (levels of the field the window was
// prepared for, in.params from PrepareMatch), on `backend`: the exact argmax of the posterior
// (ties: lowest index, as SummarizeMatch), the best distinct local maximum down to
// options.second_floor of it, and the refinement and covariance from the exactly scored 3x3x3
// stencil. mean_score is not computed (0). Throws Error(kInvalidArgument) for a linear step
// other than 1 cell, a pyramid of depth 0 or bad options.
ScanMatchResult SearchMatch(Backend& backend, const PreparedMatch& in,
                            const LikelihoodPyramid& pyramid, const Pose2& prediction,
                            const SearchParameters& search, const MotionPrior& prior,
                            const WindowSearchOptions& options);

}  // namespace gridloc::internal
