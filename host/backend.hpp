// The internal backend interface: one method per kernel stage, implemented by the OpenCL backend
// (host/opencl_backend.cpp) and the CPU fallback (host/cpu_backend.cpp) with identical semantics,
// so tests and benchmarks can run any stage on either and compare results one for one.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "common/rasterize.h"
#include "common/score_candidates.h"
#include "common/weight_points.h"
#include "gridloc/grid.hpp"
#include "gridloc/likelihood.hpp"
#include "gridloc/types.hpp"
#include "host/raster_prep.hpp"

namespace gridloc::internal {

// Inputs of the weighting kernels, prepared on the host (host/scan_prep.cpp).
struct PreparedScan {
  GlWeightParams params{};
  std::vector<float> points;      // x y z intensity per point
  std::vector<int32_t> rows;      // range-image row per point (beam by elevation), -1 = none
  std::vector<float> border_xy;   // column borders, 2 * (azimuth_bins + 1)
  std::vector<float> row_params;  // per row: Guo eq. (2) dr_plane (row and row+1 compared, 0 =
                                  // unused) and the row's beta
  WeightingStats stats;           // what the host already knows (input, invalid, unassigned...)
  int64_t eligible = 0;           // points that compete for a range-image cell
  double stamp = 0.0;
};

// Outputs of the weighting kernels, one entry per range-image cell (row-major).
struct DenseWeights {
  bool keep_image = true;       // false: `image` is not read back (the Engine needs flags and xyzw)
  std::vector<uint64_t> image;  // scatter keys (GL_EMPTY_KEY = empty)
  std::vector<float> xyzw;      // 4 per cell
  std::vector<uint8_t> flags;   // GL_CELL_*
};

// Inputs of the scoring kernels, prepared on the host (host/scan_match.cpp).
struct PreparedMatch {
  GlScoreParams params{};
  std::vector<float> points4;  // the weighted points with w > 0: x y z w, sensor frame
  std::vector<int32_t> wq;     // their quantized weights
  std::vector<float> trig;     // cos, sin per heading
  int64_t weight_sum_q = 0;    // sum of wq
  double effective_points = 0; // Kish's effective number of independent points (scan_match.cpp)
};

// Outputs of the scoring kernels.
struct CandidateScores {
  bool keep_cells = false;     // read back the rotated cells (parity tests)
  std::vector<int32_t> cells;  // gl_rotate_points: 2 per (heading, point), heading-major
  std::vector<int64_t> scores; // gl_score_candidates: one per candidate
};

class Backend {
 public:
  virtual ~Backend() = default;
  virtual std::string kind() const = 0;  // "opencl" | "cpu"
  virtual std::string name() const = 0;

  // gl_range_image_scatter + gl_weight_points.
  virtual void WeightPoints(const PreparedScan& in, DenseWeights* out) = 0;
  // gl_rasterize_points: accumulates params.num_points points (4 floats each) into the grid's
  // accumulators; returns the number of positive-weight points that fell outside the grid.
  // `window` (PointsWindow) holds every cell the points reach: a device copies only it.
  virtual int64_t RasterizePoints(const GlRasterParams& params, const float* points4,
                                  const GridWindow& window, Grid* grid) = 0;
  // gl_finalize_grid: the cell values from the accumulators.
  virtual void FinalizeGrid(const GlFinalizeParams& params, Grid* grid) = 0;
  // gl_rotate_points + gl_score_candidates: the integer score of every candidate against the
  // field (whose size params.width x params.height must be).
  virtual void ScoreCandidates(const PreparedMatch& in, const LikelihoodField& field,
                               CandidateScores* out) = 0;
  // Branch and bound (host/pose_init.cpp). BeginCandidateSearch runs gl_rotate_points for
  // in.params and keeps the rotated cells and the pyramid's levels on the backend (a device
  // uploads each level once; the pyramid must outlive the search). ScoreCandidateList runs
  // gl_score_candidate_list: scores[k] of listed candidate k (4 ints: heading, x and y offset in
  // cells including the level's pad, unused) against pyramid level `level`. A ScoreCandidates
  // call in between ends the search.
  virtual void BeginCandidateSearch(const PreparedMatch& in, const LikelihoodPyramid& pyramid) = 0;
  virtual void ScoreCandidateList(int level, const std::vector<int32_t>& list,
                                  std::vector<int64_t>* scores) = 0;
};

std::unique_ptr<Backend> MakeCpuBackend();
// Throws Error(kUnavailable) when there is no such device or OpenCL is not built in, and
// Error(kOpenCl) (with the build log) when the kernels do not build for it.
std::unique_ptr<Backend> MakeOpenClBackend(const std::string& device_spec);

// Builds an OpenCL program from `source` on the device `device_spec` selects, through the same
// program cache as the kernels (for tests of the cache and of build errors). Throws as above.
void BuildOpenClSource(const std::string& device_spec, const std::string& source);
// OpenCL programs built (cache misses) in this process so far.
int64_t OpenClProgramBuilds();

}  // namespace gridloc::internal
