// Host side of phase correlation (Rohde §III-B; Guizar-Sicairos et al. 2008): kernel inputs,
// polar tables and the shared driver (integer peak, paraboloid, PSR, upsampled-DFT levels).
#include "host/spectral_prep.hpp"

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <map>
#include <string>
#include <utility>

#include "gridloc/error.hpp"

namespace gridloc::internal {
namespace {

Error Invalid(const std::string& message) {
  return Error(ErrorCode::kInvalidArgument, "phase correlation: " + message);
}

// The periodic Hann window of n samples, symmetric about n/2 + offset (n/2: the rotation
// centre); or ones. The cosines by rotation from the first, in double (a rounding of ~1e-16 per
// sample, far below a float's; each call's own cosines were 1 % of a 512 x 512 correlation).
std::vector<float> Window(int n, bool apodize, double offset = 0.0) {
  std::vector<float> w(static_cast<size_t>(n), 1.0f);
  if (!apodize) return w;
  const std::complex<double> step = std::polar(1.0, 2.0 * M_PI / n);
  std::complex<double> e = std::polar(1.0, -2.0 * M_PI * offset / n);
  for (int i = 0; i < n; ++i, e *= step) w[i] = static_cast<float>(0.5 - 0.5 * e.real());
  return w;
}

// The Gaussian frequency weight of sigma cycles per pixel over the n bins, 0 beyond `band` bins
// from 0 (|f| > band), of mean 1 over the n bins; or ones.
std::vector<float> Lowpass(int n, double sigma, int band) {
  std::vector<float> w(static_cast<size_t>(n), 1.0f);
  if (sigma <= 0.0) return w;
  std::vector<double> v(n);
  double sum = 0.0;
  for (int k = 0; k < n; ++k) {
    const int f = gl_signed_frequency(k, n);
    const double x = static_cast<double>(f) / n;
    v[k] = std::abs(f) <= band ? std::exp(-0.5 * x * x / (sigma * sigma)) : 0.0;
    sum += v[k];
  }
  for (int k = 0; k < n; ++k) w[k] = static_cast<float>(v[k] * n / sum);
  return w;
}

// e^{-2 pi i j / n} for j < n, interleaved; computed once per n and thread.
const std::vector<float>& Twiddles(int n) {
  thread_local std::map<int, std::vector<float>> tables;
  std::vector<float>& t = tables[n];
  if (t.empty()) {
    t.resize(2 * static_cast<size_t>(n));
    for (int j = 0; j < n; ++j) {
      const double a = -2.0 * M_PI * j / n;
      t[2 * j] = static_cast<float>(std::cos(a));
      t[2 * j + 1] = static_cast<float>(std::sin(a));
    }
  }
  return t;
}

// The sum of (wx v)^2 over n values, in double in 8 independent lanes (a loop the compiler
// vectorizes without reassociating a reduction: a single accumulator's chain of additions took a
// fifth of a 512^2 phase correlation), then across the lanes. A float's square is finite in
// double: the sum is non-finite exactly where a value is (0 inf is NaN).
double WindowedEnergy(const float* v, const float* wx, int n) {
  constexpr int kLanes = 8;
  double lane[kLanes] = {};
  int x = 0;
  for (; x + kLanes <= n; x += kLanes)
    for (int j = 0; j < kLanes; ++j) {
      const double t = static_cast<double>(wx[x + j]) * v[x + j];
      lane[j] += t * t;
    }
  double sum = 0.0;
  for (; x < n; ++x) {
    const double t = static_cast<double>(wx[x]) * v[x];
    sum += t * t;
  }
  for (const double l : lane) sum += l;
  return sum;
}

// The RMS magnitude of the spectrum of the windowed image (Parseval: mean |X|^2 over the
// frequencies = sum of the squared windowed pixels). Throws for non-finite pixels and for an
// image that is zero under the window. The rows' energies on all threads (large images), summed
// in row order: the same value on any number of threads.
double SpectralRms(const float* img, int width, int height, const std::vector<float>& wx,
                   const std::vector<float>& wy, const std::string& what) {
  std::vector<double> rows(height);
#pragma omp parallel for schedule(guided) if (int64_t{width} * height >= (int64_t{1} << 17))
  for (int y = 0; y < height; ++y)
    rows[y] = WindowedEnergy(img + static_cast<size_t>(y) * width, wx.data(), width) *
              (static_cast<double>(wy[y]) * wy[y]);
  double sum = 0.0;
  for (int y = 0; y < height; ++y) {
    if (!std::isfinite(rows[y])) {  // (inf times a zero weight is NaN: still caught)
      const float* row = img + static_cast<size_t>(y) * width;
      for (int x = 0; x < width; ++x)
        if (!std::isfinite(row[x]))
          throw Invalid(what + " has a non-finite pixel at (" + std::to_string(x) + ", " +
                        std::to_string(y) + ")");
    }
    sum += rows[y];
  }
  if (!(sum > 0.0))
    throw Invalid(what + " is zero everywhere (under the window): nothing to match");
  return std::sqrt(sum);
}

// The sidelobe leaves out (2 r + 1)^2 surface samples around the best one: r = sidelobe_radius
// on full surfaces; on decimated ones (samples 2 px apart) half of it, rounded down (at least 1),
// so that the nearest samples it keeps lie where the full surface's nearest do (radius + 1 px
// from the peak for an odd radius): the sidelobe statistics of a peak's own tail match.
int SidelobeSamples(int sidelobe_radius, int decimate) {
  return decimate ? std::max(1, sidelobe_radius / 2) : sidelobe_radius;
}

}  // namespace

bool IsSpectralSize(int n) {
  return n >= kMinSpectralSize && n <= kMaxSpectralSize && (n & (n - 1)) == 0;
}

void CheckSpectralSize(int n, const char* what) {
  if (!IsSpectralSize(n))
    throw Invalid(std::string(what) + " " + std::to_string(n) + " is not a power of two in [" +
                  std::to_string(kMinSpectralSize) + ", " + std::to_string(kMaxSpectralSize) + "]");
}

int LowpassBand(int n, const PhaseCorrelationOptions& options) {
  if (!(options.lowpass_sigma > 0.0)) return n / 2;
  const double b = options.lowpass_cutoff > 0.0 ? std::floor(options.lowpass_cutoff * n)
                                                : std::ceil(4.8 * options.lowpass_sigma * n);
  // (clamped as a double: a non-finite option, refused by PrepareSpectral, converts to no int)
  return b >= 1.0 ? static_cast<int>(std::min(b, 0.5 * n)) : 1;
}

bool SurfaceDecimates(int width, int height, const PhaseCorrelationOptions& options) {
  const int sidelobe_half = SidelobeSamples(options.sidelobe_radius, 1);
  return options.decimate_surface && options.lowpass_sigma > 0.0 &&
         options.subpixel != SubPixel::kNone && LowpassBand(width, options) < width / 4 &&
         LowpassBand(height, options) < height / 4 &&
         int64_t{2 * sidelobe_half + 1} * (2 * sidelobe_half + 1) <
             int64_t{width / 2} * (height / 2);
}

SpectralInput PrepareSpectral(int width, int height, const float* references, int num_references,
                              const float* moving, int num_moving,
                              const std::vector<PairSpec>& pairs,
                              const PhaseCorrelationOptions& options, bool apodize_x,
                              bool apodize_y, SpectralScales* scales) {
  CheckSpectralSize(width, "image width");
  CheckSpectralSize(height, "image height");
  if (references == nullptr || moving == nullptr || num_references <= 0 || num_moving <= 0)
    throw Invalid("no images given");
  if (pairs.empty()) throw Invalid("no image pairs given");
  if (!(options.epsilon >= 0.0) || !std::isfinite(options.epsilon))
    throw Invalid("epsilon must be finite and >= 0");
  if (options.epsilon > 0.0 && options.epsilon < 1e-19)  // (the kernels guard its square)
    throw Invalid("epsilon must be 0 or at least 1e-19");
  if (options.max_shift < 0) throw Invalid("max_shift must be >= 0");
  const int side = 2 * options.sidelobe_radius + 1;
  if (options.sidelobe_radius < 1 || static_cast<int64_t>(side) * side >= int64_t{width} * height)
    throw Invalid("sidelobe_radius " + std::to_string(options.sidelobe_radius) +
                  " leaves no sidelobe on a " + std::to_string(width) + " x " +
                  std::to_string(height) + " image (need >= 1 and (2r + 1)^2 < pixels)");

  SpectralInput in;
  GlSpectralParams& p = in.params;
  p.width = width;
  p.height = height;
  while ((1 << p.log2_width) < width) ++p.log2_width;
  while ((1 << p.log2_height) < height) ++p.log2_height;
  p.num_pairs = static_cast<int32_t>(pairs.size());
  p.mode = options.cross_power == CrossPower::kPomf ? GL_POMF : GL_SPOMF;
  p.epsilon = static_cast<float>(options.epsilon);
  p.max_shift = options.max_shift;
  p.scale = static_cast<float>(1.0 / (static_cast<double>(width) * height));
  in.references = references;
  in.num_references = num_references;
  in.moving = moving;
  in.num_moving = num_moving;
  const std::vector<float> window_x = Window(width, options.apodize && apodize_x);
  const std::vector<float> window_y = Window(height, options.apodize && apodize_y);
  if (!(options.lowpass_sigma >= 0.0) || !std::isfinite(options.lowpass_sigma))
    throw Invalid("lowpass_sigma must be finite and >= 0");
  if (!(options.lowpass_cutoff >= 0.0) || !std::isfinite(options.lowpass_cutoff))
    throw Invalid("lowpass_cutoff must be finite and >= 0");
  p.band_x = LowpassBand(width, options);
  p.band_y = LowpassBand(height, options);
  in.lowpass_x = Lowpass(width, options.lowpass_sigma, p.band_x);
  in.lowpass_y = Lowpass(height, options.lowpass_sigma, p.band_y);

  // The surfaces at every other pixel (GlSpectralParams::decimate) where the band fits half the
  // bins, the sub-pixel step takes them and a sidelobe is left. The cross power then carries a
  // quarter of its weight, so that the quarter-size inverse FFT's 1 / (width height / 4) gives
  // the surface's values.
  p.decimate = SurfaceDecimates(width, height, options) ? 1 : 0;
  if (p.decimate) {
    p.scale = static_cast<float>(4.0 / (static_cast<double>(width) * height));
    for (float& v : in.lowpass_x) v *= 0.5f;
    for (float& v : in.lowpass_y) v *= 0.5f;
  }
  in.twiddle_x = Twiddles(width);
  in.twiddle_y = Twiddles(height);
  in.subpixel = options.subpixel;
  in.sidelobe_radius = options.sidelobe_radius;

  const size_t plane = static_cast<size_t>(width) * height;
  SpectralScales own;
  SpectralScales& sc = scales ? *scales : own;
  sc.reference.resize(num_references, -1.0);
  sc.moving.resize(num_moving, -1.0);
  std::vector<double>& s_ref = sc.reference;
  std::vector<double>& s_mov = sc.moving;
  // The slots: each reference once (its window), each distinct windowed, rotated moving image.
  std::vector<int> ref_slot(num_references, -1);
  std::vector<std::pair<PairSpec, int>> moving_slots;  // what a moving image's slot holds, slot
  // A slot's window carries 1 / (its image's spectral RMS) along x: every slot enters the FFT
  // at unit spectral RMS, whatever the images' scale (|X|^2 of spectra of 1e21-valued pixels
  // overflows a float, of 1e-24-valued ones underflows: the cross power was 0 or unnormalized).
  auto add_slot = [&](int source, int image, bool rotate, double rotation,
                      const std::vector<float>& wx, const std::vector<float>& wy, double rms) {
    in.slots.insert(in.slots.end(), {source, image, rotate ? 1 : 0, 0});
    in.slot_f.insert(in.slot_f.end(), {static_cast<float>(std::cos(rotation)),
                                       static_cast<float>(std::sin(rotation))});
    for (const float w : wx) in.slot_wx.push_back(static_cast<float>(w / rms));
    in.slot_wy.insert(in.slot_wy.end(), wy.begin(), wy.end());
    return static_cast<int>(in.slots.size() / 4) - 1;
  };
  for (const PairSpec& s : pairs) {
    if (s.reference < 0 || s.reference >= num_references || s.moving < 0 || s.moving >= num_moving)
      throw Invalid("a pair names an image that is not given");
    if (!std::isfinite(s.rotation) || !std::isfinite(s.window_dx) || !std::isfinite(s.window_dy))
      throw Invalid("non-finite rotation or window offset");
    if (s_ref[s.reference] < 0.0)
      s_ref[s.reference] = SpectralRms(references + plane * s.reference, width, height, window_x,
                                       window_y, "the reference image");
    if (ref_slot[s.reference] < 0)
      ref_slot[s.reference] = add_slot(GL_SLOT_REFERENCE, s.reference, false, 0.0, window_x,
                                       window_y, s_ref[s.reference]);
    if (s_mov[s.moving] < 0.0)
      s_mov[s.moving] = SpectralRms(moving + plane * s.moving, width, height, window_x, window_y,
                                    "the moving image");
    // The window offsets only matter along apodized axes.
    const double wdx = options.apodize && apodize_x ? s.window_dx : 0.0;
    const double wdy = options.apodize && apodize_y ? s.window_dy : 0.0;
    int slot = -1;
    for (const auto& [o, o_slot] : moving_slots)
      if (o.moving == s.moving && o.rotate == s.rotate && (!s.rotate || o.rotation == s.rotation) &&
          o.window_dx == wdx && o.window_dy == wdy)
        slot = o_slot;
    if (slot < 0) {
      slot = add_slot(GL_SLOT_MOVING, s.moving, s.rotate, s.rotation,
                      Window(width, options.apodize && apodize_x, wdx),
                      Window(height, options.apodize && apodize_y, wdy), s_mov[s.moving]);
      moving_slots.push_back({{s.reference, s.moving, s.rotate, s.rotation, wdx, wdy}, slot});
    }
    in.pairs.insert(in.pairs.end(), {ref_slot[s.reference], slot});
  }
  p.num_slots = static_cast<int32_t>(in.slots.size() / 4);
  return in;
}

double ImageSpectralRms(const float* image, int width, int height,
                        const PhaseCorrelationOptions& options, bool apodize_x, bool apodize_y,
                        const std::string& what) {
  return SpectralRms(image, width, height, Window(width, options.apodize && apodize_x),
                     Window(height, options.apodize && apodize_y), what);
}

PolarRequest PreparePolar(const SpectralInput& in, int angles, int radii, double min_radius) {
  CheckSpectralSize(angles, "polar angles");
  CheckSpectralSize(radii, "polar radii");
  if (!(min_radius >= 0.0 && min_radius < 0.5))
    throw Invalid("min_radius must be in [0, 0.5) cycles per pixel");
  PolarRequest r;
  GlPolarParams& p = r.params;
  p.width = in.params.width;
  p.height = in.params.height;
  p.images = 2 * in.params.num_pairs;
  p.angles = angles;
  p.radii = radii;
  p.rho0 = static_cast<float>(min_radius);
  p.drho = static_cast<float>((0.5 - min_radius) / radii);
  r.hx.resize(p.width);
  r.hy.resize(p.height);
  for (int k = 0; k < p.width; ++k)
    r.hx[k] = static_cast<float>(std::cos(M_PI * gl_signed_frequency(k, p.width) / p.width));
  for (int k = 0; k < p.height; ++k)
    r.hy[k] = static_cast<float>(std::cos(M_PI * gl_signed_frequency(k, p.height) / p.height));
  r.trig.resize(2 * static_cast<size_t>(angles));
  for (int j = 0; j < angles; ++j) {
    r.trig[2 * j] = static_cast<float>(std::cos(M_PI * j / angles));
    r.trig[2 * j + 1] = static_cast<float>(std::sin(M_PI * j / angles));
  }
  return r;
}

void UpsampleTables(const SpectralInput& in, const std::vector<double>& cx,
                    const std::vector<double>& cy, int samples, double h, GlUpsampleParams* p,
                    std::vector<float>* kx, std::vector<float>* ky) {
  const int w = in.params.width, hh = in.params.height, n = in.params.num_pairs;
  const int s = samples;
  p->width = w;
  p->height = hh;
  p->num_pairs = n;
  p->samples = s;
  p->scale = in.params.scale;
  p->band_x = in.params.band_x;
  p->band_y = in.params.band_y;
  p->count_x = std::min(2 * p->band_x + 1, w);
  // A single pair's Q(-l, -k) = conj Q(l, k), and the band's columns are symmetric, so row -l's
  // sum over them is the conjugate of row l's, and so are the rows' factors: the real part the
  // columns' sum keeps is Re(row 0) + 2 Re(row l) summed over l = 1 .. band_y. (Not where the
  // band holds the Nyquist row, its own mirror.)
  const bool fold = n == 1 && 2 * p->band_y + 1 < hh;
  p->count_y = fold ? p->band_y + 1 : std::min(2 * p->band_y + 1, hh);
  p->plane_width = gl_surface_width(&in.params);
  p->plane_height = gl_surface_height(&in.params);
  kx->resize(2 * static_cast<size_t>(n) * p->count_x * s);
  ky->resize(2 * static_cast<size_t>(n) * s * hh);
  // e^{2 pi i f pos_i / len} for the samples pos_i = centre + (i - (s - 1) / 2) h of a pair,
  // frequency bin k, into out[i * stride]: the first sample's phase and the step's reduced
  // exactly before the trigonometry, the others by complex multiplication in double (a rounding
  // of ~1e-16 per sample; two sincos per bin instead of one per sample).
  auto factors = [s, h](double centre, int k, int len, float* out, size_t stride) {
    const double f = gl_signed_frequency(k, len);
    const double first = std::remainder(f * (centre - 0.5 * (s - 1) * h), len) / len;
    const double step = std::remainder(f * h, len) / len;
    const std::complex<double> e = std::polar(1.0, 2.0 * M_PI * step);
    std::complex<double> v = std::polar(1.0, 2.0 * M_PI * first);
    for (int i = 0; i < s; ++i, v *= e) {
      out[i * stride] = static_cast<float>(v.real());
      // The Nyquist bin is its own mirror: its real factor keeps the DFT of a Hermitian spectrum
      // real between pixels (two pairs share a plane, gl_dft_upsample_rows).
      out[i * stride + 1] = 2 * k == len ? 0.0f : static_cast<float>(v.imag());
    }
  };
  // Only the band's bins, the only ones the kernels read: kx per (pair, band column, sample),
  // ky per (pair, sample, row bin; the rows outside the band are left as they are).
  for (int b = 0; b < n; ++b) {
    for (int r = 0; r < p->count_x; ++r)
      factors(cx[b], gl_band_bin(r, p->band_x, p->count_x, w), w,
              kx->data() + 2 * (static_cast<size_t>(b) * p->count_x + r) * s, 2);
    for (int r = 0; r < p->count_y; ++r) {
      const int k = gl_band_bin(r, p->band_y, p->count_y, hh);
      float* e = ky->data() + 2 * (static_cast<size_t>(b) * s * hh + k);
      factors(cy[b], k, hh, e, 2 * static_cast<size_t>(hh));
      if (fold && k > 0)
        for (int i = 0; i < s; ++i) {
          e[2 * static_cast<size_t>(hh) * i] *= 2.0f;
          e[2 * static_cast<size_t>(hh) * i + 1] *= 2.0f;
        }
    }
  }
}

namespace {

// The least-squares z = a + b x + c y + d x^2 + e x y + f y^2 through a 3 x 3 neighbourhood
// (x, y in {-1, 0, 1}).
struct Quadric {
  double a, b, c, d, e, f;
};

template <typename T>
Quadric FitQuadric(const T* z) {
  double sz = 0, sx = 0, sy = 0, sxy = 0, sx2 = 0, sy2 = 0;
  for (int j = -1; j <= 1; ++j) {
    for (int i = -1; i <= 1; ++i) {
      const double v = z[(j + 1) * 3 + (i + 1)];
      sz += v;
      sx += i * v;
      sy += j * v;
      sxy += i * j * v;
      sx2 += i * i * v;
      sy2 += j * j * v;
    }
  }
  Quadric q;
  q.b = sx / 6.0;
  q.c = sy / 6.0;
  q.e = sxy / 4.0;
  const double u = 0.5 * (sx2 + sy2 - 4.0 * sz / 3.0);  // d + f
  q.d = 0.5 * (u + 0.5 * (sx2 - sy2));
  q.f = 0.5 * (u - 0.5 * (sx2 - sy2));
  q.a = (sz - 6.0 * u) / 9.0;
  return q;
}

// The quadric's maximum within [-1, 1]^2, else a parabola along each axis through the centre row
// and column of z: offset and value.
template <typename T>
void QuadricPeak(const Quadric& q, const T* z, double* ox, double* oy, double* value) {
  const double det = 4.0 * q.d * q.f - q.e * q.e;
  double x = 0.0, y = 0.0;
  bool ok = false;
  if (q.d < 0.0 && det > 0.0) {
    x = (q.c * q.e - 2.0 * q.b * q.f) / det;
    y = (q.b * q.e - 2.0 * q.c * q.d) / det;
    ok = std::fabs(x) <= 1.0 && std::fabs(y) <= 1.0;
  }
  if (!ok) {
    const double dx = static_cast<double>(z[3]) - 2.0 * z[4] + z[5];
    const double dy = static_cast<double>(z[1]) - 2.0 * z[4] + z[7];
    x = dx < 0.0 ? std::clamp(0.5 * (z[3] - z[5]) / dx, -1.0, 1.0) : 0.0;
    y = dy < 0.0 ? std::clamp(0.5 * (z[1] - z[7]) / dy, -1.0, 1.0) : 0.0;
  }
  *ox = x;
  *oy = y;
  *value = q.a + q.b * x + q.c * y + q.d * x * x + q.e * x * y + q.f * y * y;
}

// log z per sample; false unless every sample is positive.
bool LogSamples(const float* z, double* logz) {
  for (int i = 0; i < 9; ++i) {
    if (!(z[i] > 0.0f)) return false;
    logz[i] = std::log(static_cast<double>(z[i]));
  }
  return true;
}

}  // namespace

void ParaboloidPeak(const float* z, double* ox, double* oy, double* value) {
  QuadricPeak(FitQuadric(z), z, ox, oy, value);
}

bool GaussianPeak(const float* z, double* ox, double* oy, double* value) {
  double logz[9];
  if (!LogSamples(z, logz)) return false;
  double v = 0.0;
  QuadricPeak(FitQuadric(logz), logz, ox, oy, &v);
  *value = std::exp(v);
  return true;
}

PeakShape SampledPeak(const float* z, double spacing) {
  PeakShape s;
  double logz[9];
  const bool positive = LogSamples(z, logz);
  const double h2 = spacing * spacing;
  if (positive) {
    const Quadric q = FitQuadric(logz);
    double v = 0.0;
    QuadricPeak(q, logz, &s.x, &s.y, &v);
    s.value = std::exp(v);
    s.hxx = s.value * 2.0 * q.d / h2;
    s.hxy = s.value * q.e / h2;
    s.hyy = s.value * 2.0 * q.f / h2;
  } else {
    const Quadric q = FitQuadric(z);
    QuadricPeak(q, z, &s.x, &s.y, &s.value);
    s.hxx = 2.0 * q.d / h2;
    s.hxy = q.e / h2;
    s.hyy = 2.0 * q.f / h2;
  }
  s.x *= spacing;
  s.y *= spacing;
  return s;
}

void RunPhaseCorrelation(SpectralStages* stages, const SpectralInput& in, SpectralOutput* out) {
  const GlSpectralParams& p = in.params;
  const int n = p.num_pairs, w = p.width, h = p.height;
  // The surfaces' samples: every pixel, or every other one (decimate), sw x sh of them.
  const int dec = p.decimate, sw = gl_surface_width(&p), sh = gl_surface_height(&p);
  stages->Correlate(in, out);

  std::vector<float> stats;
  std::vector<int32_t> arg;
  stages->PeakRows(in, &stats, &arg);
  out->peaks.assign(n, SpectralPeak{});
  std::vector<int32_t> peak_xy(2 * static_cast<size_t>(n));  // the best sample per pair
  std::vector<float> best(n, -std::numeric_limits<float>::infinity());
  std::vector<double> sum(n, 0.0), sum2(n, 0.0);
  for (int b = 0; b < n; ++b) {
    for (int y = 0; y < sh; ++y) {
      const size_t r = static_cast<size_t>(b) * sh + y;
      const bool in_window = p.max_shift <= 0 || (std::min(y, sh - y) << dec) <= p.max_shift;
      if (in_window && stats[3 * r] > best[b]) {  // the first (lowest) row wins ties
        best[b] = stats[3 * r];
        peak_xy[2 * b] = arg[r];
        peak_xy[2 * b + 1] = y;
      }
      sum[b] += stats[3 * r + 1];
      sum2[b] += stats[3 * r + 2];
    }
  }

  const int radius = SidelobeSamples(in.sidelobe_radius, dec), side = 2 * radius + 1;
  std::vector<float> window;
  stages->GatherPeaks(in, peak_xy, radius, &window);
  if (out->keep_stages) {
    out->row_stats = stats;
    out->row_arg = arg;
    out->window = window;
    out->window_at = peak_xy;
    out->window_radius = radius;
  }
  std::vector<double> cx(n), cy(n);
  for (int b = 0; b < n; ++b) {
    SpectralPeak& pk = out->peaks[b];
    const float* win = window.data() + static_cast<size_t>(b) * side * side;
    double ws = 0.0, ws2 = 0.0;
    for (int i = 0; i < side * side; ++i) {
      ws += win[i];
      ws2 += static_cast<double>(win[i]) * win[i];
    }
    const double count = static_cast<double>(sw) * sh - side * side;
    const double mean = (sum[b] - ws) / count;
    const double var = (sum2[b] - ws2) / count - mean * mean;
    float z[9];
    for (int j = 0; j < 3; ++j)
      for (int i = 0; i < 3; ++i) z[3 * j + i] = win[(radius - 1 + j) * side + radius - 1 + i];
    if (dec || in.halved) {
      // Samples 2 px (of these images, or of the caller's) apart: the peak's height, shape and
      // the start of the sub-pixel step from the Gaussian through them (exact for the low-passed
      // peak, a sampled Gaussian).
      const double spacing = dec ? 2.0 : 1.0;
      const PeakShape shape = SampledPeak(z, spacing);
      pk.value = static_cast<float>(shape.value);
      pk.hxx = shape.hxx;
      pk.hxy = shape.hxy;
      pk.hyy = shape.hyy;
      cx[b] = spacing * peak_xy[2 * b] + shape.x;
      cy[b] = spacing * peak_xy[2 * b + 1] + shape.y;
      pk.sub_x = cx[b];
      pk.sub_y = cy[b];
      pk.sub_value = shape.value;
    } else {
      pk.x = peak_xy[2 * b];
      pk.y = peak_xy[2 * b + 1];
      pk.value = best[b];
      pk.hxx = static_cast<double>(z[3]) - 2.0 * z[4] + z[5];
      pk.hyy = static_cast<double>(z[1]) - 2.0 * z[4] + z[7];
      pk.hxy = 0.25 * (static_cast<double>(z[8]) - z[6] - z[2] + z[0]);
      double ox = 0.0, oy = 0.0, v = pk.value;
      if (in.subpixel != SubPixel::kNone) ParaboloidPeak(z, &ox, &oy, &v);
      pk.sub_x = pk.x + ox;
      pk.sub_y = pk.y + oy;
      pk.sub_value = v;
      // The upsampled DFT starts from the Gaussian through the 3 x 3 where it exists: within
      // 0.04 px of the interpolated peak on the FMT matches of the small run, where the
      // paraboloid is up to 0.05 px off.
      if (in.subpixel == SubPixel::kUpsampledDft) GaussianPeak(z, &ox, &oy, &v);
      cx[b] = pk.x + ox;
      cy[b] = pk.y + oy;
    }
    pk.psr = var > 0.0 ? (pk.value - mean) / std::sqrt(var) : 0.0;
  }
  // On decimated surfaces the integer peak is the pixel nearest the sub-pixel one.
  const auto nearest_pixels = [&] {
    if (!dec) return;
    for (SpectralPeak& pk : out->peaks) {
      pk.x = static_cast<int32_t>(std::lround(pk.sub_x)) & (w - 1);
      pk.y = static_cast<int32_t>(std::lround(pk.sub_y)) & (h - 1);
    }
  };
  if (in.subpixel != SubPixel::kUpsampledDft) return nearest_pixels();

  // Guizar-Sicairos et al. (2008): the DFT-interpolated surface on a grid around the start, and
  // a paraboloid through the samples around its maximum (at 0.05 px spacing the paraboloid's
  // vertex is within ~1e-5 px of the smooth peak's). One fine level normally; when a pair's
  // maximum falls on its border (a start farther off, a flat or sharp peak), the batch runs the
  // coarse level around the start and the fine one around its best sample.
  std::vector<float> samples;
  // One level around (cx, cy): moves them to the best sample (final: and the paraboloid there);
  // false if some pair's best sample lies on the grid's border.
  auto level = [&](int s, double spacing, bool final, std::vector<double>* lx,
                   std::vector<double>* ly) {
    UpsampleTables(in, *lx, *ly, s, spacing, &out->upsample_params, &out->upsample_kx,
                   &out->upsample_ky);
    stages->Upsample(out->upsample_params, out->upsample_kx, out->upsample_ky, &samples);
    const double mid = 0.5 * (s - 1);
    bool inside = true;
    for (int b = 0; b < n; ++b) {
      const float* g = samples.data() + static_cast<size_t>(b) * s * s;
      const int best = static_cast<int>(std::max_element(g, g + s * s) - g);
      const int bi = best % s, bj = best / s;
      const bool interior = bi > 0 && bj > 0 && bi < s - 1 && bj < s - 1;
      inside = inside && interior;
      double ox = 0.0, oy = 0.0, v = g[best];
      if (final && interior) {
        float z[9];
        for (int j = 0; j < 3; ++j)
          for (int i = 0; i < 3; ++i) z[3 * j + i] = g[(bj - 1 + j) * s + bi - 1 + i];
        ParaboloidPeak(z, &ox, &oy, &v);
      }
      (*lx)[b] += (bi - mid + ox) * spacing;
      (*ly)[b] += (bj - mid + oy) * spacing;
      out->peaks[b].sub_value = v;
    }
    return inside;
  };
  std::vector<double> fx = cx, fy = cy;
  if (!level(kUpsampleFineSamples, kUpsampleFineSpacing, true, &fx, &fy)) {
    fx = cx;
    fy = cy;
    level(kUpsampleCoarseSamples, kUpsampleCoarseSpacing, false, &fx, &fy);
    level(kUpsampleFineSamples, kUpsampleFineSpacing, true, &fx, &fy);
  }
  for (int b = 0; b < n; ++b) {
    out->peaks[b].sub_x = fx[b];
    out->peaks[b].sub_y = fy[b];
  }
  nearest_pixels();
  out->upsampled = samples;
}

PhaseCorrelation ToPhaseCorrelation(const SpectralPeak& peak, int width, int height) {
  auto wrap = [](double v, int n) {
    double r = std::fmod(v, n);
    if (r < 0) r += n;
    return r >= 0.5 * n ? r - n : r;
  };
  PhaseCorrelation c;
  c.dx = wrap(peak.sub_x, width);
  c.dy = wrap(peak.sub_y, height);
  c.peak_x = peak.x;
  c.peak_y = peak.y;
  c.peak = peak.sub_value;
  c.psr = peak.psr;
  c.hxx = peak.hxx;
  c.hxy = peak.hxy;
  c.hyy = peak.hyy;
  return c;
}

}  // namespace gridloc::internal
