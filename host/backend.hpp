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
#include "common/spectral.h"
#include "common/weight_points.h"
#include "gridloc/grid.hpp"
#include "gridloc/likelihood.hpp"
#include "gridloc/spectral.hpp"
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
  std::vector<float> points4;   // the weighted points with w > 0: x y z w, sensor frame
  std::vector<int32_t> wq;      // their quantized weights
  std::vector<float> trig;      // cos, sin per heading
  int64_t weight_sum_q = 0;     // sum of wq
  double effective_points = 0;  // Kish's effective number of independent points (scan_match.cpp)
};

// Outputs of the scoring kernels.
struct CandidateScores {
  bool keep_cells = false;      // read back the rotated cells (parity tests)
  std::vector<int32_t> cells;   // gl_rotate_points: 2 per (heading, point), heading-major
  std::vector<int64_t> scores;  // gl_score_candidates: one per candidate
};

// A batch of phase correlations (Rohde §III-B), prepared on the host (host/spectral_prep.cpp):
// params.num_pairs pairs of width x height images, each a reference and a moving image (which
// the pair may ask to be sampled rotated), with every table the kernels read. The images the
// kernels transform are the batch's params.num_slots distinct windowed (and rotated) ones.
struct SpectralInput {
  GlSpectralParams params{};
  const float* references = nullptr;  // num_references images, row-major, contiguous
  int num_references = 0;
  const float* moving = nullptr;  // num_moving images
  int num_moving = 0;
  std::vector<int32_t> slots;               // 4 per slot (GlSpectralParams)
  std::vector<float> slot_f;                // 2 per slot: cos, sin of its rotation
  std::vector<float> slot_wx, slot_wy;      // its window per column / row (slots x width, height)
  std::vector<int32_t> pairs;               // 2 per pair: reference slot, moving slot
  std::vector<float> twiddle_x, twiddle_y;  // e^{-2 pi i j / n}, j < n = width / height (re, im)
  std::vector<float> lowpass_x, lowpass_y;  // frequency weight of Q per column / row bin
  SubPixel subpixel = SubPixel::kUpsampledDft;
  int sidelobe_radius = 5;  // the peak-to-sidelobe ratio leaves out (2r + 1)^2 around the peak
  // The images are halves of the caller's (PhaseCorrelationOptions::decimate_images), so that
  // every surface sample lies 2 of the caller's pixels from the next: the peak's height, shape
  // and sub-pixel start come from the Gaussian through the 3 x 3 samples, as on a decimated
  // surface.
  bool halved = false;
};

// The correlation peak of one pair.
struct SpectralPeak {
  // Integer peak in [0, width) x [0, height), lowest index on ties; on decimated surfaces the
  // pixel nearest the sub-pixel peak.
  int32_t x = 0, y = 0;
  float value = 0.0f;           // the correlation surface there (decimated: the Gaussian's height)
  double sub_x = 0, sub_y = 0;  // sub-pixel peak in pixels, within about one pixel of (x, y)
  double sub_value = 0;         // the (interpolated) surface at the sub-pixel peak
  double psr = 0;               // (value - sidelobe mean) / sidelobe standard deviation
  // Second differences of the surface at the integer peak (per px^2): the peak's shape
  // (decimated: the Gaussian's second derivatives at its vertex).
  double hxx = 0, hxy = 0, hyy = 0;
};

// Outputs of PhaseCorrelate. With keep_stages, every stage's result is read back as well.
struct SpectralOutput {
  bool keep_stages = false;
  std::vector<SpectralPeak> peaks;  // one per pair
  // Complex values (re, im) per plane: gl_spectral_pack's z and its forward FFT (width x
  // height, gl_spectrum_planes), gl_cross_power's Q_2j + i Q_2j+1 and its inverse FFT, whose real
  // and imaginary parts are the correlation surfaces of pairs 2j and 2j+1 (gl_surface_width x
  // gl_surface_height, gl_correlation_planes).
  std::vector<float> packed, spectrum, cross_power, correlation;
  // gl_peak_rows' statistics (3 floats) and argmax per (pair, row), and gl_gather_peak's
  // windows ((2 window_radius + 1)^2 per pair) around the samples window_at (2 per pair).
  std::vector<float> row_stats, window;
  std::vector<int32_t> row_arg, window_at;
  int window_radius = 0;
  // The last upsampled-DFT level: its tables (GlUpsampleParams) and samples (samples^2 per pair).
  GlUpsampleParams upsample_params{};
  std::vector<float> upsample_kx, upsample_ky, upsampled;
};

// Polar resampling of the high-pass emphasized magnitude spectra of both images of every pair of
// a SpectralInput (Rohde §III-B: the rotation is a shift along the angle axis).
struct PolarRequest {
  GlPolarParams params{};
  std::vector<float> hx, hy;  // cos(pi xi) per column, cos(pi eta) per row of the spectrum
  std::vector<float> trig;    // cos, sin per angle
};

struct PolarOutput {
  bool keep_stages = false;
  std::vector<float> polar;      // 2 images per pair (reference, moving): angles x radii each
  std::vector<float> magnitude;  // with keep_stages: 2 width x height images per pair
};

class Backend {
 public:
  virtual ~Backend() = default;
  virtual std::string kind() const = 0;  // "opencl" | "cpu"
  virtual std::string name() const = 0;
  // The OpenCL device's type ("GPU", "CPU", "accelerator"); "host" for the CPU fallback.
  virtual std::string device_type() const = 0;
  // Per kernel, the launches and their time since the last call: device time from the OpenCL
  // queue's profiling events (VkFFT's transforms as "vkfft", between two markers), the CPU
  // twin's wall time on the fallback. Waits for the queued work.
  virtual std::vector<KernelTime> TakeKernelTimes() = 0;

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
  // Phase correlation of every pair (kernels/spectral.cl): gl_spectral_pack, 2D FFT,
  // gl_cross_power, inverse FFT, gl_peak_rows, gl_gather_peak and, for SubPixel::kUpsampledDft,
  // gl_dft_upsample_rows/cols, in one launch per stage for the whole batch; the host decisions
  // between the stages are the shared RunPhaseCorrelation (host/spectral_prep.hpp).
  virtual void PhaseCorrelate(const SpectralInput& in, SpectralOutput* out) = 0;
  // gl_spectral_pack, 2D FFT, gl_magnitude_spectra and gl_polar_resample for every pair.
  virtual void PolarSpectra(const SpectralInput& in, const PolarRequest& request,
                            PolarOutput* out) = 0;
};

std::unique_ptr<Backend> MakeCpuBackend();
// Throws Error(kUnavailable) when there is no such device or OpenCL is not built in, and
// Error(kOpenCl) (with the build log) when the kernels do not build for it.
std::unique_ptr<Backend> MakeOpenClBackend(const std::string& device_spec);

// Builds an OpenCL program from `source` on the device `device_spec` selects, through the same
// program cache as the kernels (for tests of the cache and of build errors). Throws as above.
void BuildOpenClSource(const std::string& device_spec, const std::string& source);
// Adds `launches` launches taking `ms` to kernel `kernel`'s entry of `totals` (a new entry when
// it has none): the one accumulation behind TakeKernelTimes and the merges of its lists.
void AddKernelTime(std::vector<KernelTime>* totals, const std::string& kernel, int launches,
                   double ms);

// OpenCL programs built (cache misses) in this process so far.
int64_t OpenClProgramBuilds();

// Device buffers of the OpenCL backends in this process so far: pool growths (clCreateBuffer of
// device memory) and their bytes, and buffers made over host arrays (CL_MEM_USE_HOST_PTR on
// unified memory: no device memory, the kernels work on the host arrays in place).
struct OpenClBufferCounters {
  int64_t pool_allocations = 0;
  int64_t pool_bytes = 0;
  int64_t host_wrappers = 0;
};
OpenClBufferCounters OpenClBuffers();

}  // namespace gridloc::internal
