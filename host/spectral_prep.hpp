// Host side of phase correlation (Rohde §III-B): the kernel inputs of a batch (windows, twiddles,
// pair tables, spectral scales), the polar sampling tables, and the one driver both backends run,
// which makes every decision between the kernel stages (integer peak, paraboloid, PSR, the
// upsampled-DFT levels of Guizar-Sicairos et al. 2008) in shared code.
#pragma once

#include <string>
#include <vector>

#include "gridloc/spectral.hpp"
#include "host/backend.hpp"

namespace gridloc::internal {

// Power-of-two image sides the kernels take (the device FFT holds 2 rows in local memory).
constexpr int kMinSpectralSize = 8;
constexpr int kMaxSpectralSize = 2048;
// The upsampled-DFT levels (RunPhaseCorrelation): samples per axis (symmetric about the centre)
// and their spacing in pixels. The fine level (+-0.175 px) runs around the start estimate; the
// coarse one (+-0.75 px) only for a batch in which a pair's fine maximum fell on the border.
constexpr int kUpsampleFineSamples = GL_UPSAMPLE_FINE_SAMPLES;
constexpr double kUpsampleFineSpacing = 0.05;
constexpr int kUpsampleCoarseSamples = GL_UPSAMPLE_COARSE_SAMPLES;
constexpr double kUpsampleCoarseSpacing = 0.1;

// One pair of a batch: reference image `reference`, moving image `moving` sampled rotated by
// `rotation` radians about pixel (width/2, height/2) when `rotate`. The moving side's window is
// centred (window_dx, window_dy) pixels from the reference's: where the content of the
// reference's window centre is expected in the (rotated) moving image. A window that moves with
// the content keeps the window's own correlation from pulling the peak towards zero shift.
struct PairSpec {
  int reference = 0;
  int moving = 0;
  bool rotate = false;
  double rotation = 0.0;
  double window_dx = 0.0;
  double window_dy = 0.0;
};

// Whether n is a power of two in [kMinSpectralSize, kMaxSpectralSize], an image side the
// kernels take.
bool IsSpectralSize(int n);
// Throws Error(kInvalidArgument) unless IsSpectralSize(n); `what` names the image side in the
// message.
void CheckSpectralSize(int n, const char* what);

// The bins of the low-pass's band along a side of n pixels: the Gaussian's out to 4.8 sigma
// (where it falls below 1e-5 of its peak), or the cutoff's; n / 2 without a low-pass.
int LowpassBand(int n, const PhaseCorrelationOptions& options);
// Whether width x height surfaces under `options` are sampled at every other pixel
// (PhaseCorrelationOptions::decimate_surface: the band below a quarter of the sampling rate along
// both axes, a sub-pixel step, a sidelobe left on the samples).
bool SurfaceDecimates(int width, int height, const PhaseCorrelationOptions& options);

// The spectral RMS of each image under its window (what its slots' windows divide by), per
// reference and per moving image; negative: not computed yet.
struct SpectralScales {
  std::vector<double> reference, moving;
};

// The kernel inputs for `pairs` over contiguous width x height images (the arrays must outlive
// the input). Validates sizes, options, every pixel (finite) and every image (not zero
// everywhere under the window); apodize_x / apodize_y select the Hann window per axis (the
// angle axis of a polar image is periodic and takes none). With `scales`, the RMS (and the
// validation) of an image runs only where scales has none yet, and the ones computed are kept
// there: calls on the same images with the same options.apodize, apodize_x and apodize_y can
// share one.
SpectralInput PrepareSpectral(int width, int height, const float* references, int num_references,
                              const float* moving, int num_moving,
                              const std::vector<PairSpec>& pairs,
                              const PhaseCorrelationOptions& options, bool apodize_x,
                              bool apodize_y, SpectralScales* scales = nullptr);

// An image's spectral RMS under the window PrepareSpectral gives it (its scale there). Throws
// as PrepareSpectral does for a non-finite pixel or an image zero under the window.
double ImageSpectralRms(const float* image, int width, int height,
                        const PhaseCorrelationOptions& options, bool apodize_x, bool apodize_y,
                        const std::string& what);

// The polar tables for the magnitude spectra of `in`'s images: `angles` over [0, pi) and `radii`
// from min_radius to 0.5 cycles per pixel (both powers of two).
PolarRequest PreparePolar(const SpectralInput& in, int angles, int radii, double min_radius);

// The steps a backend runs for RunPhaseCorrelation, on the data it keeps between them.
class SpectralStages {
 public:
  virtual ~SpectralStages() = default;
  // gl_spectral_pack, forward 2D FFT, gl_cross_power, inverse 2D FFT: the correlation surfaces
  // (and the cross-power spectra) stay on the backend. With out->keep_stages, copies of every
  // stage go to out->packed, spectrum, cross_power and correlation.
  virtual void Correlate(const SpectralInput& in, SpectralOutput* out) = 0;
  // gl_peak_rows: 3 floats (max, sum, sum of squares) and the argmax per (pair, row).
  virtual void PeakRows(const SpectralInput& in, std::vector<float>* stats,
                        std::vector<int32_t>* arg) = 0;
  // gl_gather_peak around peaks (2 ints per pair).
  virtual void GatherPeaks(const SpectralInput& in, const std::vector<int32_t>& peaks, int radius,
                           std::vector<float>* window) = 0;
  // gl_dft_upsample_rows then gl_dft_upsample_cols on the kept cross-power spectra.
  virtual void Upsample(const GlUpsampleParams& p, const std::vector<float>& kx,
                        const std::vector<float>& ky, std::vector<float>* samples) = 0;
};

// The whole phase correlation of a batch on `stages`.
void RunPhaseCorrelation(SpectralStages* stages, const SpectralInput& in, SpectralOutput* out);

// The upsampled-DFT tables of one level: per pair the samples x samples grid of spacing h
// centred on (cx[b], cy[b]) pixels (sample i at (i - (samples - 1) / 2) h from the centre). A
// single pair's sums run over the band's rows 0 .. band_y only, those above 0 weighted twice:
// its Q is Hermitian (gl_cross_power), so rows l and -l give conjugate terms (half the work).
void UpsampleTables(const SpectralInput& in, const std::vector<double>& cx,
                    const std::vector<double>& cy, int samples, double h, GlUpsampleParams* p,
                    std::vector<float>* kx, std::vector<float>* ky);

// The peak of a 3 x 3 neighbourhood z (row-major, centre z[4]) of a surface, by a least-squares
// paraboloid: offset (*ox, *oy) from the centre in [-1, 1] and the paraboloid's value there.
// Falls back to separate parabolas along x and y when the paraboloid has no maximum.
void ParaboloidPeak(const float* z, double* ox, double* oy, double* value);
// The same for a Gaussian peak: the paraboloid through log z, exact for a sampled Gaussian (a
// low-passed phase correlation peak is one, the low-pass weight's transform). False, leaving the
// outputs as they are, unless all nine values are positive.
bool GaussianPeak(const float* z, double* ox, double* oy, double* value);

// A peak from 3 x 3 samples `spacing` px apart (centre z[4]): the Gaussian through them
// (GaussianPeak) where all are positive, else the paraboloid (ParaboloidPeak); its offset from
// the centre (px) and height, and the fitted surface's second derivatives at its vertex (per
// px^2; for the Gaussian its height times those of its logarithm, exact for a sampled Gaussian).
struct PeakShape {
  double x = 0.0, y = 0.0, value = 0.0;
  double hxx = 0.0, hxy = 0.0, hyy = 0.0;
};
PeakShape SampledPeak(const float* z, double spacing);

// The public result of a pair's peak (shift wrapped into [-n/2, n/2)).
PhaseCorrelation ToPhaseCorrelation(const SpectralPeak& peak, int width, int height);

}  // namespace gridloc::internal
