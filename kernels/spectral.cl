/* Phase correlation and Fourier-Mellin spectra (Rohde §III-B eqs. 2-3): apodized slot packing,
 * a mixed radix-2/4 Stockham FFT of rows in local memory (two transposing passes make a 2D
 * FFT), the SPOMF/POMF cross-power spectrum, the correlation peak per row and the window around
 * it, the matrix-multiply DFT that samples the correlation between pixels (Guizar-Sicairos et
 * al. 2008), high-pass emphasized magnitude spectra and their polar resampling.
 * CPU twin: fallback-cpu/spectral.cpp (FFTW for the FFT); the per-item math is in
 * common/spectral.h. */
#pragma OPENCL FP_CONTRACT OFF

#include "common/spectral.h"

/* One work-item per (plane, pixel): z = slot 2j + i slot 2j+1, each windowed (and rotated on
 * request). */
__kernel void gl_spectral_pack(const GlSpectralParams p, __global const float* refs,
                               __global const float* movs, __global const float* wx,
                               __global const float* wy, __global const int* slots,
                               __global const float* slot_f, __global float* z) {
  const long g = get_global_id(0);
  if (g >= (long)gl_spectrum_planes(&p) * p.width * p.height) return;
  gl_pack_pixel(&p, refs, movs, wx, wy, slots, slot_f, g, z);
}

float2 gl_cmul(float2 a, float2 b) {
  return (float2)(a.x * b.x - a.y * b.y, a.x * b.y + a.y * b.x);
}

/* One work-group per row (of every image): the row's DFT of length n = 2^log2n, sign p.sign,
 * as Stockham autosort stages ping-ponging between the two halves of `buf` (2 n values of local
 * memory): one radix-2 stage when log2n is odd, then radix-4 stages; each work-item handles
 * butterflies j = local id, local id + local size, ... `twiddle` holds e^{-2 pi i j / m}, m =
 * n twiddle_step (host-computed in double), read every twiddle_step entries; the inverse uses its
 * conjugate. The result, times p.scale, goes to
 * `out` row-major or (p.transpose) as column y of an n x rows image. */
__kernel void gl_fft_rows(const GlFftParams p, __global const float2* in, __global float2* out,
                          __global const float2* twiddle, __local float2* buf) {
  const int row = get_group_id(0);
  const int lid = get_local_id(0);
  const int lsz = get_local_size(0);
  const int n = p.n;
  __local float2* a = buf;
  __local float2* b = buf + n;
  __global const float2* src = in + (long)row * n;
  for (int x = lid; x < n; x += lsz) a[x] = src[x];
  barrier(CLK_LOCAL_MEM_FENCE);

  int ns = 1;
  if (p.log2n & 1) {
    for (int j = lid; j < n / 2; j += lsz) {
      const float2 v0 = a[j];
      const float2 v1 = a[j + n / 2];
      b[2 * j] = v0 + v1;
      b[2 * j + 1] = v0 - v1;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    __local float2* t = a;
    a = b;
    b = t;
    ns = 2;
  }
  const float sign = (float)p.sign;
  for (; ns < n; ns *= 4) {
    const int stride = n / (4 * ns);
    for (int j = lid; j < n / 4; j += lsz) {
      const int k = j & (ns - 1);
      const int tw = k * stride * p.twiddle_step;
      float2 w1 = twiddle[tw];
      float2 w2 = twiddle[2 * tw];
      float2 w3 = twiddle[3 * tw];
      if (p.sign > 0) {
        w1.y = -w1.y;
        w2.y = -w2.y;
        w3.y = -w3.y;
      }
      const float2 v0 = a[j];
      const float2 v1 = gl_cmul(a[j + n / 4], w1);
      const float2 v2 = gl_cmul(a[j + n / 2], w2);
      const float2 v3 = gl_cmul(a[j + 3 * n / 4], w3);
      const float2 a0 = v0 + v2;
      const float2 a1 = v0 - v2;
      const float2 a2 = v1 + v3;
      const float2 d = v1 - v3;
      const float2 a3 = (float2)(-sign * d.y, sign * d.x); /* (v1 - v3) * (sign i) */
      const int base = 4 * (j - k) + k;
      b[base] = a0 + a2;
      b[base + ns] = a1 + a3;
      b[base + 2 * ns] = a0 - a2;
      b[base + 3 * ns] = a1 - a3;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    __local float2* t = a;
    a = b;
    b = t;
  }

  if (p.transpose) {
    const int image = row / p.rows;
    const int y = row - image * p.rows;
    __global float2* dst = out + (long)image * n * p.rows + y;
    for (int x = lid; x < n; x += lsz) dst[(long)x * p.rows] = a[x] * p.scale;
  } else {
    __global float2* dst = out + (long)row * n;
    for (int x = lid; x < n; x += lsz) dst[x] = a[x] * p.scale;
  }
}

/* One work-item per (plane, entry of a surface plane): the cross-power spectra of two pairs
 * (Rohde eqs. 2-3). */
__kernel void gl_cross_power(const GlSpectralParams p, __global const float* z,
                             __global const int* pairs, __global const float* lx,
                             __global const float* ly, __global float* q) {
  const long g = get_global_id(0);
  if (g >= (long)gl_correlation_planes(&p) * gl_surface_width(&p) * gl_surface_height(&p)) return;
  gl_cross_power_at(&p, z, pairs, lx, ly, g, q);
}

/* One work-item per (pair, row) of the correlation surfaces: max, argmax, sum, sum of squares. */
__kernel void gl_peak_rows(const GlSpectralParams p, __global const float* corr,
                           __global float* row_stats, __global int* row_arg) {
  const int r = get_global_id(0);
  if (r >= p.num_pairs * gl_surface_height(&p)) return;
  gl_peak_row(&p, corr, r, row_stats, row_arg);
}

/* One work-item per (pair, window element): the wrapped window around each pair's peak. */
__kernel void gl_gather_peak(const GlSpectralParams p, __global const float* corr,
                             __global const int* peaks, const int radius, __global float* window) {
  const int g = get_global_id(0);
  if (g >= p.num_pairs * (2 * radius + 1) * (2 * radius + 1)) return;
  gl_gather_at(&p, corr, peaks, radius, g, window);
}

/* One work-item per (pair, band row of the spectrum, sample column): the first matrix product
 * of the upsampled DFT. */
__kernel void gl_dft_upsample_rows(const GlUpsampleParams p, __global const float* q,
                                   __global const float* kx, __global float* t) {
  const int g = get_global_id(0);
  if (g >= p.num_pairs * p.count_y * p.samples) return;
  gl_upsample_row_at(&p, q, kx, g, t);
}

/* One work-item per (pair, sample row, sample column): the correlation at that sample. */
__kernel void gl_dft_upsample_cols(const GlUpsampleParams p, __global const float* t,
                                   __global const float* ky, __global float* out) {
  const int g = get_global_id(0);
  if (g >= p.num_pairs * p.samples * p.samples) return;
  gl_upsample_col_at(&p, t, ky, g, out);
}

/* One work-item per (pair, frequency): the high-pass emphasized magnitudes of both images. */
__kernel void gl_magnitude_spectra(const GlSpectralParams p, __global const float* z,
                                   __global const int* pairs, __global const float* hx,
                                   __global const float* hy, __global float* mag) {
  const long g = get_global_id(0);
  if (g >= (long)p.num_pairs * p.width * p.height) return;
  gl_magnitude_at(&p, z, pairs, hx, hy, g, mag);
}

/* One work-item per (magnitude image, angle, radius): the polar sample. */
__kernel void gl_polar_resample(const GlPolarParams p, __global const float* mag,
                                __global const float* trig, __global float* polar) {
  const long g = get_global_id(0);
  if (g >= (long)p.images * p.angles * p.radii) return;
  gl_polar_at(&p, mag, trig, g, polar);
}
