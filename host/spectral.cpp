// Spectral registration (include/gridloc/spectral.hpp; Rohde §III-B): images from grids and
// clouds, batched phase correlation on the engine's backend, and Fourier-Mellin registration
// (polar magnitude correlation for the rotation modulo pi, both candidates and a batched
// rotation refinement in one launch, then the translation).
#include "gridloc/spectral.hpp"

#include <algorithm>
#include <cmath>
#include <exception>
#include <limits>
#include <memory>
#include <string>

#include "gridloc/engine.hpp"
#include "gridloc/error.hpp"
#include "host/backend.hpp"
#include "host/spectral_prep.hpp"

namespace gridloc {
namespace {

void CheckImage(const Image& img, const char* what) {
  if (img.width <= 0 || img.height <= 0 || img.data.empty())
    throw Error(ErrorCode::kInvalidArgument,
                std::string("phase correlation: the ") + what + " image is empty");
  if (img.data.size() != static_cast<size_t>(img.width) * img.height)
    throw Error(ErrorCode::kInvalidArgument, std::string("phase correlation: the ") + what +
                                                 " image holds " + std::to_string(img.data.size()) +
                                                 " values for " + std::to_string(img.width) +
                                                 " x " + std::to_string(img.height) + " pixels");
}

void CheckSameSize(const Image& reference, const Image& moving) {
  CheckImage(reference, "reference");
  CheckImage(moving, "moving");
  if (reference.width != moving.width || reference.height != moving.height)
    throw Error(ErrorCode::kInvalidArgument,
                "phase correlation: the images differ in size (" + std::to_string(reference.width) +
                    " x " + std::to_string(reference.height) + " and " +
                    std::to_string(moving.width) + " x " + std::to_string(moving.height) + ")");
}

// How the moving images of a correlation on halves were made: at full size (none), halved by
// HalveImages (binomial), or drawn at half size with a Gaussian splat of variance
// kHalvedDrawVariance full-size px^2 more than the full-size drawing's (FmtRegister's drawn
// halves).
enum class Halving { kNone, kBinomial, kDrawn };

// Frequency weights over the n bins of halved images, divided by the response the halving gave
// the moving image, at f = k / (2 n) cycles per full-size pixel: HalveImages' cos^8(pi f) (at
// least 1 / 16 over the halves' bins), or the drawn halves' Gaussian exp(-2 pi^2 v f^2) of
// variance v = kHalvedDrawVariance (at least 1 / 10 over the bins of the default band, 0.24
// cycles): POMF keeps the moving image's magnitude, which the halving low-passed.
void UndoHalvingResponse(Halving halving, std::vector<float>* weights) {
  const int n = static_cast<int>(weights->size());
  for (int k = 0; k < n; ++k) {
    const double f = gl_signed_frequency(k, n) / (2.0 * n);
    double response = std::exp(-2.0 * M_PI * M_PI * kHalvedDrawVariance * f * f);
    if (halving == Halving::kBinomial) {
      const double c = std::cos(M_PI * f), c2 = c * c, c4 = c2 * c2;
      response = c4 * c4;
    }
    (*weights)[k] = static_cast<float>((*weights)[k] / response);
  }
}

// Runs the pairs over one reference and num_moving moving images on the engine's backend
// (scales: PrepareSpectral's; halving: how the images were halved, if they were,
// SpectralInput::halved).
std::vector<internal::SpectralPeak> Correlate(
    const Engine& engine, int width, int height, const float* reference, const float* moving,
    int num_moving, const std::vector<internal::PairSpec>& pairs,
    const PhaseCorrelationOptions& options, bool apodize_x, bool apodize_y,
    internal::SpectralScales* scales = nullptr, Halving halving = Halving::kNone) {
  internal::SpectralInput in =
      internal::PrepareSpectral(width, height, reference, 1, moving, num_moving, pairs, options,
                                apodize_x, apodize_y, scales);
  in.halved = halving != Halving::kNone;
  if (in.halved && options.cross_power == CrossPower::kPomf) {
    UndoHalvingResponse(halving, &in.lowpass_x);
    UndoHalvingResponse(halving, &in.lowpass_y);
  }
  internal::SpectralOutput out;
  engine.backend(Stage::kSpectral).PhaseCorrelate(in, &out);
  return out.peaks;
}

// The images f x f box-averaged: pixel (x, y) of the result is the mean of pixels f x .. f x +
// f - 1, f y .. f y + f - 1 (count images of width x height, both multiples of f). Each output
// row sums its f input rows first (a loop that vectorizes), then groups of f sums.
std::vector<float> ShrinkImages(const float* images, int count, int width, int height, int f) {
  const int w = width / f, h = height / f;
  const float mean = 1.0f / static_cast<float>(f * f);
  std::vector<float> out(static_cast<size_t>(count) * w * h);
  const int64_t rows = int64_t{count} * h;
#pragma omp parallel if (rows * width * f >= (int64_t{1} << 18))
  {
    std::vector<float> sum(width);
#pragma omp for schedule(guided)
    for (int64_t r = 0; r < rows; ++r) {
      const int m = static_cast<int>(r / h), y = static_cast<int>(r % h);
      const float* in =
          images + (static_cast<size_t>(m) * height + static_cast<size_t>(f) * y) * width;
      std::copy(in, in + width, sum.begin());
      for (int j = 1; j < f; ++j) {
        const float* row = in + static_cast<size_t>(j) * width;
        for (int x = 0; x < width; ++x) sum[x] += row[x];
      }
      float* __restrict o = out.data() + static_cast<size_t>(r) * w;
      const float* __restrict s = sum.data();
      if (f == 2) {  // (the loop below, which does not vectorize, took 4x as long)
        for (int x = 0; x < w; ++x) o[x] = mean * (s[2 * x] + s[2 * x + 1]);
        continue;
      }
      for (int x = 0; x < w; ++x) {
        float v = 0.0f;
        for (int i = 0; i < f; ++i) v += s[f * x + i];
        o[x] = mean * v;
      }
    }
  }
  return out;
}

// a b + c, fused where the target has a fast fused multiply-add (FP_FAST_FMAF: -march=native on
// x86-64 with FMA), else the product and the sum: loops of it vectorize either way.
inline float MulAdd(float a, float b, float c) {
#ifdef FP_FAST_FMAF
  return std::fma(a, b, c);
#else
  return a * b + c;
#endif
}

// The images low-passed by the binomial filter of 9 taps, [1 8 28 56 70 56 28 8 1] / 256, along
// each axis and sampled at every other pixel: pixel (x, y) of the result is the filter centred
// on pixel (2 x, 2 y), zero beyond the borders (count images of width x height, both even, image m
// at images[m]), the halves one after another in one array.
// Each output row filters its nine input rows into one, splits that row into its even and odd
// pixels, and filters those along x: loops over contiguous floats, which vectorize (the filter
// read with a stride of 2 ran scalar, in 1.8x the time). The taps by fused multiply-adds
// (MulAdd): two 512^2 images in 0.83-0.88 of the time on the 2-core Xeon VM (AVX-512), where the
// halving is a quarter of a 512^2 phase correlation on one thread. With `energies`, also each
// full-size image's sum of squared pixels (its spectral RMS squared without a window), from
// the rows it reads anyway: a pass over the image less (each row pair's sum in double, the
// pairs summed in order: the same on any number of threads).
std::unique_ptr<float[]> HalveImages(const float* const* images, int count, int width, int height,
                                     double* energies = nullptr) {
  const int w = width / 2, h = height / 2;
  constexpr float k0 = 1.0f / 256, k1 = 8.0f / 256, k2 = 28.0f / 256, k3 = 56.0f / 256,
                  k4 = 70.0f / 256;
  // (not zero-filled: every pixel is written; the fill was 6 % of the halving)
  std::unique_ptr<float[]> out(new float[static_cast<size_t>(count) * w * h]);
  const int64_t rows = int64_t{count} * h;
  std::vector<double> row_energy(energies ? rows : 0);
#pragma omp parallel if (rows * width >= (int64_t{1} << 17))
  {
    // The row filtered along y; its even and odd pixels, 2 zeros each side; a row of zeros.
    std::vector<float> column(width), phases(width + 8, 0.0f), zero(width, 0.0f);
#pragma omp for schedule(guided)
    for (int64_t r = 0; r < rows; ++r) {
      const int m = static_cast<int>(r / h), y = static_cast<int>(r % h);
      const float* image = images[m];
      const float* a[9];  // input rows 2 y - 4 .. 2 y + 4 (zeros beyond the borders)
      for (int t = 0; t < 9; ++t) {
        const int yy = 2 * y + t - 4;
        a[t] = yy >= 0 && yy < height ? image + static_cast<size_t>(yy) * width : zero.data();
      }
      if (energies) {  // input rows 2 y and 2 y + 1 (a[4], a[5]): each row of the image once
        double e = 0.0;
#pragma omp simd reduction(+ : e)
        for (int x = 0; x < width; ++x)
          e += static_cast<double>(a[4][x]) * a[4][x] + static_cast<double>(a[5][x]) * a[5][x];
        row_energy[r] = e;
      }
      float* __restrict v = column.data();
      for (int x = 0; x < width; ++x)
        v[x] = MulAdd(
            k0, a[0][x] + a[8][x],
            MulAdd(k1, a[1][x] + a[7][x],
                   MulAdd(k2, a[2][x] + a[6][x], MulAdd(k3, a[3][x] + a[5][x], k4 * a[4][x]))));
      float* __restrict e = phases.data();  // e[i + 2] = v[2 i]
      float* __restrict d = e + w + 4;      // d[i + 2] = v[2 i + 1]
      for (int i = 0; i < w; ++i) {
        e[i + 2] = v[2 * i];
        d[i + 2] = v[2 * i + 1];
      }
      // v[2 x + 2 j] = e[x + j + 2], v[2 x + 2 j + 1] = d[x + j + 2]
      float* __restrict o = out.get() + static_cast<size_t>(r) * w;
      for (int x = 0; x < w; ++x)
        o[x] = MulAdd(k0, e[x] + e[x + 4],
                      MulAdd(k1, d[x] + d[x + 3],
                             MulAdd(k2, e[x + 1] + e[x + 3],
                                    MulAdd(k3, d[x + 1] + d[x + 2], k4 * e[x + 2]))));
    }
  }
  if (energies)
    for (int m = 0; m < count; ++m) {
      double sum = 0.0;
      for (int y = 0; y < h; ++y) sum += row_energy[static_cast<size_t>(m) * h + y];
      energies[m] = sum;
    }
  return out;
}

// The moving images of a call at full size: one array of contiguous images, or a batch of
// Image, each where it lies, stacked into one array only when a pass reads them at full size
// (the halving does not: stacking a batch of eight was 7 % of its time at 512^2).
class FullSizeMoving {
 public:
  FullSizeMoving(const float* contiguous, int count, size_t plane)
      : contiguous_(contiguous), count_(count), plane_(plane) {}
  // Moving images drawn at half size only (DrawnHalves): no full-size images.
  FullSizeMoving(int count, size_t plane) : contiguous_(nullptr), count_(count), plane_(plane) {}
  explicit FullSizeMoving(const std::vector<Image>& images)
      : batch_(&images),
        contiguous_(images.size() == 1 ? images[0].data.data() : nullptr),
        count_(static_cast<int>(images.size())),
        plane_(images[0].data.size()) {}

  int count() const { return count_; }
  bool exists() const { return batch_ || contiguous_; }  // false for drawn halves only
  // Where each image lies (nullptr for each without full-size images).
  std::vector<const float*> Images() const {
    std::vector<const float*> at(count_, nullptr);
    for (int i = 0; i < count_ && exists(); ++i)
      at[i] = batch_ ? (*batch_)[i].data.data() : contiguous_ + plane_ * i;
    return at;
  }
  // All of them in one array (stacked on first use; not zero-filled first). Needs exists().
  const float* Contiguous() {
    if (!contiguous_) {
      stacked_.reset(new float[plane_ * count_]);
      for (int i = 0; i < count_; ++i)
        std::copy((*batch_)[i].data.begin(), (*batch_)[i].data.end(), stacked_.get() + plane_ * i);
      contiguous_ = stacked_.get();
    }
    return contiguous_;
  }

 private:
  const std::vector<Image>* batch_ = nullptr;
  const float* contiguous_;
  int count_;
  size_t plane_;
  std::unique_ptr<float[]> stacked_;
};

// The images of a batch halved by HalveImages in one array (the reference, then the moving
// images), where the correlation runs on them (Halves); or the moving ones drawn halved
// (DrawnHalves).
struct HalvedImages {
  std::unique_ptr<float[]> all;
  const float* reference = nullptr;
  const float* moving = nullptr;
  Halving moving_halving = Halving::kBinomial;
  // The full-size images' sums of squared pixels (HalveImages' energies): the reference's, then
  // the moving images'.
  std::vector<double> energies;
};

// Moving images drawn at half size (FmtRegister's drawn halves, Halving::kDrawn): `count`
// contiguous halves, where the correlation runs unwindowed on halves (Halves), and the
// estimated energies of their full-size images (for POMF); the full-size images do not exist.
struct DrawnHalves {
  const float* pixels = nullptr;
  const std::vector<double>* energies = nullptr;
};

// A reference's half (HalveImages) and its full-size energy, once per registration (the energy
// only where POMF's scales need it: NaN otherwise, which QuarterScales computes afresh).
struct HalvedReference {
  std::unique_ptr<float[]> pixels;
  double energy = std::numeric_limits<double>::quiet_NaN();
};

// Whether options.decimate_images halves width x height images (spectral.hpp): a surface
// decimated at full size, halves the kernels take, and a shift bound the halves can hold.
bool Halves(int width, int height, const PhaseCorrelationOptions& options) {
  return options.decimate_images && (options.max_shift == 0 || options.max_shift >= 2) &&
         width % 2 == 0 && height % 2 == 0 && internal::IsSpectralSize(width / 2) &&
         internal::IsSpectralSize(height / 2) && internal::SurfaceDecimates(width, height, options);
}

// The pairs and options of a correlation on images shrunk by f (or halved, f = 2): the moving
// windows' offsets over f, the low-pass in cycles per (f times as wide) pixel, the sidelobe
// radius over f (at least 1). The shift bound is the caller's: a bound for the window-placing
// pass, the samples within it for the answer.
std::vector<internal::PairSpec> ShrunkPairs(std::vector<internal::PairSpec> pairs, int f) {
  for (internal::PairSpec& p : pairs) {
    p.window_dx /= f;
    p.window_dy /= f;
  }
  return pairs;
}
PhaseCorrelationOptions ShrunkOptions(const PhaseCorrelationOptions& options, int f) {
  PhaseCorrelationOptions o = options;
  o.lowpass_sigma = f * options.lowpass_sigma;
  o.lowpass_cutoff = f * options.lowpass_cutoff;
  o.sidelobe_radius = std::max(1, options.sidelobe_radius / f);
  return o;
}

// The public results of a batch's peaks on width x height images, in pixels of images `scale`
// times as large (images shrunk or halved by scale): shifts times scale, curvatures over
// scale^2, and (scale > 1) the integer peak the pixel nearest the sub-pixel one.
std::vector<PhaseCorrelation> ToCorrelations(const std::vector<internal::SpectralPeak>& peaks,
                                             int width, int height, int scale = 1) {
  std::vector<PhaseCorrelation> out;
  const int full_w = width * scale, full_h = height * scale;
  for (const internal::SpectralPeak& peak : peaks) {
    PhaseCorrelation c = internal::ToPhaseCorrelation(peak, width, height);
    if (scale != 1) {
      c.dx *= scale;
      c.dy *= scale;
      const double s2 = static_cast<double>(scale) * scale;
      c.hxx /= s2;
      c.hxy /= s2;
      c.hyy /= s2;
      c.peak_x = static_cast<int>(std::lround(c.dx)) & (full_w - 1);
      c.peak_y = static_cast<int>(std::lround(c.dy)) & (full_h - 1);
    }
    out.push_back(c);
  }
  return out;
}

// A coarse estimate of the pairs' peaks, in full-size pixels, with the paraboloid peak, on the
// images shrunk by f (f x f means; the low-pass, shift bound, sidelobe and window offsets scaled
// to match): the largest f of 8 and 4 whose shrunk sides are still at least 64 (1/64 or 1/16 of
// the FFT work), else 2 where they are sides the kernels take, else at full size; and at full
// size where the shrunk images are refused (a non-finite pixel, nothing under the window: the
// full-size correlation says what is wrong with the images themselves, or works). With `halved`
// (the final pass's images, HalveImages), the shrunk images are those shrunk by f / 2 (or
// themselves): the full-size images are read once per call. The band is cut at 0.12 cycles per
// full-size pixel (2.4 sigma of the default low-pass; on the halves a quarter of their bins, so
// that the surface decimates), and at 0.48 / f where that is lower: just short of the shrunk
// images' Nyquist rate. This pass only places the window, which moves the answer by ~1e-4 px
// per 0.1 px: halved, with the whole band, it took 0.7 of a 512 x 512 call's 1.8 ms; on 128^2
// (f = 4) 0.3 ms of 1.8; on 64^2 (f = 8) 0.1-0.2 ms of 1.65-1.75 (bench/RESULTS.md).
std::vector<PhaseCorrelation> CorrelateCoarse(const Engine& engine, int width, int height,
                                              const float* reference, FullSizeMoving& moving,
                                              const std::vector<internal::PairSpec>& pairs,
                                              const PhaseCorrelationOptions& options,
                                              bool apodize_x, bool apodize_y,
                                              const HalvedImages* halved) {
  const auto shrinks = [&](int f) {
    return width % f == 0 && height % f == 0 && internal::IsSpectralSize(width / f) &&
           internal::IsSpectralSize(height / f) && (f < 4 || std::min(width, height) / f >= 64);
  };
  const int f = shrinks(8) ? 8 : shrinks(4) ? 4 : shrinks(2) ? 2 : 1;
  const double cutoff = std::min(0.12, 0.48 / f);
  PhaseCorrelationOptions coarse = options;
  coarse.subpixel = SubPixel::kParaboloid;
  coarse.lowpass_cutoff =
      options.lowpass_cutoff > 0.0 ? std::min(options.lowpass_cutoff, cutoff) : cutoff;
  const int num_moving = moving.count();
  if (f > 1 && internal::IsSpectralSize(width) && internal::IsSpectralSize(height)) {
    const int w = width / f, h = height / f;
    // From the halved images where there are some (the full-size ones read once).
    std::vector<float> ref_small, mov_small;
    if (!halved) {
      ref_small = ShrinkImages(reference, 1, width, height, f);
      mov_small = ShrinkImages(moving.Contiguous(), num_moving, width, height, f);
    } else if (f > 2) {
      ref_small = ShrinkImages(halved->reference, 1, width / 2, height / 2, f / 2);
      mov_small = ShrinkImages(halved->moving, num_moving, width / 2, height / 2, f / 2);
    }
    const float* ref_at = halved && f == 2 ? halved->reference : ref_small.data();
    const float* mov_at = halved && f == 2 ? halved->moving : mov_small.data();
    PhaseCorrelationOptions shrunk = ShrunkOptions(coarse, f);
    shrunk.max_shift = options.max_shift > 0 ? (options.max_shift + f - 1) / f + 1 : 0;
    try {
      return ToCorrelations(Correlate(engine, w, h, ref_at, mov_at, num_moving,
                                      ShrunkPairs(pairs, f), shrunk, apodize_x, apodize_y),
                            w, h, f);
    } catch (const Error& e) {
      if (e.code() != ErrorCode::kInvalidArgument || !moving.exists()) throw;
    }
  }
  return ToCorrelations(Correlate(engine, width, height, reference, moving.Contiguous(), num_moving,
                                  pairs, coarse, apodize_x, apodize_y),
                        width, height);
}

// A quarter of the spectral RMS of the pairs' full-size images: their halves' scales for POMF
// (CorrelateFinal). Kept in `scales` where given; without a window, from the halving's energies
// (a non-finite or zero one, and a window, by ImageSpectralRms, which says what is wrong; on
// the halves where there are no full-size images). Drawn halves (Halving::kDrawn) hold four
// times the values the halving gives, each point's whole weight on a quarter of the pixels:
// their spectra are the full-size images' over the band (times the Gaussian's response), so
// they enter at the full-size RMS itself.
internal::SpectralScales QuarterScales(int width, int height, const float* reference,
                                       const FullSizeMoving& moving, const HalvedImages& halved,
                                       const std::vector<internal::PairSpec>& pairs,
                                       const PhaseCorrelationOptions& options, bool apodize_x,
                                       bool apodize_y, internal::SpectralScales* scales) {
  internal::SpectralScales own;
  internal::SpectralScales& full = scales ? *scales : own;
  full.reference.resize(1, -1.0);
  full.moving.resize(moving.count(), -1.0);
  const bool unwindowed = !options.apodize || (!apodize_x && !apodize_y);
  const std::vector<const float*> images = moving.Images();
  const size_t half_plane = static_cast<size_t>(width / 2) * (height / 2);
  const double moving_share = halved.moving_halving == Halving::kDrawn ? 1.0 : 0.25;
  // (a drawn half's RMS is twice the full-size image's over the band)
  const auto rms = [&](double* kept, const float* image, const float* half, double energy,
                       const char* what) {
    if (*kept < 0.0)
      *kept = unwindowed && std::isfinite(energy) && energy > 0.0 ? std::sqrt(energy)
              : image ? internal::ImageSpectralRms(image, width, height, options, apodize_x,
                                                   apodize_y, what)
                      : 0.5 * internal::ImageSpectralRms(half, width / 2, height / 2, options,
                                                         apodize_x, apodize_y, what);
    return *kept;
  };
  internal::SpectralScales quarter{std::vector<double>(1, -1.0),
                                   std::vector<double>(moving.count(), -1.0)};
  for (const internal::PairSpec& s : pairs) {
    if (s.reference != 0 || s.moving < 0 || s.moving >= moving.count())
      continue;  // (refused later)
    quarter.reference[0] = 0.25 * rms(&full.reference[0], reference, halved.reference,
                                      halved.energies[0], "the reference image");
    quarter.moving[s.moving] =
        moving_share * rms(&full.moving[s.moving], images[s.moving],
                           halved.moving + half_plane * s.moving, halved.energies[1 + s.moving],
                           "the moving image");
  }
  return quarter;
}

// The pairs' answer: on `halved` where given (the low-pass, shift bound, sidelobe and window
// offsets scaled to match) unless the halves are refused, else at full size (which says what is
// wrong with the images themselves, or works; drawn halves have none: their refusal stands).
// (scales: the full-size images', PrepareSpectral's.)
std::vector<PhaseCorrelation> CorrelateFinal(const Engine& engine, int width, int height,
                                             const float* reference, FullSizeMoving& moving,
                                             const std::vector<internal::PairSpec>& pairs,
                                             const PhaseCorrelationOptions& options, bool apodize_x,
                                             bool apodize_y, const HalvedImages* halved,
                                             internal::SpectralScales* scales) {
  if (halved) {
    PhaseCorrelationOptions o = ShrunkOptions(options, 2);
    o.max_shift = options.max_shift / 2;  // the decimated surface's samples within it
    try {
      // POMF keeps the moving image's magnitude, and the halves' spectra are H(f) / 4 of the
      // full-size images' over the band (H the halving's response, undone in Correlate): so the
      // halves enter at a quarter of the full-size images' RMS, and the surface is the full-size
      // one, peak height included (the integrity test's quality). SPOMF keeps only the phase.
      internal::SpectralScales quarter;
      if (options.cross_power == CrossPower::kPomf)
        quarter = QuarterScales(width, height, reference, moving, *halved, pairs, options,
                                apodize_x, apodize_y, scales);
      return ToCorrelations(
          Correlate(engine, width / 2, height / 2, halved->reference, halved->moving,
                    moving.count(), ShrunkPairs(pairs, 2), o, apodize_x, apodize_y,
                    options.cross_power == CrossPower::kPomf ? &quarter : nullptr,
                    halved->moving_halving),
          width / 2, height / 2, 2);
    } catch (const Error& e) {
      if (e.code() != ErrorCode::kInvalidArgument || !moving.exists()) throw;
    }
  }
  return ToCorrelations(Correlate(engine, width, height, reference, moving.Contiguous(),
                                  moving.count(), pairs, options, apodize_x, apodize_y, scales),
                        width, height);
}

// Correlate, then (options.recentre_window, with a window) again with each pair's moving
// window centred on the first pass's shift. The first pass only places the window (one off by
// a tenth of a pixel moves the result by about 1e-4 px): CorrelateCoarse. Both passes run on the
// images halved once (HalveImages) where options.decimate_images halves them (Halves).
// (scales: the full-size pass's, PrepareSpectral's.)
// (kept_reference: the reference's half, kept across the calls on one reference, as
// FmtRegister's batches are; halved on the first call that halves. drawn: the moving images'
// halves, drawn, where the options halve: `moving` then has no full-size images.)
std::vector<PhaseCorrelation> CorrelateRecentred(
    const Engine& engine, int width, int height, const float* reference, FullSizeMoving moving,
    std::vector<internal::PairSpec> pairs, const PhaseCorrelationOptions& options, bool apodize_x,
    bool apodize_y, internal::SpectralScales* scales = nullptr,
    HalvedReference* kept_reference = nullptr, const DrawnHalves* drawn = nullptr) {
  HalvedImages halves;
  const bool halve = Halves(width, height, options);
  if (halve) {
    // (POMF's scales come from the full-size images: QuarterScales)
    const bool pomf = options.cross_power == CrossPower::kPomf;
    std::vector<const float*> images;
    if (!drawn) images = moving.Images();
    if (kept_reference && !kept_reference->pixels)
      kept_reference->pixels =
          HalveImages(&reference, 1, width, height, pomf ? &kept_reference->energy : nullptr);
    // (else in one pass over all of them: one parallel region, the rows shared across the
    // threads)
    const int moving_at = kept_reference ? 0 : 1;  // the first moving image's half in `all`
    if (!kept_reference) images.insert(images.begin(), reference);
    halves.energies.resize(pomf ? moving.count() + 1 : 0);
    if (!images.empty())
      halves.all = HalveImages(images.data(), static_cast<int>(images.size()), width, height,
                               pomf ? halves.energies.data() + 1 - moving_at : nullptr);
    const size_t half_plane = static_cast<size_t>(width / 2) * (height / 2);
    halves.reference = kept_reference ? kept_reference->pixels.get() : halves.all.get();
    halves.moving = drawn ? drawn->pixels : halves.all.get() + half_plane * moving_at;
    if (pomf && kept_reference) halves.energies[0] = kept_reference->energy;
    if (drawn) {
      halves.moving_halving = Halving::kDrawn;
      if (pomf)
        std::copy(drawn->energies->begin(), drawn->energies->end(), halves.energies.begin() + 1);
    }
  } else if (drawn) {
    throw Error(ErrorCode::kInvalidArgument,
                "phase correlation: drawn halves where the options do not halve");
  }
  const HalvedImages* halved = halve ? &halves : nullptr;
  if (options.recentre_window && options.apodize) {
    const std::vector<PhaseCorrelation> first = CorrelateCoarse(
        engine, width, height, reference, moving, pairs, options, apodize_x, apodize_y, halved);
    for (size_t i = 0; i < first.size(); ++i) {
      pairs[i].window_dx = apodize_x ? first[i].dx : 0.0;
      pairs[i].window_dy = apodize_y ? first[i].dy : 0.0;
    }
  }
  return CorrelateFinal(engine, width, height, reference, moving, pairs, options, apodize_x,
                        apodize_y, halved, scales);
}

double WrapAngle(double a) {
  a = std::remainder(a, 2.0 * M_PI);
  return a >= M_PI ? a - 2.0 * M_PI : a;
}

}  // namespace

Image::Image(int w, int h, float fill) : width(w), height(h) {
  if (w < 0 || h < 0) throw Error(ErrorCode::kInvalidArgument, "image: negative size");
  data.assign(static_cast<size_t>(w) * h, fill);
}

Image ImageFromGrid(const Grid& grid, GridChannel channel) {
  const GridGeometry& g = grid.geometry();
  if (g.cells() == 0 || static_cast<int64_t>(grid.value().size()) != g.cells())
    throw Error(ErrorCode::kInvalidArgument, "image from grid: empty grid");
  Image img(g.width, g.height);
  if (channel == GridChannel::kValue) {
    std::copy(grid.value().begin(), grid.value().end(), img.data.begin());
    return img;
  }
  if (grid.values_only())
    throw Error(ErrorCode::kInvalidArgument,
                "image from grid: the grid was read from a values-only map and has no weights");
  for (int64_t c = 0; c < g.cells(); ++c) img.data[c] = static_cast<float>(grid.WeightSum(c));
  return img;
}

namespace {

// The weights of a splat along one axis at position u (cells, 0 at the centre of cell 0): into
// w[0 .. taps - 1] for the cells first .. first + taps - 1; taps: 2 (bilinear, sigma 0) or
// 2 ceil(3 sigma) (a Gaussian of sigma cells, its weights normalized to sum 1, by the recurrence
// g(k + 1) = g(k) r(k), r(k + 1) = r(k) exp(-1 / sigma^2): two exponentials per axis).
struct Splat {
  explicit Splat(double sigma)
      : sigma(sigma),
        taps(sigma > 0.0 ? 2 * static_cast<int>(std::ceil(3.0 * sigma)) : 2),
        c(sigma > 0.0 ? 0.5 / (sigma * sigma) : 0.0),
        q(std::exp(-2.0 * c)) {}
  static constexpr int kMaxTaps = 24;  // sigma <= 4
  // Fills w and returns the first cell.
  int Weights(double u, double* w) const {
    const double fu = std::floor(u), d = u - fu;
    if (sigma <= 0.0) {
      w[0] = 1.0 - d;
      w[1] = d;
      return static_cast<int>(fu);
    }
    const int k0 = 1 - taps / 2;
    double g = std::exp(-c * (k0 - d) * (k0 - d)), r = std::exp(-c * (2.0 * (k0 - d) + 1.0));
    double sum = 0.0;
    for (int k = 0; k < taps; ++k, g *= r, r *= q) sum += w[k] = g;
    const double inv = 1.0 / sum;
    for (int k = 0; k < taps; ++k) w[k] *= inv;
    return static_cast<int>(fu) + k0;
  }
  double sigma;
  int taps;
  double c, q;
};

}  // namespace

void DrawCloud(const WeightedCloud& cloud, const Pose2& pose, const GridGeometry& geometry,
               double splat_sigma, float* pixels) {
  if (geometry.cells() == 0 || !(geometry.resolution > 0.0))
    throw Error(ErrorCode::kInvalidArgument, "image from cloud: empty geometry");
  if (!std::isfinite(pose.x) || !std::isfinite(pose.y) || !std::isfinite(pose.yaw))
    throw Error(ErrorCode::kInvalidArgument, "image from cloud: non-finite pose");
  if (!(splat_sigma >= 0.0 && splat_sigma <= 4.0))
    throw Error(ErrorCode::kInvalidArgument,
                "image from cloud: splat_sigma must be in [0, 4] cells");
  const Splat splat(splat_sigma);
  double wx[Splat::kMaxTaps], wy[Splat::kMaxTaps];
  const int width = geometry.width, height = geometry.height;
  const double c = std::cos(pose.yaw), s = std::sin(pose.yaw);
  for (size_t i = 0; i < cloud.points.size(); ++i) {
    const WeightedPoint& q = cloud.points[i];
    if (!std::isfinite(q.x) || !std::isfinite(q.y) || !std::isfinite(q.w))
      throw Error(ErrorCode::kInvalidInput,
                  "image from cloud: non-finite weighted point " + std::to_string(i));
    if (!(q.w > 0.0f)) continue;
    // Position in cells, relative to the centre of cell (0, 0).
    const double u = (pose.x + c * q.x - s * q.y - geometry.origin_x) / geometry.resolution - 0.5;
    const double v = (pose.y + s * q.x + c * q.y - geometry.origin_y) / geometry.resolution - 0.5;
    if (!(u > -splat.taps && v > -splat.taps && u < width + splat.taps && v < height + splat.taps))
      continue;  // no tap in the image (and no overflow converting to int)
    const int x0 = splat.Weights(u, wx), y0 = splat.Weights(v, wy);
    const int i_lo = std::max(0, -x0), i_hi = std::min(splat.taps, width - x0);
    for (int j = std::max(0, -y0); j < std::min(splat.taps, height - y0); ++j) {
      float* row = pixels + static_cast<size_t>(y0 + j) * width + x0;
      const double wj = q.w * wy[j];
      for (int k = i_lo; k < i_hi; ++k) row[k] += static_cast<float>(wj * wx[k]);
    }
  }
}

Image ImageFromCloud(const WeightedCloud& cloud, const Pose2& pose, const GridGeometry& geometry,
                     double splat_sigma) {
  Image img(geometry.width, geometry.height);
  DrawCloud(cloud, pose, geometry, splat_sigma, img.data.data());
  return img;
}

WeightedCloud PointsWithin(const WeightedCloud& cloud, double range_m) {
  WeightedCloud near;
  near.stamp = cloud.stamp;
  near.points.reserve(cloud.points.size());
  const double r2 = range_m * range_m;
  for (const WeightedPoint& p : cloud.points)
    if (p.w > 0.0f && static_cast<double>(p.x) * p.x + static_cast<double>(p.y) * p.y <= r2)
      near.points.push_back(p);
  return near;
}

std::vector<PhaseCorrelation> PhaseCorrelate(const Engine& engine, const Image& reference,
                                             const std::vector<Image>& moving,
                                             const PhaseCorrelationOptions& options) {
  if (moving.empty()) return {};
  for (const Image& m : moving) CheckSameSize(reference, m);
  std::vector<internal::PairSpec> pairs(moving.size());
  for (size_t i = 0; i < moving.size(); ++i) pairs[i].moving = static_cast<int>(i);
  return CorrelateRecentred(engine, reference.width, reference.height, reference.data.data(),
                            FullSizeMoving(moving), pairs, options, true, true);
}

PhaseCorrelation PhaseCorrelate(const Engine& engine, const Image& reference, const Image& moving,
                                const PhaseCorrelationOptions& options) {
  CheckSameSize(reference, moving);
  return CorrelateRecentred(engine, reference.width, reference.height, reference.data.data(),
                            FullSizeMoving(moving.data.data(), 1, moving.data.size()),
                            {internal::PairSpec{}}, options, true, true)[0];
}

namespace {

// The sum of the squares of n pixels, in double.
double Energy(const float* pixels, size_t n) {
  double e = 0.0;
#pragma omp simd reduction(+ : e)
  for (size_t i = 0; i < n; ++i) e += static_cast<double>(pixels[i]) * pixels[i];
  return e;
}

// The moving side of FmtRegister's correlations at a set of rotations: the one raster image,
// sampled rotated by each in the kernels (gl_spectral_pack), or an image drawn per rotation:
// at full size, or at half size (drawn_halved, where `halves`: the options halve, without a
// window).
class MovingImages {
 public:
  // width x height: the images' size.
  MovingImages(int width, int height, const Image* raster, const RotatedImageFn* drawn,
               const RotatedImageFn* drawn_halved, bool halves)
      : plane_(static_cast<size_t>(width) * height),
        raster_(raster),
        drawn_(drawn),
        halved_(halves && drawn && drawn_halved ? drawn_halved : nullptr) {}

  // Pairs (and, drawn, their images) for these rotations, the moving windows offset by (wdx,
  // wdy); every call replaces the last one's images.
  const std::vector<internal::PairSpec>& At(const std::vector<double>& rotations, double wdx = 0.0,
                                            double wdy = 0.0) {
    pairs_.clear();
    if (raster_ != nullptr) {
      for (const double a : rotations) pairs_.push_back({0, 0, true, a, wdx, wdy});
      return pairs_;
    }
    // Each image zeroed and drawn on its own thread (zeroed and drawn one after another, the
    // tiny run's fmt took 9 % longer than with the raster, on all threads 3 %); the first
    // error is rethrown. Drawn halves: their full-size energies are the halves' times the ratio
    // of the two at the first rotation drawn, the full-size image drawn once per registration as
    // one more task (the splat's share of the energy beyond the halves' band depends on the
    // scene, not on the rotation).
    const size_t plane = halved_ ? plane_ / 4 : plane_;
    float* stack = Stack(0, plane * rotations.size());
    const int count = static_cast<int>(rotations.size());
    const bool ratio = halved_ && !(energy_ratio_ >= 0.0);
    energies_.assign(halved_ ? count : 0, 0.0);
    double full_energy = 0.0;
    std::exception_ptr error;
#pragma omp parallel for schedule(dynamic) if (count + ratio > 1)
    for (int i = 0; i < count + ratio; ++i) {
      try {
        if (i == count) {
          float* full = Stack(1, plane_);  // (the thread's)
          std::fill(full, full + plane_, 0.0f);
          (*drawn_)(rotations[0], full);
          full_energy = Energy(full, plane_);
          continue;
        }
        float* pixels = stack + plane * i;
        std::fill(pixels, pixels + plane, 0.0f);
        (halved_ ? *halved_ : *drawn_)(rotations[i], pixels);
        if (halved_) energies_[i] = Energy(pixels, plane);
      } catch (...) {
#pragma omp critical(gridloc_drawn_error)
        if (!error) error = std::current_exception();
      }
    }
    if (error) std::rethrow_exception(error);
    if (ratio && energies_[0] > 0.0) energy_ratio_ = full_energy / energies_[0];
    for (double& e : energies_) e *= energy_ratio_;
    for (int i = 0; i < count; ++i) pairs_.push_back({0, i, false, 0.0, wdx, wdy});
    scales_.moving.clear();  // new images: their RMS anew (the reference's is kept)
    return pairs_;
  }
  // The moving images as CorrelateRecentred takes them: full-size ones, or only their drawn
  // halves (drawn_halves()).
  FullSizeMoving full_size() const {
    if (halved_) return FullSizeMoving(count(), plane_);
    return FullSizeMoving(raster_ ? raster_->data.data() : Stack(0, 0), count(), plane_);
  }
  const DrawnHalves* drawn_halves() {
    if (!halved_) return nullptr;
    halves_ = {Stack(0, 0), &energies_};
    return &halves_;
  }
  int count() const { return raster_ ? 1 : static_cast<int>(pairs_.size()); }
  // The images' spectral RMS: the reference's and the raster's computed once for all the
  // full-size correlations.
  internal::SpectralScales* scales() { return &scales_; }

 private:
  size_t plane_;
  const Image* raster_;
  const RotatedImageFn* drawn_;
  const RotatedImageFn* halved_;
  // Drawn halves: their full-size energies, and the ratio of the full-size energy to the half's
  // (NaN until the first image is drawn).
  std::vector<double> energies_;
  double energy_ratio_ = std::numeric_limits<double>::quiet_NaN();
  DrawnHalves halves_;
  // The drawn images (slot 0) and a scratch image (slot 1): grow-only buffers of the thread's,
  // not zero-filled (At zeroes each image it draws), of at least n floats. A fresh vector per
  // call (9 MB at 512^2) was 4-5 % of the fmt localizer's time in its zero fill and copies.
  static float* Stack(int slot, size_t n) {
    static thread_local std::unique_ptr<float[]> buffer[2];
    static thread_local size_t size[2] = {0, 0};
    if (size[slot] < n) {
      buffer[slot].reset(new float[n]);
      size[slot] = n;
    }
    return buffer[slot].get();
  }

  std::vector<internal::PairSpec> pairs_;
  internal::SpectralScales scales_;
};

// FmtRegister on `raster` (sampled rotated) or on images `drawn` per rotation (`drawn_halved`
// where given and the correlations halve).
Registration Register(const Engine& engine, const Image& reference, const Image* raster,
                      const RotatedImageFn* drawn, const RotatedImageFn* drawn_halved,
                      const FmtOptions& options) {
  const int w = reference.width, h = reference.height;
  const int angles = options.angles > 0 ? options.angles : std::max(w, h);
  const int radii = options.radii > 0 ? options.radii : std::min(w, h) / 2;
  if (options.refine_steps < 0 || !(options.refine_step >= 0.0))
    throw Error(ErrorCode::kInvalidArgument, "fmt: refine_steps and refine_step must be >= 0");
  if (!(options.max_rotation >= 0.0 && options.max_rotation <= M_PI) ||
      !(options.rotation_step >= 0.0))
    throw Error(ErrorCode::kInvalidArgument,
                "fmt: max_rotation must be in [0, pi], rotation_step >= 0");
  const PhaseCorrelationOptions& co = options.correlation;
  const float* ref = reference.data.data();
  MovingImages moving(w, h, raster, drawn, drawn_halved, Halves(w, h, co) && !co.apodize);
  HalvedReference reference_half;  // (the same for every correlation below)
  // Pairs over the moving images (drawn by moving.At, which the caller runs first), halved
  // where the options halve (CorrelateRecentred). The batches run in one pass each (`batch`:
  // their windows where the pairs put them); the final translation re-centres its window.
  const auto correlate = [&](const std::vector<internal::PairSpec>& pairs,
                             const PhaseCorrelationOptions& o) {
    return CorrelateRecentred(engine, w, h, ref, moving.full_size(), pairs, o, true, true,
                              moving.scales(), &reference_half, moving.drawn_halves());
  };
  PhaseCorrelationOptions batch = co;
  batch.recentre_window = false;

  double theta = 0.0;
  bool flipped = false;
  PhaseCorrelation t;
  Registration r;
  double angle_step = M_PI / angles;
  if (options.max_rotation > 0.0) {
    // The rotation is known within +-max_rotation: a batch of rotations across it, the best
    // translation peak wins.
    const double step =
        options.rotation_step > 0.0 ? options.rotation_step : options.max_rotation / 3.0;
    const int k_max = static_cast<int>(std::ceil(options.max_rotation / step - 1e-9));
    std::vector<double> rotations;
    for (int k = -k_max; k <= k_max; ++k) rotations.push_back(k * step);
    PhaseCorrelationOptions coarse = batch;  // only the best of the batch matters here
    if (coarse.subpixel == SubPixel::kUpsampledDft) coarse.subpixel = SubPixel::kParaboloid;
    const std::vector<PhaseCorrelation> tried = correlate(moving.At(rotations), coarse);
    size_t best = 0;
    for (size_t i = 1; i < tried.size(); ++i)
      if (tried[i].peak > tried[best].peak) best = i;
    theta = rotations[best];
    t = tried[best];
    angle_step = step;
  } else {
    // Rotation modulo pi: the polar magnitude spectra, correlated along the angle (rows,
    // periodic: no window) and the radius (columns, apodized).
    Image drawn_at_zero;
    if (!raster) {
      drawn_at_zero = Image(w, h);
      (*drawn)(0.0, drawn_at_zero.data.data());
    }
    const Image& unrotated = raster ? *raster : drawn_at_zero;
    const internal::SpectralInput spectra =
        internal::PrepareSpectral(w, h, ref, 1, unrotated.data.data(), 1, {internal::PairSpec{}},
                                  co, true, true, moving.scales());
    const internal::PolarRequest request =
        internal::PreparePolar(spectra, angles, radii, options.min_radius);
    internal::PolarOutput polar;
    engine.backend(Stage::kSpectral).PolarSpectra(spectra, request, &polar);
    const size_t polar_plane = static_cast<size_t>(angles) * radii;
    PhaseCorrelationOptions polar_co = co;  // any rotation; max_shift bounds the translation
    polar_co.max_shift = 0;
    const PhaseCorrelation rot = internal::ToPhaseCorrelation(
        Correlate(engine, radii, angles, polar.polar.data(), polar.polar.data() + polar_plane, 1,
                  {internal::PairSpec{}}, polar_co, true, false)[0],
        radii, angles);
    r.rotation_peak = rot.peak;
    r.rotation_psr = rot.psr;
    const double theta0 = rot.dy * angle_step;

    // theta0 or theta0 + pi: the moving image unrotated by each, against the reference; the
    // higher peak wins.
    const std::vector<PhaseCorrelation> branches =
        correlate(moving.At({theta0, theta0 + M_PI}), batch);
    flipped = branches[1].peak > branches[0].peak;
    theta = theta0 + (flipped ? M_PI : 0.0);
    t = branches[flipped ? 1 : 0];
  }

  // Refinement: 2 K + 1 rotations around theta in one batch, the moving window centred on the
  // translation found; the vertex of the least-squares parabola through all their peak heights
  // (the heights of a grid's peak are noisy: three points follow the noise), else the highest.
  const int k_steps = options.refine_steps;
  double rotation_curvature = 0.0;
  if (k_steps > 0) {
    const double step = options.refine_step > 0.0 ? options.refine_step : angle_step / 4.0;
    std::vector<double> rotations;
    for (int k = -k_steps; k <= k_steps; ++k) rotations.push_back(theta + k * step);
    const std::vector<PhaseCorrelation> tried = correlate(moving.At(rotations, t.dx, t.dy), batch);
    // v(k) = a + b k + c k^2 over k = -K..K: sum k = sum k^3 = 0 decouples b.
    double s0 = 0, s2 = 0, s4 = 0, sv = 0, skv = 0, sk2v = 0;
    size_t best = 0;
    for (int k = -k_steps; k <= k_steps; ++k) {
      const double v = tried[k + k_steps].peak;
      s0 += 1;
      s2 += k * k;
      s4 += static_cast<double>(k) * k * k * k;
      sv += v;
      skv += k * v;
      sk2v += k * k * v;
      if (v > tried[best].peak) best = k + k_steps;
    }
    const double b = skv / s2;
    const double c = (s0 * sk2v - s2 * sv) / (s0 * s4 - s2 * s2);
    rotation_curvature = 2.0 * c / (step * step);
    theta += (c < 0.0 ? std::clamp(-0.5 * b / c, -1.0 * k_steps, 1.0 * k_steps)
                      : static_cast<double>(best) - k_steps) *
             step;
  }
  // The translation of the moving image unrotated by theta (window centred on the estimate).
  t = correlate(moving.At({theta}, t.dx, t.dy), co)[0];

  r.rotation = WrapAngle(theta);
  const double c = std::cos(theta), s = std::sin(theta);
  r.dx = c * t.dx - s * t.dy;
  r.dy = s * t.dx + c * t.dy;
  r.peak = t.peak;
  r.psr = t.psr;
  r.flipped = flipped;
  r.hxx = t.hxx;
  r.hxy = t.hxy;
  r.hyy = t.hyy;
  r.rotation_curvature = rotation_curvature;
  return r;
}

}  // namespace

Registration FmtRegister(const Engine& engine, const Image& reference, const Image& moving,
                         const FmtOptions& options) {
  CheckSameSize(reference, moving);
  return Register(engine, reference, &moving, nullptr, nullptr, options);
}

Registration FmtRegister(const Engine& engine, const Image& reference, const RotatedImageFn& moving,
                         const FmtOptions& options) {
  CheckImage(reference, "reference");
  if (!moving) throw Error(ErrorCode::kInvalidArgument, "fmt: no moving image to draw");
  return Register(engine, reference, nullptr, &moving, nullptr, options);
}

Registration FmtRegister(const Engine& engine, const Image& reference, const RotatedImageFn& moving,
                         const RotatedImageFn& moving_halved, const FmtOptions& options) {
  CheckImage(reference, "reference");
  if (!moving || !moving_halved)
    throw Error(ErrorCode::kInvalidArgument, "fmt: no moving image to draw");
  return Register(engine, reference, nullptr, &moving, &moving_halved, options);
}

}  // namespace gridloc
