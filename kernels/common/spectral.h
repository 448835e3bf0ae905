/* Phase correlation and Fourier-Mellin spectra (Rohde §III-B eqs. 2-3; Reddy & Chatterji 1996;
 * Guizar-Sicairos et al. 2008), shared by kernels/spectral.cl and fallback-cpu/spectral.cpp: the
 * parameter blocks and the per-item math of every spectral kernel except the FFT itself (the
 * device runs its own Stockham FFT, the CPU twin FFTW).
 *
 * A batch's real images ("slots": each distinct reference once, each pair's windowed, possibly
 * rotated moving image) travel two per complex plane, z = w s_2j + i w s_2j+1 (w: the slot's
 * apodization window); after the FFT their spectra are recovered per frequency k from Z(k) and
 * Z(-k): S_2j = (Z(k) + conj Z(-k)) / 2, S_2j+1 = (Z(k) - conj Z(-k)) / 2i. A batch of P pairs
 * over one reference takes ceil((P + 1) / 2) forward FFTs instead of P. The cross-power spectra
 * Q are Hermitian (their correlation surfaces are real), so two of them travel as one plane too,
 * Q_2j + i Q_2j+1, whose inverse FFT holds surface 2j in its real and 2j+1 in its imaginary part:
 * ceil(P / 2) inverse FFTs.
 * Complex arrays are interleaved (re, im) floats; images are row-major, x fastest. Every table
 * the math needs (windows, twiddles, rotations, high-pass factors, DFT kernels) is computed on
 * the host in double precision, so both sides start from identical floats. */
#ifndef GRIDLOC_KERNELS_COMMON_SPECTRAL_H_
#define GRIDLOC_KERNELS_COMMON_SPECTRAL_H_

#include "common/cl_compat.h"

/* Cross-power spectrum normalizations. */
#define GL_SPOMF 0 /* Q = D C* / (|D| |C|) (Rohde eq. 2), both sides phase only */
#define GL_POMF 1  /* Q = D C* / |C| (D at unit RMS), the reference side phase only */

/* One batch of image pairs of width x height pixels (powers of two). Slot s is image slots[4s + 1]
 * of the references (slots[4s] = GL_SLOT_REFERENCE) or of the moving images (GL_SLOT_MOVING),
 * times its window slot_wx[s][x] slot_wy[s][y]; slots[4s + 2] = 1 samples it rotated (bilinear,
 * about pixel (width/2, height/2)) by the angle whose cosine and sine are slot_f[2s],
 * slot_f[2s + 1]. Pair b correlates slot pairs[2b] (reference C) with slot pairs[2b + 1] (moving
 * D). The host's windows carry each image's 1 / (spectral RMS under the reference's window), so
 * that every slot's spectrum has an RMS magnitude of 1 (exactly for unrotated, unshifted
 * slots): the scale of the epsilon guard and of POMF (host/spectral_prep.cpp). */
#define GL_SLOT_REFERENCE 0
#define GL_SLOT_MOVING 1
typedef struct {
  gl_int width;
  gl_int height;
  gl_int num_pairs;
  gl_int mode;       /* GL_SPOMF | GL_POMF */
  float epsilon;     /* |X| is guarded as max(|X|, epsilon s_X) */
  float scale;       /* 1 / (width height): the inverse DFT's normalization */
  gl_int max_shift;  /* > 0: the peak is sought among circular shifts within +-max_shift px */
  gl_int log2_width; /* width = 2^log2_width, height = 2^log2_height: items index by shifts */
  gl_int log2_height;
  gl_int num_slots; /* real images, two per plane of the forward FFT */
  /* 1: the correlation surfaces at every other pixel along both axes (a quarter-size inverse
   * FFT), exact where the cross power vanishes outside the band |fx| <= band_x, |fy| <= band_y
   * and the band fits the smaller planes (band < width / 4, height / 4): the sampling theorem
   * (the low-pass weight's support, host/spectral_prep.cpp). 0: every pixel. */
  gl_int decimate;
  /* The low-pass weight's support in bins, |f| <= band (4.8 sigma or the cutoff; without a
   * low-pass every bin): the upsampled DFT's band, and with decimate what the cross power keeps. */
  gl_int band_x;
  gl_int band_y;
  gl_int pad0;
} GlSpectralParams;

/* Complex planes of the forward FFT (two slots each) and of the inverse FFT (two pairs each). */
GL_INLINE gl_int gl_spectrum_planes(const GlSpectralParams* p) { return (p->num_slots + 1) / 2; }
GL_INLINE gl_int gl_correlation_planes(const GlSpectralParams* p) { return (p->num_pairs + 1) / 2; }
/* The size of the cross-power and correlation planes: width x height, halved with decimate. */
GL_INLINE gl_int gl_surface_width(const GlSpectralParams* p) { return p->width >> p->decimate; }
GL_INLINE gl_int gl_surface_height(const GlSpectralParams* p) { return p->height >> p->decimate; }

/* One pass of the row FFT over consecutive rows of n complex values, `rows` rows per image (one
 * work-group per row of every image); sign -1 forward, +1 inverse; transpose = 1 writes row y of
 * an image as its column y (n rows of `rows` values), which makes two passes a 2D FFT in the
 * input's orientation; results times `scale`. */
typedef struct {
  gl_int n;
  gl_int log2n;
  gl_int rows;
  gl_int sign;
  gl_int transpose;
  float scale;
  gl_int twiddle_step; /* the table is for n twiddle_step points: its entry j twiddle_step is
                        * e^{-2 pi i j / n} (the decimated inverse reuses the images' tables) */
  gl_int pad1;
} GlFftParams;

/* The sample counts per axis of the host's upsampled-DFT levels (host/spectral_prep.hpp), here
 * so that the CPU twin can fix them at compile time. */
#define GL_UPSAMPLE_FINE_SAMPLES 8
#define GL_UPSAMPLE_COARSE_SAMPLES 16

/* The matrix-multiply DFT of Guizar-Sicairos et al. (2008): the correlation surface
 * q(x, y) = Re sum_k Q(k) e^{2 pi i (fx x / width + fy y / height)} / (width height) on a grid
 * of samples x samples points per pair. kx holds per pair, per band column kr (frequency column
 * k = gl_band_bin(kr)) and per sample s the factor e^{2 pi i fx(k) x_s / width} (complex; the
 * samples adjacent, as adjacent work-items read them), ky per pair, per sample s and frequency
 * row l the same along y. The sums
 * run over the band |fx| <= band_x, |fy| <= band_y only (the support of the low-pass weight;
 * band >= n/2 is every bin): count_x = min(2 band_x + 1, width) columns, likewise rows. */
typedef struct {
  gl_int width;
  gl_int height;
  gl_int num_pairs;
  gl_int samples;
  float scale; /* 1 / (width height) */
  gl_int band_x;
  gl_int band_y;
  gl_int count_x;
  gl_int count_y;
  /* The planes holding Q (gl_surface_width x gl_surface_height): band entry r lies at
   * gl_band_bin(r, band, count, plane side) in them. */
  gl_int plane_width;
  gl_int plane_height;
  gl_int pad0;
} GlUpsampleParams;

/* Polar resampling of magnitude spectra (Rohde §III-B): sample (angle j, radius i) of image m
 * reads magnitude image m at the frequency (rho_i cos phi_j, rho_i sin phi_j) cycles per pixel,
 * rho_i = rho0 + i drho, phi_j = j pi / angles; `trig` holds cos phi_j, sin phi_j. */
typedef struct {
  gl_int width; /* of the magnitude images */
  gl_int height;
  gl_int images; /* magnitude images (2 per pair: reference, moving) */
  gl_int angles;
  gl_int radii;
  float rho0;
  float drho;
  gl_int pad0;
} GlPolarParams;

/* The signed frequency of DFT bin k of n: k for k < n/2, k - n from n/2 on. */
GL_INLINE gl_int gl_signed_frequency(gl_int k, gl_int n) { return k < n / 2 ? k : k - n; }

/* Work-item g over consecutive 2^log2_w x 2^log2_h planes (of slots, pairs or pairs of pairs):
 * plane *b, index *i in it, and the pixel (or frequency) column *x and row *y (shifts and masks:
 * both sides are powers of two). */
GL_INLINE void gl_item_in(gl_int log2_w, gl_int log2_h, gl_long g, gl_int* b, gl_long* i, gl_int* x,
                          gl_int* y) {
  const gl_int log2_plane = log2_w + log2_h;
  *b = (gl_int)(g >> log2_plane);
  *i = g & (((gl_long)1 << log2_plane) - 1);
  *y = (gl_int)(*i >> log2_w);
  *x = (gl_int)(*i & ((1 << log2_w) - 1));
}

/* The same over width x height planes (the images and their spectra). */
GL_INLINE void gl_plane_item(const GlSpectralParams* p, gl_long g, gl_int* b, gl_long* i, gl_int* x,
                             gl_int* y) {
  gl_item_in(p->log2_width, p->log2_height, g, b, i, x, y);
}

/* The bilinear blend of the corners v00 (x0, y0), v10 (x0 + 1, y0), v01, v11 at fractions
 * (tx, ty) from (x0, y0). */
GL_INLINE float gl_bilinear_blend(float v00, float v10, float v01, float v11, float tx, float ty) {
  const float top = v00 + tx * (v10 - v00);
  const float bottom = v01 + tx * (v11 - v01);
  return top + ty * (bottom - top);
}

/* Bilinear sample of a width x height image at (x, y) pixels; 0 outside the pixel centres. */
GL_INLINE float gl_bilinear(GL_GLOBAL const float* img, gl_int width, gl_int height, float x,
                            float y) {
  const float fx0 = GL_FLOORF(x);
  const float fy0 = GL_FLOORF(y);
  const float last_x = (float)(width - 1);
  const float last_y = (float)(height - 1);
  const gl_int inside = (fx0 >= 0.0f) & (fy0 >= 0.0f) & (fx0 <= last_x) & (fy0 <= last_y);
  /* Without branches (the CPU twin's loops vectorize): the corner clamped into the image (NaN
   * to 0), so that the loads stay in it when the sample is outside and only the select drops
   * them. */
  const gl_int x0 = (gl_int)(fx0 >= 0.0f ? (fx0 < last_x ? fx0 : last_x) : 0.0f);
  const gl_int y0 = (gl_int)(fy0 >= 0.0f ? (fy0 < last_y ? fy0 : last_y) : 0.0f);
  const gl_int x1 = x0 + 1 < width ? x0 + 1 : x0;
  const gl_int y1 = y0 + 1 < height ? y0 + 1 : y0;
  const float tx = x - fx0;
  const float ty = y - fy0;
  const float v00 = img[(gl_long)y0 * width + x0];
  const float v10 = img[(gl_long)y0 * width + x1];
  const float v01 = img[(gl_long)y1 * width + x0];
  const float v11 = img[(gl_long)y1 * width + x1];
  const float v = gl_bilinear_blend(v00, v10, v01, v11, tx, ty);
  return inside ? v : 0.0f;
}

/* Where pixel (x, y) of a width x height image rotated about pixel (width/2, height/2) by the
 * angle of cosine c and sine sn samples the image: R(theta)(p - c) + c. */
GL_INLINE void gl_rotated_position(gl_int width, gl_int height, float c, float sn, gl_int x,
                                   gl_int y, float* sx, float* sy) {
  const float dx = (float)(x - width / 2);
  const float dy = (float)(y - height / 2);
  *sx = c * dx - sn * dy + (float)(width / 2);
  *sy = sn * dx + c * dy + (float)(height / 2);
}

/* Pixel (x, y) of the image rotated (gl_rotated_position), bilinearly sampled. */
GL_INLINE float gl_rotated_sample(GL_GLOBAL const float* img, gl_int width, gl_int height, float c,
                                  float sn, gl_int x, gl_int y) {
  float sx, sy;
  gl_rotated_position(width, height, c, sn, x, y, &sx, &sy);
  return gl_bilinear(img, width, height, sx, sy);
}

/* Slot s at pixel (x, y) (index i in the plane): its image times its window, rotated when the
 * slot asks for it (R(theta)(p - c) + c, c = (w/2, h/2)). */
GL_INLINE float gl_slot_value(const GlSpectralParams* p, GL_GLOBAL const float* refs,
                              GL_GLOBAL const float* movs, GL_GLOBAL const float* wx,
                              GL_GLOBAL const float* wy, GL_GLOBAL const gl_int* slots,
                              GL_GLOBAL const float* slot_f, gl_int s, gl_int x, gl_int y,
                              gl_long i) {
  const gl_long plane = (gl_long)p->width * p->height;
  GL_GLOBAL const float* img =
      (slots[4 * s] == GL_SLOT_REFERENCE ? refs : movs) + (gl_long)slots[4 * s + 1] * plane;
  const float w = wx[(gl_long)s * p->width + x] * wy[(gl_long)s * p->height + y];
  const float v = slots[4 * s + 2] ? gl_rotated_sample(img, p->width, p->height, slot_f[2 * s],
                                                       slot_f[2 * s + 1], x, y)
                                   : img[i];
  return w * v;
}

/* Work-item g of gl_spectral_pack (plane j, pixel (x, y)): z = slot 2j + i slot 2j+1 (0 past the
 * last slot). */
GL_INLINE void gl_pack_pixel(const GlSpectralParams* p, GL_GLOBAL const float* refs,
                             GL_GLOBAL const float* movs, GL_GLOBAL const float* wx,
                             GL_GLOBAL const float* wy, GL_GLOBAL const gl_int* slots,
                             GL_GLOBAL const float* slot_f, gl_long g, GL_GLOBAL float* z) {
  gl_int j, x, y;
  gl_long i;
  gl_plane_item(p, g, &j, &i, &x, &y);
  z[2 * g] = gl_slot_value(p, refs, movs, wx, wy, slots, slot_f, 2 * j, x, y, i);
  z[2 * g + 1] = 2 * j + 1 < p->num_slots
                     ? gl_slot_value(p, refs, movs, wx, wy, slots, slot_f, 2 * j + 1, x, y, i)
                     : 0.0f;
}

/* The spectrum of a slot at bin k from its packed plane Z: re_k, re_m are the parts of Z(k) and
 * Z(-k) that carry the slot as their real part (the real parts for an even slot, the imaginary
 * ones for an odd slot), im_k, im_m the other parts; half_sign is 0.5 (even) or -0.5 (odd). */
GL_INLINE void gl_unpack_parts(float re_k, float re_m, float im_k, float im_m, float half_sign,
                               float* v) {
  v[0] = 0.5f * (re_k + re_m);
  v[1] = half_sign * (im_k - im_m);
}

/* The spectrum of slot s at frequency (kx, ky), from its packed plane z. */
GL_INLINE void gl_unpack_slot(const GlSpectralParams* p, GL_GLOBAL const float* z, gl_int s,
                              gl_int kx, gl_int ky, float* v) {
  const gl_long plane = (gl_long)p->width * p->height;
  const gl_int mx = kx == 0 ? 0 : p->width - kx;
  const gl_int my = ky == 0 ? 0 : p->height - ky;
  GL_GLOBAL const float* zk = z + 2 * ((gl_long)(s >> 1) * plane + (gl_long)ky * p->width + kx);
  GL_GLOBAL const float* zm = z + 2 * ((gl_long)(s >> 1) * plane + (gl_long)my * p->width + mx);
  const gl_int odd = s & 1;
  gl_unpack_parts(zk[odd], zm[odd], zk[1 - odd], zm[1 - odd], odd ? -0.5f : 0.5f, v);
}

GL_INLINE float gl_magnitude(const float* v) { return GL_SQRTF(v[0] * v[0] + v[1] * v[1]); }

/* The epsilon guard of a magnitude: max(m, floor). */
GL_INLINE float gl_guarded(float m, float floor) { return m > floor ? m : floor; }

/* Rohde eqs. (2)-(3) at one frequency, from the reference's spectrum c and the moving image's d
 * (both of unit RMS magnitude): SPOMF Q = D C* / (|D| |C|), or POMF Q = D C* / |C|, with |X|
 * guarded as max(|X|, epsilon), times the frequency weight wl. */
GL_INLINE void gl_cross_power_bins(const float* c, const float* d, float epsilon, gl_int spomf,
                                   float wl, float* q) {
  /* max(|c|, epsilon) max(|d|, epsilon) as the root of the guarded squares' product: one square
   * root and one division for the bin (the two roots and four divisions of the normalized spectra
   * were half of the CPU twin's time); unit-RMS magnitudes guarded at epsilon (>= 1e-19, whose
   * square is a float) keep the product far from float's limits. */
  const float e2 = epsilon * epsilon;
  const float mc2 = gl_guarded(c[0] * c[0] + c[1] * c[1], e2);
  const float nd2 = spomf ? gl_guarded(d[0] * d[0] + d[1] * d[1], e2) : 1.0f;
  const float f = wl / GL_SQRTF(mc2 * nd2);
  q[0] = (d[0] * c[0] + d[1] * c[1]) * f;
  q[1] = (d[1] * c[0] - d[0] * c[1]) * f;
}

/* The cross-power spectrum of pair b at frequency (kx, ky) (gl_cross_power_bins), weighted by the
 * separable lx[kx] ly[ky] (ones, or a low-pass of mean 1). */
GL_INLINE void gl_pair_cross_power(const GlSpectralParams* p, GL_GLOBAL const float* z,
                                   GL_GLOBAL const gl_int* pairs, GL_GLOBAL const float* lx,
                                   GL_GLOBAL const float* ly, gl_int b, gl_int kx, gl_int ky,
                                   float* q) {
  float c[2], d[2];
  gl_unpack_slot(p, z, pairs[2 * b], kx, ky, c);
  gl_unpack_slot(p, z, pairs[2 * b + 1], kx, ky, d);
  gl_cross_power_bins(c, d, p->epsilon, p->mode == GL_SPOMF, lx[kx] * ly[ky], q);
}

/* The spectrum's bin of entry x of n = side >> decimate entries (the surface planes' layout):
 * itself without decimation; else the signed frequency gl_signed_frequency(x, n) taken modulo
 * side, or -1 outside +-band. */
GL_INLINE gl_int gl_surface_bin(gl_int x, gl_int side, gl_int decimate, gl_int band) {
  if (!decimate) return x;
  const gl_int f = gl_signed_frequency(x, side >> decimate);
  return (f > band || -f > band) ? -1 : (f < 0 ? f + side : f);
}

/* Work-item g of gl_cross_power (plane j, entry (x, y) of a surface plane: frequency (kx, ky),
 * gl_surface_bin): Q_2j + i Q_2j+1 (Q_2j alone past the last pair; 0 outside the band). */
GL_INLINE void gl_cross_power_at(const GlSpectralParams* p, GL_GLOBAL const float* z,
                                 GL_GLOBAL const gl_int* pairs, GL_GLOBAL const float* lx,
                                 GL_GLOBAL const float* ly, gl_long g, GL_GLOBAL float* q) {
  gl_int j, x, y;
  gl_long i;
  gl_item_in(p->log2_width - p->decimate, p->log2_height - p->decimate, g, &j, &i, &x, &y);
  const gl_int kx = gl_surface_bin(x, p->width, p->decimate, p->band_x);
  const gl_int ky = gl_surface_bin(y, p->height, p->decimate, p->band_y);
  float q0[2] = {0.0f, 0.0f}, q1[2] = {0.0f, 0.0f};
  if (kx >= 0 && ky >= 0) {
    gl_pair_cross_power(p, z, pairs, lx, ly, 2 * j, kx, ky, q0);
    if (2 * j + 1 < p->num_pairs) gl_pair_cross_power(p, z, pairs, lx, ly, 2 * j + 1, kx, ky, q1);
  }
  q[2 * g] = q0[0] - q1[1];
  q[2 * g + 1] = q0[1] + q1[0];
}

/* Pair b's correlation surface: the real (b even) or imaginary (b odd) parts of plane b / 2 of
 * the inverse FFT, two floats apart (gl_surface_width x gl_surface_height values). */
GL_INLINE GL_GLOBAL const float* gl_surface(const GlSpectralParams* p, GL_GLOBAL const float* corr,
                                            gl_int b) {
  return corr + 2 * (gl_long)(b >> 1) * gl_surface_width(p) * gl_surface_height(p) + (b & 1);
}

/* Work-item r = (b, y) of gl_peak_rows: over row y of pair b's correlation surface, the maximum
 * and its column (the lowest on ties), the sum and the sum of squares (for the PSR); max_shift
 * is in pixels of the images. */
GL_INLINE void gl_peak_row(const GlSpectralParams* p, GL_GLOBAL const float* corr, gl_int r,
                           GL_GLOBAL float* row_stats, GL_GLOBAL gl_int* row_arg) {
  const gl_int log2_h = p->log2_height - p->decimate;
  const gl_int w = gl_surface_width(p);
  const gl_int b = r >> log2_h;
  GL_GLOBAL const float* row = gl_surface(p, corr, b) + 2 * (gl_long)(r - (b << log2_h)) * w;
  float best = row[0];
  gl_int arg = 0;
  float sum = 0.0f;
  float sum2 = 0.0f;
  for (gl_int x = 0; x < w; ++x) {
    const float v = row[2 * x];
    const gl_int shift = (x <= w / 2 ? x : w - x) << p->decimate;
    if (v > best && (p->max_shift <= 0 || shift <= p->max_shift)) {
      best = v;
      arg = x;
    }
    sum += v;
    sum2 += v * v;
  }
  row_stats[3 * (gl_long)r] = best;
  row_stats[3 * (gl_long)r + 1] = sum;
  row_stats[3 * (gl_long)r + 2] = sum2;
  row_arg[r] = arg;
}

/* Work-item g of gl_gather_peak: element (i, j) of the (2 radius + 1)^2 window of pair b around
 * its peak (peaks[2b], peaks[2b + 1]), wrapped around the borders (circular correlation). */
GL_INLINE void gl_gather_at(const GlSpectralParams* p, GL_GLOBAL const float* corr,
                            GL_GLOBAL const gl_int* peaks, gl_int radius, gl_int g,
                            GL_GLOBAL float* window) {
  const gl_int side = 2 * radius + 1;
  const gl_int b = g / (side * side);
  const gl_int r = g - b * side * side;
  const gl_int j = r / side;
  const gl_int i = r - j * side;
  const gl_int w = gl_surface_width(p);
  const gl_int h = gl_surface_height(p);
  gl_int x = (peaks[2 * b] + i - radius) % w;
  gl_int y = (peaks[2 * b + 1] + j - radius) % h;
  x = x < 0 ? x + w : x;
  y = y < 0 ? y + h : y;
  window[g] = gl_surface(p, corr, b)[2 * ((gl_long)y * w + x)];
}

/* The bin of band entry r (of count) of n bins: 0 .. band, then n - band .. n - 1. */
GL_INLINE gl_int gl_band_bin(gl_int r, gl_int band, gl_int count, gl_int n) {
  return r <= band ? r : n - (count - r);
}

/* Work-item (b, band row r, sample s) of gl_dft_upsample_rows: T = sum_k W(l, k) kx(b, k, s)
 * over the band's columns k, l the band's row r, W = Q_2j + i Q_2j+1 the plane holding pair b's
 * Q (j = b / 2). Both Q are Hermitian and the band symmetric, so each one's DFT is real at any
 * point (the tables' Nyquist factors are real): W's gives pair b's in its real (b even) or
 * imaginary (b odd) part, which gl_dft_upsample_cols keeps. */
GL_INLINE void gl_upsample_row_at(const GlUpsampleParams* p, GL_GLOBAL const float* q,
                                  GL_GLOBAL const float* kx, gl_int g, GL_GLOBAL float* t) {
  const gl_int per_pair = p->count_y * p->samples;
  const gl_int b = g / per_pair;
  const gl_int r = g - b * per_pair;
  const gl_int lr = r / p->samples;
  const gl_int s = r - lr * p->samples;
  const gl_int l = gl_band_bin(lr, p->band_y, p->count_y, p->plane_height);
  GL_GLOBAL const float* row =
      q + 2 * ((gl_long)(b >> 1) * p->plane_width * p->plane_height + (gl_long)l * p->plane_width);
  GL_GLOBAL const float* e = kx + 2 * ((gl_long)b * p->count_x * p->samples + s);
  float re = 0.0f;
  float im = 0.0f;
  for (gl_int kr = 0; kr < p->count_x; ++kr) {
    const gl_int k = gl_band_bin(kr, p->band_x, p->count_x, p->plane_width);
    GL_GLOBAL const float* ek = e + 2 * (gl_long)kr * p->samples;
    re += row[2 * k] * ek[0] - row[2 * k + 1] * ek[1];
    im += row[2 * k] * ek[1] + row[2 * k + 1] * ek[0];
  }
  t[2 * (gl_long)g] = re;
  t[2 * (gl_long)g + 1] = im;
}

/* Work-item (b, sample row u, sample column s) of gl_dft_upsample_cols:
 * q = Re (b even) or Im (b odd) of sum_l ky(b, u, l) T(b, l, s) / (width height) over the band's
 * rows. */
GL_INLINE void gl_upsample_col_at(const GlUpsampleParams* p, GL_GLOBAL const float* t,
                                  GL_GLOBAL const float* ky, gl_int g, GL_GLOBAL float* out) {
  const gl_int per_pair = p->samples * p->samples;
  const gl_int b = g / per_pair;
  const gl_int r = g - b * per_pair;
  const gl_int u = r / p->samples;
  const gl_int s = r - u * p->samples;
  GL_GLOBAL const float* e = ky + 2 * ((gl_long)b * p->samples + u) * p->height;
  GL_GLOBAL const float* col = t + 2 * ((gl_long)b * p->count_y * p->samples + s);
  float sum = 0.0f;
  if (b & 1) {
    for (gl_int lr = 0; lr < p->count_y; ++lr) {
      const gl_int l = gl_band_bin(lr, p->band_y, p->count_y, p->height);
      GL_GLOBAL const float* v = col + 2 * (gl_long)lr * p->samples;
      sum += e[2 * l] * v[1] + e[2 * l + 1] * v[0];
    }
  } else {
    for (gl_int lr = 0; lr < p->count_y; ++lr) {
      const gl_int l = gl_band_bin(lr, p->band_y, p->count_y, p->height);
      GL_GLOBAL const float* v = col + 2 * (gl_long)lr * p->samples;
      sum += e[2 * l] * v[0] - e[2 * l + 1] * v[1];
    }
  }
  out[g] = sum * p->scale;
}

/* Work-item g of gl_magnitude_spectra (pair b, frequency (kx, ky)): |C| H and |D| H with the
 * high-pass emphasis H = (1 - X)(2 - X), X = cos(pi xi) cos(pi eta) (Reddy & Chatterji 1996);
 * hx[kx] = cos(pi xi), hy[ky] = cos(pi eta). Writes magnitude images 2b (reference), 2b + 1. */
GL_INLINE void gl_magnitude_at(const GlSpectralParams* p, GL_GLOBAL const float* z,
                               GL_GLOBAL const gl_int* pairs, GL_GLOBAL const float* hx,
                               GL_GLOBAL const float* hy, gl_long g, GL_GLOBAL float* mag) {
  const gl_long plane = (gl_long)p->width * p->height;
  gl_int b, kx, ky;
  gl_long i;
  gl_plane_item(p, g, &b, &i, &kx, &ky);
  float c[2], d[2];
  gl_unpack_slot(p, z, pairs[2 * b], kx, ky, c);
  gl_unpack_slot(p, z, pairs[2 * b + 1], kx, ky, d);
  const float x = hx[kx] * hy[ky];
  const float h = (1.0f - x) * (2.0f - x);
  mag[2 * (gl_long)b * plane + i] = gl_magnitude(c) * h;
  mag[(2 * (gl_long)b + 1) * plane + i] = gl_magnitude(d) * h;
}

/* Work-item g of gl_polar_resample (image m, angle j, radius i): bilinear sample of magnitude
 * image m at frequency bin (rho cos phi width, rho sin phi height), wrapped (the spectrum is
 * periodic). */
GL_INLINE void gl_polar_at(const GlPolarParams* p, GL_GLOBAL const float* mag,
                           GL_GLOBAL const float* trig, gl_long g, GL_GLOBAL float* polar) {
  const gl_long per_image = (gl_long)p->angles * p->radii;
  const gl_int m = (gl_int)(g / per_image);
  const gl_int r = (gl_int)(g - (gl_long)m * per_image);
  const gl_int j = r / p->radii;
  const gl_int i = r - j * p->radii;
  const float rho = p->rho0 + (float)i * p->drho;
  const float fx = rho * trig[2 * j] * (float)p->width;
  const float fy = rho * trig[2 * j + 1] * (float)p->height;
  const float x0f = GL_FLOORF(fx);
  const float y0f = GL_FLOORF(fy);
  const float tx = fx - x0f;
  const float ty = fy - y0f;
  gl_int x0 = (gl_int)x0f % p->width;
  gl_int y0 = (gl_int)y0f % p->height;
  x0 = x0 < 0 ? x0 + p->width : x0;
  y0 = y0 < 0 ? y0 + p->height : y0;
  const gl_int x1 = x0 + 1 == p->width ? 0 : x0 + 1;
  const gl_int y1 = y0 + 1 == p->height ? 0 : y0 + 1;
  GL_GLOBAL const float* img = mag + (gl_long)m * p->width * p->height;
  const float v00 = img[(gl_long)y0 * p->width + x0];
  const float v10 = img[(gl_long)y0 * p->width + x1];
  const float v01 = img[(gl_long)y1 * p->width + x0];
  const float v11 = img[(gl_long)y1 * p->width + x1];
  const float top = v00 + tx * (v10 - v00);
  const float bottom = v01 + tx * (v11 - v01);
  polar[g] = top + ty * (bottom - top);
}

#endif /* GRIDLOC_KERNELS_COMMON_SPECTRAL_H_ */
