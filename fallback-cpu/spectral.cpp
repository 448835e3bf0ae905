// CPU twin of kernels/spectral.cl (Rohde §III-B phase correlation, Guizar-Sicairos upsampled
// DFT, Reddy & Chatterji polar spectra): the same per-item helpers from common/spectral.h over
// OpenMP, and OpenCV's cv::dft (on blocks of rows and of columns, in OpenMP threads) in place of
// the device's FFT passes.
#include <omp.h>

#include <algorithm>
#include <opencv2/core.hpp>
#include <vector>

#include "fallback-cpu/cpu_kernels.hpp"

namespace gridloc::cpu {
namespace {

// Below this much work (items, or multiply-adds for the upsampled DFT) a loop runs on the
// calling thread: a parallel region's barrier costs more than the work, and a lot more on a
// loaded machine.
constexpr int64_t kParallelMin = int64_t{1} << 15;

}  // namespace

void gl_spectral_pack(const GlSpectralParams& p, const float* refs, const float* movs,
                      const float* wx, const float* wy, const int32_t* slots, const float* slot_f,
                      float* z) {
  const int64_t total = static_cast<int64_t>(gl_spectrum_planes(&p)) * p.width * p.height;
#pragma omp parallel for schedule(static) if (total >= kParallelMin)
  for (int64_t g = 0; g < total; ++g) gl_pack_pixel(&p, refs, movs, wx, wy, slots, slot_f, g, z);
}

namespace {

// The DFT of each of `rows` rows of n complex values, times scale: each OpenMP thread runs
// cv::dft over its own block of rows (so OpenCV's thread pool does not compete with OpenMP's).
void DftRows(int n, int rows, int flags, float scale, const float* in, float* out) {
#pragma omp parallel if (int64_t{rows} * n >= kParallelMin)
  {
    const int t = omp_get_thread_num(), nt = omp_get_num_threads();
    const int r0 = static_cast<int>(static_cast<int64_t>(rows) * t / nt);
    const int r1 = static_cast<int>(static_cast<int64_t>(rows) * (t + 1) / nt);
    if (r1 > r0) {
      const size_t offset = 2 * static_cast<size_t>(r0) * n;
      const cv::Mat src(r1 - r0, n, CV_32FC2, const_cast<float*>(in + offset));
      cv::Mat dst(r1 - r0, n, CV_32FC2, out + offset);
      cv::dft(src, dst, flags | cv::DFT_ROWS);
      if (scale != 1.0f) dst *= scale;
    }
  }
}

// The DFT of every column of a width x height complex image, in place, times scale: each
// OpenMP thread gathers blocks of adjacent columns into rows of its own buffer, runs cv::dft over
// them and scatters the result back.
void DftColumns(int width, int height, int flags, float scale, float* data) {
  constexpr int kBlock = 16;
#pragma omp parallel if (int64_t{width} * height >= kParallelMin)
  {
    std::vector<float> buffer(2 * static_cast<size_t>(kBlock) * height);
#pragma omp for schedule(static)
    for (int x0 = 0; x0 < width; x0 += kBlock) {
      const int nb = std::min(kBlock, width - x0);
      for (int y = 0; y < height; ++y)
        for (int c = 0; c < nb; ++c) {
          const size_t from = 2 * (static_cast<size_t>(y) * width + x0 + c);
          const size_t to = 2 * (static_cast<size_t>(c) * height + y);
          buffer[to] = data[from];
          buffer[to + 1] = data[from + 1];
        }
      cv::Mat block(nb, height, CV_32FC2, buffer.data());
      cv::dft(block, block, flags | cv::DFT_ROWS);
      if (scale != 1.0f) block *= scale;
      for (int y = 0; y < height; ++y)
        for (int c = 0; c < nb; ++c) {
          const size_t to = 2 * (static_cast<size_t>(y) * width + x0 + c);
          const size_t from = 2 * (static_cast<size_t>(c) * height + y);
          data[to] = buffer[from];
          data[to + 1] = buffer[from + 1];
        }
    }
  }
}

}  // namespace

void gl_fft_2d(int width, int height, int images, int sign, float scale, const float* in,
               float* out) {
  const size_t plane = static_cast<size_t>(width) * height;
  const int flags = sign > 0 ? cv::DFT_INVERSE : 0;
  for (int m = 0; m < images; ++m) {
    // Like the device's two gl_fft_rows passes: the rows, then the columns.
    DftRows(width, height, flags, 1.0f, in + 2 * plane * m, out + 2 * plane * m);
    DftColumns(width, height, flags, scale, out + 2 * plane * m);
  }
}

void gl_cross_power(const GlSpectralParams& p, const float* z, const int32_t* pairs,
                    const float* pair_f, const float* lx, const float* ly, float* q) {
  const int64_t total = static_cast<int64_t>(gl_correlation_planes(&p)) * p.width * p.height;
#pragma omp parallel for schedule(static) if (total >= kParallelMin)
  for (int64_t g = 0; g < total; ++g) gl_cross_power_at(&p, z, pairs, pair_f, lx, ly, g, q);
}

void gl_peak_rows(const GlSpectralParams& p, const float* corr, float* row_stats,
                  int32_t* row_arg) {
  const int rows = p.num_pairs * p.height;
#pragma omp parallel for schedule(static) if (int64_t{rows} * p.width >= kParallelMin)
  for (int r = 0; r < rows; ++r) gl_peak_row(&p, corr, r, row_stats, row_arg);
}

void gl_gather_peak(const GlSpectralParams& p, const float* corr, const int32_t* peaks,
                    int32_t radius, float* window) {
  const int total = p.num_pairs * (2 * radius + 1) * (2 * radius + 1);
  for (int g = 0; g < total; ++g) gl_gather_at(&p, corr, peaks, radius, g, window);
}

void gl_dft_upsample_rows(const GlUpsampleParams& p, const float* q, const float* kx, float* t) {
  const int total = p.num_pairs * p.count_y * p.samples;
#pragma omp parallel for schedule(static) if (int64_t{total} * p.count_x >= kParallelMin)
  for (int g = 0; g < total; ++g) gl_upsample_row_at(&p, q, kx, g, t);
}

void gl_dft_upsample_cols(const GlUpsampleParams& p, const float* t, const float* ky, float* out) {
  const int total = p.num_pairs * p.samples * p.samples;
#pragma omp parallel for schedule(static) if (int64_t{total} * p.count_y >= kParallelMin)
  for (int g = 0; g < total; ++g) gl_upsample_col_at(&p, t, ky, g, out);
}

void gl_magnitude_spectra(const GlSpectralParams& p, const float* z, const int32_t* pairs,
                          const float* hx, const float* hy, float* mag) {
  const int64_t total = static_cast<int64_t>(p.num_pairs) * p.width * p.height;
#pragma omp parallel for schedule(static) if (total >= kParallelMin)
  for (int64_t g = 0; g < total; ++g) gl_magnitude_at(&p, z, pairs, hx, hy, g, mag);
}

void gl_polar_resample(const GlPolarParams& p, const float* mag, const float* trig, float* polar) {
  const int64_t total = static_cast<int64_t>(p.images) * p.angles * p.radii;
#pragma omp parallel for schedule(static) if (total >= kParallelMin)
  for (int64_t g = 0; g < total; ++g) gl_polar_at(&p, mag, trig, g, polar);
}

}  // namespace gridloc::cpu
