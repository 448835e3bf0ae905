// The CPU twins of the OpenCL kernels: one function per kernel, same name, same parameter block,
// same per-item helper from kernels/common, parallelized over work-items with OpenMP.
#pragma once

#include <cstdint>

#include "common/rasterize.h"
#include "common/score_candidates.h"
#include "common/spectral.h"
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

// kernels/spectral.cl
void gl_spectral_pack(const GlSpectralParams& p, const float* refs, const float* movs,
                      const float* wx, const float* wy, const int32_t* slots, const float* slot_f,
                      float* z);
// The twin of the device's 2D FFT (two gl_fft_rows passes, or VkFFT): the 2D DFT of `images`
// complex width x height images (sign -1 forward, +1 inverse), times `scale`, by FFTW's 1D DFTs
// over blocks of rows, then of columns.
void gl_fft_2d(int width, int height, int images, int sign, float scale, const float* in,
               float* out);
// gl_fft_2d's inverse (sign +1) of `images` planes of which the last one holds a Hermitian
// spectrum (the cross power of a batch's last pair when it has no partner, gl_cross_power): that
// plane by the complex DFTs of its columns 0 .. width / 2 and FFTW's complex-to-real DFTs of its
// rows, its values into the real parts and zeros into the imaginary ones, where the complex DFT
// leaves rounding noise (256 x 256 on one thread: 0.30 against 0.33 ms; 512 x 512: 1.30 against
// 1.48 ms). The columns beyond `band` must be zero there (the cross power outside the low-pass's
// band, GlSpectralParams::band_x; a negative band or one of width / 2 or more: none are): their
// DFTs are skipped (at 256 x 256 with the default low-pass, 4 of 5 blocks of columns are left).
// Planes of fewer than kRealDftMinPixels pixels by gl_fft_2d itself (128 x 128: as fast either
// way).
constexpr int64_t kRealDftMinPixels = int64_t{1} << 16;
void gl_fft_2d_real(int width, int height, int images, int band, float scale, const float* in,
                    float* out);
// gl_fft_2d in place where only the columns 0 .. band and width - band .. width - 1 are read
// afterwards (the cross power of a decimated surface, GlSpectralParams::decimate; 1 <= band <
// width / 2): the row DFTs, then the DFTs of the blocks of columns that hold those columns only
// (the other columns keep the row DFTs). The strided column pass is the costlier half.
void gl_fft_2d_band(int width, int height, int images, int sign, int band, float* z);
// The FFTW planner flag the twins plan with: FFTW_MEASURE, or what GRIDLOC_FFTW_RIGOR names
// (estimate, measure, patient, exhaustive; runtime_error on any other value). Under FFTW_MEASURE
// the column passes of 256 points and more are planned at FFTW_PATIENT (gl_fft_2d).
unsigned gl_fftw_rigor();
void gl_cross_power(const GlSpectralParams& p, const float* z, const int32_t* pairs,
                    const float* lx, const float* ly, float* q);
void gl_peak_rows(const GlSpectralParams& p, const float* corr, float* row_stats, int32_t* row_arg);
void gl_gather_peak(const GlSpectralParams& p, const float* corr, const int32_t* peaks,
                    int32_t radius, float* window);
void gl_dft_upsample_rows(const GlUpsampleParams& p, const float* q, const float* kx, float* t);
void gl_dft_upsample_cols(const GlUpsampleParams& p, const float* t, const float* ky, float* out);
void gl_magnitude_spectra(const GlSpectralParams& p, const float* z, const int32_t* pairs,
                          const float* hx, const float* hy, float* mag);
void gl_polar_resample(const GlPolarParams& p, const float* mag, const float* trig, float* polar);

}  // namespace gridloc::cpu
