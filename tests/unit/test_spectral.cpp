// Phase correlation and Fourier-Mellin registration on every backend (Rohde §III-B): the FFT
// against a double-precision DFT, recovery of imposed integer and sub-pixel shifts (also across
// the wrap-around of the circular correlation) and of rotations (also near 180°, where only the
// theta / theta + pi test tells them apart), SPOMF against POMF, batching, and bad input.
// The images are seeded random scenes of blobs and wall-like segments rendered analytically at
// the imposed pose, so a sub-pixel shift is a real one, not an interpolation.
#include <fftw3.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdio>
#include <cstdlib>
#include <random>

#include "fallback-cpu/cpu_kernels.hpp"
#include "gridloc/error.hpp"
#include "gridloc/spectral.hpp"
#include "host/spectral_prep.hpp"
#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

using Cd = std::complex<double>;

struct Blob {
  double x, y, amp, sigma;
};
struct Segment {
  double x0, y0, x1, y1, amp, sigma;
};
struct SyntheticScene {
  std::vector<Blob> blobs;
  std::vector<Segment> segments;
};

// 40 blobs and 14 segments of Gaussian profile (sigma in [min_sigma, max_sigma] pixels: below
// about 1 px the image aliases).
SyntheticScene RandomScene(uint32_t seed, int width, int height, double min_sigma = 0.7,
                           double max_sigma = 1.6) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(0.0, width), uy(0.0, height), amp(0.3, 1.0),
      sig(min_sigma, max_sigma), len(0.1, 0.4), ang(0.0, 2.0 * M_PI);
  SyntheticScene s;
  for (int i = 0; i < 40; ++i) s.blobs.push_back({ux(rng), uy(rng), amp(rng), sig(rng)});
  for (int i = 0; i < 14; ++i) {
    const double x = ux(rng), y = uy(rng), l = len(rng) * width, a = ang(rng);
    s.segments.push_back({x, y, x + l * std::cos(a), y + l * std::sin(a), amp(rng), sig(rng)});
  }
  return s;
}

double SceneValue(const SyntheticScene& s, double x, double y) {
  double v = 0.0;
  for (const Blob& b : s.blobs) {
    const double d2 = (x - b.x) * (x - b.x) + (y - b.y) * (y - b.y);
    if (d2 < 36.0 * b.sigma * b.sigma) v += b.amp * std::exp(-0.5 * d2 / (b.sigma * b.sigma));
  }
  for (const Segment& g : s.segments) {
    const double ex = g.x1 - g.x0, ey = g.y1 - g.y0;
    const double t =
        std::clamp(((x - g.x0) * ex + (y - g.y0) * ey) / (ex * ex + ey * ey), 0.0, 1.0);
    const double dx = x - g.x0 - t * ex, dy = y - g.y0 - t * ey;
    const double d2 = dx * dx + dy * dy;
    if (d2 < 36.0 * g.sigma * g.sigma) v += g.amp * std::exp(-0.5 * d2 / (g.sigma * g.sigma));
  }
  return v;
}

// The scene seen so that image(R(theta)(p - c) + c + (tx, ty)) = scene(p), c = (w/2, h/2).
Image Render(const SyntheticScene& s, int width, int height, double theta = 0.0, double tx = 0.0,
             double ty = 0.0) {
  Image img(width, height);
  const double c = std::cos(theta), sn = std::sin(theta), cx = width / 2, cy = height / 2;
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const double qx = x - cx - tx, qy = y - cy - ty;
      img.at(x, y) =
          static_cast<float>(SceneValue(s, c * qx + sn * qy + cx, -sn * qx + c * qy + cy));
    }
  }
  return img;
}

// The image shifted circularly by whole pixels: out(x, y) = in(x - dx, y - dy).
Image Roll(const Image& in, int dx, int dy) {
  Image out(in.width, in.height);
  for (int y = 0; y < in.height; ++y)
    for (int x = 0; x < in.width; ++x)
      out.at(((x + dx) % in.width + in.width) % in.width,
             ((y + dy) % in.height + in.height) % in.height) = in.at(x, y);
  return out;
}

// Separable 2D DFT in double of `images` complex width x height images (2 floats per value).
std::vector<Cd> ReferenceDft(const std::vector<float>& in, int width, int height, int images,
                             int sign) {
  std::vector<Cd> out(static_cast<size_t>(images) * width * height), tmp(out.size());
  std::vector<Cd> ex(width), ey(height);  // e^{sign 2 pi i j / n}
  for (int j = 0; j < width; ++j) ex[j] = std::polar(1.0, sign * 2.0 * M_PI * j / width);
  for (int j = 0; j < height; ++j) ey[j] = std::polar(1.0, sign * 2.0 * M_PI * j / height);
  for (int m = 0; m < images; ++m) {
    const size_t base = static_cast<size_t>(m) * width * height;
    for (int y = 0; y < height; ++y)
      for (int k = 0; k < width; ++k) {
        Cd acc = 0.0;
        for (int x = 0; x < width; ++x) {
          const size_t i = base + static_cast<size_t>(y) * width + x;
          acc += Cd(in[2 * i], in[2 * i + 1]) * ex[(static_cast<int64_t>(k) * x) % width];
        }
        tmp[base + static_cast<size_t>(y) * width + k] = acc;
      }
    for (int x = 0; x < width; ++x)
      for (int l = 0; l < height; ++l) {
        Cd acc = 0.0;
        for (int y = 0; y < height; ++y)
          acc += tmp[base + static_cast<size_t>(y) * width + x] *
                 ey[(static_cast<int64_t>(l) * y) % height];
        out[base + static_cast<size_t>(l) * width + x] = acc;
      }
  }
  return out;
}

// Largest |got - want| over the RMS of want.
double RelativeMaxError(const std::vector<float>& got, const std::vector<Cd>& want,
                        double scale = 1.0) {
  double rms = 0.0, err = 0.0;
  for (size_t i = 0; i < want.size(); ++i) {
    const Cd w = want[i] * scale;
    rms += std::norm(w);
    err = std::max(err, std::abs(Cd(got[2 * i], got[2 * i + 1]) - w));
  }
  return err / std::sqrt(rms / want.size());
}

class Spectral : public ::testing::TestWithParam<std::string> {
 protected:
  Engine engine_ = testing::MakeEngine(GetParam());
};

TEST_P(Spectral, FftMatchesADoublePrecisionDft) {
  for (auto [w, h] : {std::pair{16, 32}, std::pair{128, 64}}) {
    SCOPED_TRACE(std::to_string(w) + " x " + std::to_string(h));
    std::mt19937 rng(w + h);
    std::uniform_real_distribution<float> u(-1.0f, 1.0f);
    Image a(w, h), b(w, h);
    for (float& v : a.data) v = u(rng);
    for (float& v : b.data) v = u(rng);
    const internal::SpectralInput in = internal::PrepareSpectral(
        w, h, a.data.data(), 1, b.data.data(), 1, {internal::PairSpec{}}, {}, true, true);
    // On OpenCL both device FFTs: the default (VkFFT when built with it) and gridloc's own.
    std::vector<std::pair<std::string, internal::Backend*>> runs = {
        {GetParam(), &engine_.backend()}};
    std::unique_ptr<internal::Backend> stockham;
    if (GetParam() == "opencl") {
      setenv("GRIDLOC_FFT", "stockham", 1);
      stockham = testing::MakeBackend("opencl");
      unsetenv("GRIDLOC_FFT");
      runs.emplace_back("opencl stockham", stockham.get());
    }
    for (const auto& [name, backend] : runs) {
      internal::SpectralOutput out;
      out.keep_stages = true;
      backend->PhaseCorrelate(in, &out);
      const double fwd = RelativeMaxError(out.spectrum, ReferenceDft(out.packed, w, h, 1, -1));
      const double inv = RelativeMaxError(
          out.correlation, ReferenceDft(out.cross_power, w, h, 1, +1), 1.0 / (w * h));
      std::printf("%s FFT %d x %d: max error / rms forward %.2e, inverse %.2e\n", name.c_str(), w,
                  h, fwd, inv);
      EXPECT_LT(fwd, 2e-6) << name;
      EXPECT_LT(inv, 2e-6) << name;
    }
  }
}

// The CPU twin's FFT (FFTW's 1D DFTs over blocks of rows and of columns, one plan per pass,
// shape, direction, placement and alignment; the columns of 256 points and more planned
// patiently, FftwPlans::ColumnRigor): several images per call, in place and out of place, from
// arrays that are not 16-byte aligned, both directions with a scale, against the double-precision
// DFT (the measured plans may differ, so in place and out of place need not round alike).
TEST(SpectralTwin, FftOfEveryLayoutMatchesADoublePrecisionDft) {
  // Small planes one per thread; large ones (>= 2^16 values) also on all threads for the plane
  // left over; columns of 256 points.
  for (auto [w, h] : {std::pair{32, 8}, std::pair{512, 128}, std::pair{64, 256}}) {
    SCOPED_TRACE(std::to_string(w) + " x " + std::to_string(h));
    const int images = 3;
    const size_t n = 2 * static_cast<size_t>(w) * h * images;
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> u(-1.0f, 1.0f);
    std::vector<float> in(n);
    for (float& v : in) v = u(rng);
    for (int sign : {-1, +1}) {
      const float scale = sign > 0 ? 1.0f / (w * h) : 1.0f;
      const std::vector<Cd> want = ReferenceDft(in, w, h, images, sign);
      for (int offset : {0, 1}) {  // floats: 1 makes both arrays 4 mod 16 bytes
        SCOPED_TRACE("sign " + std::to_string(sign) + ", offset " + std::to_string(offset));
        std::vector<float> src(n + offset), dst(n + offset), same(n + offset);
        std::copy(in.begin(), in.end(), src.begin() + offset);
        std::copy(in.begin(), in.end(), same.begin() + offset);
        cpu::gl_fft_2d(w, h, images, sign, scale, src.data() + offset, dst.data() + offset);
        cpu::gl_fft_2d(w, h, images, sign, scale, same.data() + offset, same.data() + offset);
        const std::vector<float> out(dst.begin() + offset, dst.end());
        const std::vector<float> inplace(same.begin() + offset, same.end());
        EXPECT_LT(RelativeMaxError(out, want, scale), 2e-6) << "out of place";
        EXPECT_LT(RelativeMaxError(inplace, want, scale), 2e-6) << "in place";
        EXPECT_TRUE(std::equal(in.begin(), in.end(), src.begin() + offset))
            << "the input of an out-of-place FFT was changed";
        // Only the band's columns (0 .. band, w - band .. w - 1; an odd band puts the upper run
        // at an odd offset): those equal the 2D DFT's.
        for (int band : {1, w / 4 - 1}) {
          SCOPED_TRACE("band " + std::to_string(band));
          std::vector<float> z(n + offset);
          std::copy(in.begin(), in.end(), z.begin() + offset);
          cpu::gl_fft_2d_band(w, h, images, sign, band, z.data() + offset);
          std::vector<float> got;
          std::vector<Cd> ref_c;
          for (int m = 0; m < images; ++m)
            for (int y = 0; y < h; ++y)
              for (int x = 0; x < w; ++x) {
                if (x > band && x < w - band) continue;
                const size_t i = (static_cast<size_t>(m) * h + y) * w + x;
                got.insert(got.end(), {z[offset + 2 * i], z[offset + 2 * i + 1]});
                ref_c.push_back(want[i]);
              }
          EXPECT_LT(RelativeMaxError(got, ref_c, 1.0), 2e-6);
        }
      }
    }
  }
}

// The inverse whose last plane is Hermitian (gl_fft_2d_real): its real parts are the complex
// inverse's and its imaginary parts zero, where the columns beyond the band (|kx| > band) are
// zero as the low-pass leaves them: bands that end inside a block of columns, on a block's last
// column, just below width / 2, and none. The first plane is a general one (the complex DFT's).
TEST(SpectralTwin, RealInverseOfABandLimitedSpectrumIsTheComplexOnes) {
  for (auto [w, h] : {std::pair{256, 256}, std::pair{512, 128}}) {
    for (int band : {-1, 31, 123 * w / 256, w / 2 - 1}) {
      SCOPED_TRACE(std::to_string(w) + " x " + std::to_string(h) + ", band " +
                   std::to_string(band));
      const size_t plane = 2 * static_cast<size_t>(w) * h;
      std::mt19937 rng(11);
      std::uniform_real_distribution<float> u(-1.0f, 1.0f);
      std::vector<float> in(2 * plane, 0.0f);
      for (size_t i = 0; i < plane; ++i) in[i] = u(rng);
      for (size_t i = plane; i < 2 * plane; i += 2) in[i] = u(rng);  // a real image
      cpu::gl_fft_2d(w, h, 1, -1, 1.0f, in.data() + plane, in.data() + plane);
      if (band >= 0)
        for (int y = 0; y < h; ++y)
          for (int x = band + 1; x < w - band; ++x)
            for (int c = 0; c < 2; ++c) in[plane + 2 * (static_cast<size_t>(y) * w + x) + c] = 0;
      const float scale = 1.0f / (w * h);
      std::vector<float> want(2 * plane), got(2 * plane, 1.0f);
      cpu::gl_fft_2d(w, h, 2, +1, scale, in.data(), want.data());
      const std::vector<float> kept = in;
      cpu::gl_fft_2d_real(w, h, 2, band, scale, in.data(), got.data());
      EXPECT_EQ(in, kept) << "the input was changed";
      // The largest |got - want| over values i0, i0 + stride, ... < i1, relative to max |want|.
      const auto error = [&](size_t i0, size_t i1, size_t stride) {
        double err = 0.0, top = 0.0;
        for (size_t i = i0; i < i1; i += stride) {
          err = std::max(err, std::abs(static_cast<double>(got[i]) - want[i]));
          top = std::max(top, std::abs(static_cast<double>(want[i])));
        }
        return err / top;
      };
      EXPECT_LT(error(0, plane, 1), 1e-6) << "the general plane";
      EXPECT_LT(error(plane, 2 * plane, 2), 1e-6) << "the Hermitian plane's real parts";
      for (size_t i = plane + 1; i < 2 * plane; i += 2)
        ASSERT_EQ(got[i], 0.0f) << "an imaginary part at " << (i - plane) / 2;
    }
  }
}

// GRIDLOC_FFTW_RIGOR: FFTW_MEASURE by default. ctest runs this test again under `patient` (plans
// searched harder, into a wisdom file of their own: the same shift) and under a value it does
// not take (refused by name, with the values it takes, and no correlation): tests/CMakeLists.txt.
TEST(SpectralTwin, FftwRigorComesFromTheEnvironment) {
  const char* env = std::getenv("GRIDLOC_FFTW_RIGOR");
  const std::string rigor = env ? env : "";
  const int n = 128;
  const SyntheticScene scene = RandomScene(23, n, n);
  const Image ref = Render(scene, n, n), mov = Render(scene, n, n, 0.0, -5.3, 2.45);
  const Engine cpu = testing::MakeEngine("cpu");
  if (rigor == "bogus") {
    const std::string want =
        "GRIDLOC_FFTW_RIGOR is 'bogus': it takes estimate, measure, patient or exhaustive";
    try {
      cpu::gl_fftw_rigor();
      ADD_FAILURE() << "an unknown rigor was taken";
    } catch (const std::runtime_error& e) {
      EXPECT_EQ(e.what(), want);
    }
    EXPECT_THROW(PhaseCorrelate(cpu, ref, mov), std::runtime_error);
    return;
  }
  ASSERT_TRUE(rigor.empty() || rigor == "patient") << "run with an unexpected rigor: " << rigor;
  EXPECT_EQ(cpu::gl_fftw_rigor(), rigor.empty() ? unsigned{FFTW_MEASURE} : unsigned{FFTW_PATIENT});
  const PhaseCorrelation r = PhaseCorrelate(cpu, ref, mov);
  EXPECT_NEAR(r.dx, -5.3, 0.01);
  EXPECT_NEAR(r.dy, 2.45, 0.01);
}

TEST_P(Spectral, RecoversIntegerShiftsIncludingTheWrapAround) {
  const int w = 128, h = 64;
  const SyntheticScene scene = RandomScene(3, w, h);
  const Image ref = Render(scene, w, h);
  // Circular shifts without a window (which would not roll with the content): every one
  // recovered exactly, up to the edges of the representable range.
  PhaseCorrelationOptions circular;
  circular.apodize = false;
  for (auto [dx, dy] : {std::pair{0, 0}, std::pair{5, -3}, std::pair{-1, 1}, std::pair{63, -32},
                        std::pair{-64, 31}, std::pair{17, 20}}) {
    const PhaseCorrelation r = PhaseCorrelate(engine_, ref, Roll(ref, dx, dy), circular);
    SCOPED_TRACE("roll " + std::to_string(dx) + " " + std::to_string(dy));
    EXPECT_EQ(r.peak_x, (dx + w) % w);
    EXPECT_EQ(r.peak_y, (dy + h) % h);
    // A shift of half the size is as much -n/2 as n/2.
    EXPECT_NEAR(std::remainder(r.dx - dx, w), 0.0, 1e-3);
    EXPECT_NEAR(std::remainder(r.dy - dy, h), 0.0, 1e-3);
    EXPECT_GE(r.dx, -w / 2);
    EXPECT_LT(r.dx, w / 2);
    EXPECT_GT(r.peak, 0.99) << "identical content: SPOMF peak 1";
  }
  // Shifts of the scene itself: content leaves and enters the window (up to a quarter of the
  // width and a sixth of the height here), which limits the sub-pixel accuracy.
  for (auto [dx, dy] : {std::pair{7, 2}, std::pair{-12, -9}, std::pair{30, 11}}) {
    const PhaseCorrelation r = PhaseCorrelate(engine_, ref, Render(scene, w, h, 0.0, dx, dy));
    SCOPED_TRACE("scene " + std::to_string(dx) + " " + std::to_string(dy));
    EXPECT_EQ(r.peak_x, (dx + w) % w);
    EXPECT_EQ(r.peak_y, (dy + h) % h);
    EXPECT_NEAR(r.dx, dx, 0.2);
    EXPECT_NEAR(r.dy, dy, 0.2);
    EXPECT_GT(r.psr, 10.0);
  }
}

TEST_P(Spectral, RecoversSubPixelShiftsEvenAcrossTheWrapAround) {
  const int n = 128;
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> far(-8.0, 8.0), near(-0.6, 0.6);
  // Default (low-pass 0.05) with each peak locator, and plain SPOMF.
  PhaseCorrelationOptions up, para, none, plain;
  para.subpixel = SubPixel::kParaboloid;
  none.subpixel = SubPixel::kNone;
  plain.lowpass_sigma = 0.0;
  double err_up = 0.0, err_para = 0.0, err_none = 0.0, err_plain = 0.0;
  auto err = [](const PhaseCorrelation& r, double dx, double dy) {
    return std::max(std::fabs(r.dx - dx), std::fabs(r.dy - dy));
  };
  for (int t = 0; t < 8; ++t) {
    const SyntheticScene scene = RandomScene(100 + t, n, n, 1.2, 2.0);
    // Half the shifts are within a pixel of zero: the peak sits at index 0 or n - 1.
    const double dx = t % 2 ? near(rng) : far(rng), dy = t % 2 ? near(rng) : far(rng);
    const Image ref = Render(scene, n, n), mov = Render(scene, n, n, 0.0, dx, dy);
    err_up = std::max(err_up, err(PhaseCorrelate(engine_, ref, mov, up), dx, dy));
    err_para = std::max(err_para, err(PhaseCorrelate(engine_, ref, mov, para), dx, dy));
    const PhaseCorrelation q = PhaseCorrelate(engine_, ref, mov, none);
    err_none = std::max(err_none, err(q, dx, dy));
    EXPECT_EQ(q.dx, std::round(q.dx));
    err_plain = std::max(err_plain, err(PhaseCorrelate(engine_, ref, mov, plain), dx, dy));
  }
  std::printf(
      "%s sub-pixel shifts, worst error: upsampled DFT %.4f px, paraboloid %.4f px, "
      "integer %.4f px; plain SPOMF (no low-pass) upsampled %.4f px\n",
      GetParam().c_str(), err_up, err_para, err_none, err_plain);
  EXPECT_LT(err_up, 0.01);
  EXPECT_LT(err_para, 0.03);
  EXPECT_LE(err_none, 0.6);
}

// The upsampled DFT's peak is the maximum of the DFT-interpolated surface itself: that surface
// evaluated in double from the kept cross-power spectrum on a 0.005 px grid around the result.
// Four kinds of peak: the default low-pass (SPOMF), POMF with the FMT matcher's low-pass, no
// low-pass (a sharp peak), and the scene seen twice, 1.3 px apart (a skewed peak, where the
// Gaussian through the 3 x 3 pixels starts off by more than the fine level's +-0.175 px and the
// coarse level runs first; the test checks that one of the cases does this). At 64 px every
// surface has every pixel; at 128 px the default low-pass's is decimated (every other pixel).
TEST_P(Spectral, UpsampledPeakIsTheMaximumOfTheInterpolatedSurface) {
  double worst_start = 0.0;
  for (const int n : {64, 128}) {
    SCOPED_TRACE(n);
    const SyntheticScene scene = RandomScene(41, n, n, 1.0, 2.0);
    const Image ref = Render(scene, n, n), mov = Render(scene, n, n, 0.0, 3.37, -2.81);
    Image skewed = Render(scene, n, n, 0.0, -4.2, 1.6);
    const Image second = Render(scene, n, n, 0.0, -3.0, 1.96);
    for (size_t i = 0; i < skewed.data.size(); ++i) skewed.data[i] += 0.6f * second.data[i];
    PhaseCorrelationOptions spomf, pomf, sharp;
    pomf.cross_power = CrossPower::kPomf;
    pomf.lowpass_sigma = 0.1;
    sharp.lowpass_sigma = 0.0;
    for (auto [name, moving, o] :
         {std::tuple{"SPOMF", &mov, spomf}, std::tuple{"POMF", &mov, pomf},
          std::tuple{"no low-pass", &mov, sharp},
          std::tuple{"skewed", static_cast<const Image*>(&skewed), sharp}}) {
      SCOPED_TRACE(name);
      const internal::SpectralInput in = internal::PrepareSpectral(
          n, n, ref.data.data(), 1, moving->data.data(), 1, {internal::PairSpec{}}, o, true, true);
      internal::SpectralOutput out;
      out.keep_stages = true;
      engine_.backend().PhaseCorrelate(in, &out);
      const internal::SpectralPeak& pk = out.peaks[0];
      const int dec = in.params.decimate;
      EXPECT_EQ(dec, n == 128 && std::string(name) == "SPOMF" ? 1 : 0);
      // The kept cross power holds bin f at (f + m) % m of the m = n >> dec entries per side,
      // weighted by (m / n)^2 (so that the inverse FFT of its size gives the surface).
      const int m = n >> dec;
      // q(x, y) = Re sum over the band of Q e^{2 pi i (fx x + fy y) / n} / n^2 (real factors at
      // the Nyquist bins, as the kernels take them).
      const auto bins = [&](int band) {
        std::vector<int> k;
        for (int f = -std::min(band, n / 2 - 1); f <= std::min(band, n / 2 - 1); ++f)
          k.push_back(f);
        if (band >= n / 2) k.push_back(n / 2);
        return k;
      };
      const std::vector<int> kx = bins(in.params.band_x), ky = bins(in.params.band_y);
      const auto factor = [&](int f, double pos) {
        const double a = 2.0 * M_PI * f * pos / n;
        return 2 * f == n ? Cd(std::cos(a), 0.0) : std::polar(1.0, a);
      };
      const int steps = 50;
      const double h = 0.005;
      std::vector<std::vector<Cd>> t(2 * steps + 1, std::vector<Cd>(ky.size()));
      for (int i = 0; i <= 2 * steps; ++i) {
        const double x = pk.sub_x + (i - steps) * h;
        for (size_t l = 0; l < ky.size(); ++l) {
          const int row = (ky[l] + m) % m;
          for (int f : kx) {
            const size_t b = static_cast<size_t>(row) * m + (f + m) % m;
            t[i][l] += Cd(out.cross_power[2 * b], out.cross_power[2 * b + 1]) * factor(f, x);
          }
        }
      }
      double best = -1e300, bx = 0.0, by = 0.0;
      for (int j = 0; j <= 2 * steps; ++j) {
        const double y = pk.sub_y + (j - steps) * h;
        for (int i = 0; i <= 2 * steps; ++i) {
          Cd q = 0.0;
          for (size_t l = 0; l < ky.size(); ++l) q += t[i][l] * factor(ky[l], y);
          if (q.real() / (m * m) > best) {
            best = q.real() / (m * m);
            bx = pk.sub_x + (i - steps) * h;
            by = pk.sub_y + (j - steps) * h;
          }
        }
      }
      // Where the Gaussian through the 3 x 3 samples around the best one put the start.
      const int r = out.window_radius, side = 2 * r + 1;
      float z[9];
      for (int j = 0; j < 3; ++j)
        for (int i = 0; i < 3; ++i) z[3 * j + i] = out.window[(r - 1 + j) * side + r - 1 + i];
      const internal::PeakShape shape = internal::SampledPeak(z, 1 << dec);
      const double start = std::max(std::fabs((out.window_at[0] << dec) + shape.x - bx),
                                    std::fabs((out.window_at[1] << dec) + shape.y - by));
      worst_start = std::max(worst_start, start);
      std::printf(
          "%s %d px %s: upsampled peak (%.4f, %.4f), interpolated surface's maximum (%.4f, "
          "%.4f), heights %.6f / %.6f; start %.3f px off\n",
          GetParam().c_str(), n, name, pk.sub_x, pk.sub_y, bx, by, pk.sub_value, best, start);
      EXPECT_LT(std::fabs(pk.sub_x - bx), h) << "the maximum is on the grid's border: " << steps;
      EXPECT_LT(std::fabs(pk.sub_y - by), h);
      EXPECT_NEAR(pk.sub_value, best, 1e-4 * std::fabs(best));
      if (dec) {  // the integer peak: the pixel nearest the sub-pixel one
        EXPECT_EQ(pk.x, static_cast<int>(std::lround(bx)) & (n - 1));
        EXPECT_EQ(pk.y, static_cast<int>(std::lround(by)) & (n - 1));
      }
    }
  }
  EXPECT_GT(worst_start,
            internal::kUpsampleFineSpacing * 0.5 * (internal::kUpsampleFineSamples - 1))
      << "no case needed the coarse level";
}

TEST_P(Spectral, SpomfAndPomfBothFindTheShiftSpomfIsSharperOnCleanImages) {
  const int n = 128;
  const SyntheticScene scene = RandomScene(21, n, n);
  const Image ref = Render(scene, n, n), clean = Render(scene, n, n, 0.0, 9.25, -4.5);
  Image noisy = clean;
  std::mt19937 rng(5);
  std::normal_distribution<float> noise(0.0f, 0.15f);
  for (float& v : noisy.data) v += noise(rng);
  // Without the low-pass, as Rohde compares them: both peaks are correlation coefficients.
  PhaseCorrelationOptions spomf, pomf;
  spomf.lowpass_sigma = 0.0;
  pomf.lowpass_sigma = 0.0;
  pomf.cross_power = CrossPower::kPomf;
  for (const Image* mov : std::vector<const Image*>{&clean, &noisy}) {
    const char* what = mov == &clean ? "clean" : "noisy";
    SCOPED_TRACE(what);
    const PhaseCorrelation s = PhaseCorrelate(engine_, ref, *mov, spomf);
    const PhaseCorrelation p = PhaseCorrelate(engine_, ref, *mov, pomf);
    std::printf(
        "%s %s pair (no low-pass): SPOMF peak %.3f psr %.1f error %.3f px; POMF peak "
        "%.3f psr %.1f error %.3f px\n",
        GetParam().c_str(), what, s.peak, s.psr, std::hypot(s.dx - 9.25, s.dy + 4.5), p.peak, p.psr,
        std::hypot(p.dx - 9.25, p.dy + 4.5));
    EXPECT_NEAR(s.dx, 9.25, 0.15);
    EXPECT_NEAR(s.dy, -4.5, 0.15);
    EXPECT_NEAR(p.dx, 9.25, 0.15);
    EXPECT_NEAR(p.dy, -4.5, 0.15);
    EXPECT_GT(p.peak, 0.0);
    EXPECT_LE(p.peak, 1.0) << "POMF is scaled by rms|D|: a correlation coefficient";
    EXPECT_LE(s.peak, 1.0);
    if (mov == &clean) {
      EXPECT_GT(s.psr, p.psr) << "SPOMF has the sharper peak (Rohde §III-B)";
    }
    // With the default low-pass both are accurate.
    PhaseCorrelationOptions pomf_lp;
    pomf_lp.cross_power = CrossPower::kPomf;
    for (const PhaseCorrelation& r :
         {PhaseCorrelate(engine_, ref, *mov), PhaseCorrelate(engine_, ref, *mov, pomf_lp)}) {
      EXPECT_NEAR(r.dx, 9.25, 0.06);
      EXPECT_NEAR(r.dy, -4.5, 0.06);
    }
  }
}

// The integer peak, PSR and peak shape of `a` against `b`'s, the same surface sampled
// differently. The sidelobe of a near-perfect match (PSR of 100 and more) is the peak's own tail,
// which the samples weigh differently (the ring nearest the window holds twice the share of
// them); on a partial match the sidelobe is the images' own and both measure the same.
void ExpectSamePeak(const PhaseCorrelation& a, const PhaseCorrelation& b) {
  EXPECT_EQ(a.peak_x, b.peak_x);
  EXPECT_EQ(a.peak_y, b.peak_y);
  if (b.psr < 100.0)
    EXPECT_NEAR(a.psr, b.psr, 0.05 * b.psr);
  else
    EXPECT_GT(a.psr, 0.7 * b.psr);
  EXPECT_NEAR(a.hxx, b.hxx, 0.1 * std::fabs(b.hxx));
  EXPECT_NEAR(a.hyy, b.hyy, 0.1 * std::fabs(b.hyy));
  EXPECT_NEAR(a.hxy, b.hxy, 0.1 * std::fabs(b.hxx));
}

// A 256 px scene and its renders at four shifts (one through the wrap-around), on which two
// ways of sampling the same surface are compared.
struct ShiftedScenes {
  static constexpr int n = 256;
  std::vector<std::pair<double, double>> shifts = {
      {1.37, -2.61}, {-9.6, 7.25}, {0.4, 0.6}, {-126.7, 3.1}};
  SyntheticScene scene = RandomScene(12, n, n, 1.0, 2.0);
  Image ref;
  std::vector<Image> movs;

  ShiftedScenes() {
    ref = Render(scene, n, n);
    for (auto [dx, dy] : shifts) movs.push_back(Render(scene, n, n, 0.0, dx, dy));
  }

  // The batch under options `a` and under `b`, unbounded and with max_shift 12 (the wrap-around
  // shift left out, outside that window), each pair's results to check(k, a's, b's).
  template <typename Check>
  void Compare(const Engine& engine, PhaseCorrelationOptions a, PhaseCorrelationOptions b,
               Check check) const {
    for (const int max_shift : {0, 12}) {
      SCOPED_TRACE("max_shift " + std::to_string(max_shift));
      a.max_shift = b.max_shift = max_shift;
      std::vector<Image> moving = movs;
      if (max_shift > 0) moving.pop_back();
      const std::vector<PhaseCorrelation> ra = PhaseCorrelate(engine, ref, moving, a);
      const std::vector<PhaseCorrelation> rb = PhaseCorrelate(engine, ref, moving, b);
      for (size_t k = 0; k < moving.size(); ++k) {
        SCOPED_TRACE(k);
        check(k, ra[k], rb[k]);
      }
    }
  }
};

// The decimated surface (every other pixel, from a quarter-size inverse FFT of the band) gives
// the full surface's answer: the same sub-pixel shift and height (the upsampled DFT reads the
// same band), the same integer peak, and PSR and curvature close to the full surface's (measured
// on the samples, and by the Gaussian through them), on 256 px scenes, in a batch, with and
// without a bounded search, through the wrap-around.
TEST_P(Spectral, DecimatedSurfacesGiveTheFullSurfacesAnswer) {
  const ShiftedScenes scenes;
  const int n = scenes.n;
  const Image& ref = scenes.ref;
  PhaseCorrelationOptions dec, full;
  dec.decimate_images = false;  // (the images halved: HalvedImagesGiveTheFullSizeAnswer)
  full.decimate_surface = false;
  scenes.Compare(engine_, dec, full,
                 [&](size_t k, const PhaseCorrelation& a, const PhaseCorrelation& b) {
                   std::printf(
                       "%s decimated vs full, pair %zu: shift (%.5f, %.5f) vs (%.5f, %.5f), peak "
                       "%.5f vs %.5f, psr %.1f vs %.1f, hxx %.5f vs %.5f, hyy %.5f vs %.5f\n",
                       GetParam().c_str(), k, a.dx, a.dy, b.dx, b.dy, a.peak, b.peak, a.psr, b.psr,
                       a.hxx, b.hxx, a.hyy, b.hyy);
                   EXPECT_NEAR(a.dx, b.dx, 1e-3);
                   EXPECT_NEAR(a.dy, b.dy, 1e-3);
                   EXPECT_NEAR(a.peak, b.peak, 1e-3 * b.peak);
                   ExpectSamePeak(a, b);
                 });
  // It does decimate these, and not what it cannot.
  PhaseCorrelationOptions o;
  const auto decimates = [&](int w, int h, const PhaseCorrelationOptions& opt) {
    return internal::PrepareSpectral(w, h, ref.data.data(), 1, ref.data.data(), 1,
                                     {internal::PairSpec{}}, opt, true, true)
        .params.decimate;
  };
  EXPECT_EQ(decimates(n, n, o), 1);
  EXPECT_EQ(decimates(n, 64, o), 0) << "a 64 px side's band does not fit 32 bins";
  o.subpixel = SubPixel::kNone;
  EXPECT_EQ(decimates(n, n, o), 0) << "the integer peak needs every pixel";
  o = {};
  o.lowpass_sigma = 0.0;
  EXPECT_EQ(decimates(n, n, o), 0) << "no low-pass: not band-limited";
  o = {};
  o.decimate_surface = false;
  EXPECT_EQ(decimates(n, n, o), 0);
  o = {};
  o.lowpass_sigma = 0.1;  // the band, 0.48 cycles per pixel, needs every pixel
  EXPECT_EQ(decimates(n, n, o), 0);
  o.lowpass_cutoff = 0.24;  // cut below a quarter of the sampling rate
  EXPECT_EQ(decimates(n, n, o), 1);
  EXPECT_EQ(internal::PrepareSpectral(n, n, ref.data.data(), 1, ref.data.data(), 1,
                                      {internal::PairSpec{}}, o, true, true)
                .params.band_x,
            static_cast<int>(0.24 * n));
}

// Images halved before the transforms (PhaseCorrelationOptions::decimate_images: binomial
// low-pass, every other pixel) give the full-size images' answer on the same surface samples:
// shifts within 3e-3 px of it and no more than 2e-3 px farther from the truth, the same peak
// height (within 0.3 %), integer peak, peak shape (the Gaussian through the samples) and PSR, in
// a batch, with and without a bounded search, through the wrap-around, for SPOMF and for POMF
// (whose weights undo the filter's response and whose halves enter at a quarter of the full-size
// RMS; the partial match, which POMF misses without a bound at full size, left out); and where
// they may not be halved, the full-size answer itself.
TEST_P(Spectral, HalvedImagesGiveTheFullSizeAnswer) {
  const ShiftedScenes scenes;
  const int n = scenes.n;
  const SyntheticScene& scene = scenes.scene;
  const auto& shifts = scenes.shifts;
  for (const CrossPower cross_power : {CrossPower::kSpomf, CrossPower::kPomf}) {
    const char* name = cross_power == CrossPower::kSpomf ? "SPOMF" : "POMF";
    SCOPED_TRACE(name);
    PhaseCorrelationOptions halved, full;
    halved.cross_power = full.cross_power = cross_power;
    full.decimate_images = false;
    int compared = 0;
    scenes.Compare(
        engine_, halved, full, [&](size_t k, const PhaseCorrelation& a, const PhaseCorrelation& b) {
          const double tx = shifts[k].first, ty = shifts[k].second;
          // POMF without a shift bound misses the partial match at full size too (200 px off):
          // where a spurious peak lies is not the halving's to keep.
          if (std::hypot(b.dx - tx, b.dy - ty) > 1.0) {
            EXPECT_EQ(cross_power, CrossPower::kPomf) << "SPOMF finds every pair at full size";
            EXPECT_EQ(k, 3u) << "only the partial match is missed";
            return;
          }
          ++compared;
          std::printf(
              "%s %s halved vs full size, pair %zu: shift error (%.5f, %.5f) vs (%.5f, "
              "%.5f), peak %.5f vs %.5f, psr %.1f vs %.1f, hxx %.5f vs %.5f, hyy %.5f vs "
              "%.5f\n",
              GetParam().c_str(), name, k, a.dx - tx, a.dy - ty, b.dx - tx, b.dy - ty, a.peak,
              b.peak, a.psr, b.psr, a.hxx, b.hxx, a.hyy, b.hyy);
          EXPECT_NEAR(a.dx, b.dx, 3e-3);
          EXPECT_NEAR(a.dy, b.dy, 3e-3);
          EXPECT_LE(std::hypot(a.dx - tx, a.dy - ty), std::hypot(b.dx - tx, b.dy - ty) + 2e-3);
          EXPECT_NEAR(a.peak, b.peak, 3e-3 * b.peak);  // 0.18 % apart at the partial match
          ExpectSamePeak(a, b);  // (the sidelobe also holds what the halving folds in)
        });
    EXPECT_GE(compared, cross_power == CrossPower::kSpomf ? 7 : 6);
  }
  // Not halved: a shift bound of 1 px (no halved sample within it but the centre), a band
  // beyond a quarter of the sampling rate, halves smaller than the kernels take.
  const auto same_as_full_size = [&](PhaseCorrelationOptions o, int size) {
    const Image r = Render(scene, size, size), m = Render(scene, size, size, 0.0, 1.37, -0.61);
    const PhaseCorrelation x = PhaseCorrelate(engine_, r, m, o);
    o.decimate_images = false;
    const PhaseCorrelation y = PhaseCorrelate(engine_, r, m, o);
    return x.dx == y.dx && x.dy == y.dy && x.psr == y.psr;
  };
  PhaseCorrelationOptions o;
  EXPECT_FALSE(same_as_full_size(o, n)) << "the defaults halve 256 px images";
  o.cross_power = CrossPower::kPomf;
  EXPECT_FALSE(same_as_full_size(o, n)) << "POMF halves them too";
  o = {};
  o.max_shift = 1;
  EXPECT_TRUE(same_as_full_size(o, n));
  o = {};
  o.lowpass_sigma = 0.1;
  EXPECT_TRUE(same_as_full_size(o, n));
  EXPECT_TRUE(same_as_full_size({}, 16));
}

TEST_P(Spectral, ABatchGivesWhatSeparateCallsGive) {
  const int n = 64;
  const SyntheticScene scene = RandomScene(8, n, n);
  const Image ref = Render(scene, n, n);
  std::vector<Image> movs;
  for (int k = 0; k < 4; ++k) movs.push_back(Render(scene, n, n, 0.0, 3.3 * k - 4.0, 1.7 - k));
  // Without the low-pass the upsampled DFT's band holds the Nyquist bins, where two pairs that
  // share a plane would leak into each other unless their factors are real.
  PhaseCorrelationOptions no_lowpass;
  no_lowpass.lowpass_sigma = 0.0;
  for (const PhaseCorrelationOptions& o : {PhaseCorrelationOptions{}, no_lowpass}) {
    SCOPED_TRACE(o.lowpass_sigma > 0.0 ? "low-pass" : "no low-pass");
    const std::vector<PhaseCorrelation> batch = PhaseCorrelate(engine_, ref, movs, o);
    ASSERT_EQ(batch.size(), movs.size());
    for (size_t k = 0; k < movs.size(); ++k) {
      const PhaseCorrelation one = PhaseCorrelate(engine_, ref, movs[k], o);
      // A batch shares FFT planes among its images (two per plane, the reference once), so its
      // sums round differently from a call of its own: the upsampled DFT's finest level resolves
      // float noise of ~1e-4 px, well under the 1e-3 px parity bound.
      EXPECT_EQ(batch[k].peak_x, one.peak_x);
      EXPECT_EQ(batch[k].peak_y, one.peak_y);
      EXPECT_NEAR(batch[k].dx, one.dx, 1e-3);
      EXPECT_NEAR(batch[k].dy, one.dy, 1e-3);
      EXPECT_NEAR(batch[k].psr, one.psr, 1e-5 * one.psr);
      // The true shift (the low-pass is what brings the error under 0.05 px).
      EXPECT_NEAR(batch[k].dx, 3.3 * k - 4.0, o.lowpass_sigma > 0.0 ? 0.05 : 0.1);
    }
  }
}

TEST_P(Spectral, FourierMellinRecoversRotationsIncludingNear180Degrees) {
  const int n = 256;
  const SyntheticScene scene = RandomScene(31, n, n);
  const Image ref = Render(scene, n, n);
  double worst_rot = 0.0, worst_t = 0.0;
  for (auto [deg, tx, ty] :
       {std::tuple{12.3, 4.4, -2.7}, std::tuple{-37.0, -10.5, 6.25}, std::tuple{179.6, -3.3, 2.2},
        std::tuple{-178.8, 5.5, 0.0}, std::tuple{135.0, 0.0, -7.75}}) {
    const double th = deg * M_PI / 180.0;
    const Registration r = FmtRegister(engine_, ref, Render(scene, n, n, th, tx, ty));
    const double rot_err = std::fabs(std::remainder(r.rotation - th, 2.0 * M_PI)) * 180.0 / M_PI;
    const double t_err = std::hypot(r.dx - tx, r.dy - ty);
    SCOPED_TRACE("rotation " + std::to_string(deg));
    EXPECT_LT(rot_err, 0.1);
    EXPECT_LT(t_err, 0.15);
    EXPECT_GT(r.psr, 10.0);
    EXPECT_EQ(r.flipped, std::fabs(deg) > 90.0)
        << "the theta + pi candidate decides beyond 90 degrees";
    worst_rot = std::max(worst_rot, rot_err);
    worst_t = std::max(worst_t, t_err);
  }
  std::printf(
      "%s FMT on synthetic %dx%d scenes: worst rotation error %.4f deg, translation "
      "%.4f px\n",
      GetParam().c_str(), n, n, worst_rot, worst_t);
}

// A motion prior bounds the search: with two copies of the scene in the moving image, the
// stronger one 41 px away wins an unbounded search, the weaker one within max_shift a bounded
// one; a rotation known within max_rotation skips the polar step and is still recovered.
TEST_P(Spectral, BoundedSearchesStayInsideTheirWindow) {
  const int n = 128;
  const Image ref = Render(RandomScene(41, n, n), n, n);
  Image mov = Roll(ref, 40, 7);
  const Image near = Roll(ref, 3, -2);
  for (size_t i = 0; i < mov.data.size(); ++i) mov.data[i] += 0.5f * near.data[i];
  PhaseCorrelationOptions o;
  const PhaseCorrelation wide = PhaseCorrelate(engine_, ref, mov, o);
  EXPECT_NEAR(wide.dx, 40.0, 0.3);
  EXPECT_NEAR(wide.dy, 7.0, 0.3);
  o.max_shift = 8;
  const PhaseCorrelation bounded = PhaseCorrelate(engine_, ref, mov, o);
  // Within half a pixel: the stronger copy's peak skirt pulls the weaker one's sub-pixel peak.
  EXPECT_NEAR(bounded.dx, 3.0, 0.5);
  EXPECT_NEAR(bounded.dy, -2.0, 0.5);
  o.max_shift = -1;
  EXPECT_THROW(PhaseCorrelate(engine_, ref, mov, o), Error);

  const SyntheticScene scene = RandomScene(43, 256, 256);
  const double th = 0.6 * M_PI / 180.0;
  FmtOptions f;
  f.max_rotation = 1.0 * M_PI / 180.0;
  f.rotation_step = 0.25 * M_PI / 180.0;
  f.correlation.max_shift = 10;
  const Registration r =
      FmtRegister(engine_, Render(scene, 256, 256), Render(scene, 256, 256, th, 2.5, -1.25), f);
  EXPECT_NEAR(r.rotation, th, 0.03 * M_PI / 180.0);
  EXPECT_NEAR(r.dx, 2.5, 0.1);
  EXPECT_NEAR(r.dy, -1.25, 0.1);
  EXPECT_EQ(r.rotation_peak, 0.0) << "no polar step";
  EXPECT_LT(r.rotation_curvature, 0.0) << "the refinement's parabola opens downwards";
  EXPECT_LT(r.hxx, 0.0);
  EXPECT_LT(r.hyy, 0.0);
}

// FmtRegister with the moving image drawn at every rotation tried (here rendered from the scene
// itself) registers like the raster form: in a bounded window and by the polar step. A drawing
// function that is empty, or draws a non-finite pixel, is refused.
TEST_P(Spectral, DrawnRotationsRegisterLikeTheRaster) {
  const int n = 256;
  const SyntheticScene scene = RandomScene(43, n, n);
  const Image ref = Render(scene, n, n);
  for (const auto& [deg, tx, ty, bounded] :
       {std::tuple{0.6, 2.5, -1.25, true}, std::tuple{-12.3, -4.4, 2.7, false}}) {
    const double th = deg * M_PI / 180.0;
    // The moving image unrotated by r: the scene turned by th - r, shifted by R(-r) (tx, ty).
    const RotatedImageFn drawn = [&, th = th, tx = tx, ty = ty](double r, float* pixels) {
      const Image img = Render(scene, n, n, th - r, std::cos(r) * tx + std::sin(r) * ty,
                               -std::sin(r) * tx + std::cos(r) * ty);
      std::copy(img.data.begin(), img.data.end(), pixels);
    };
    FmtOptions f;
    if (bounded) {
      f.max_rotation = 1.0 * M_PI / 180.0;
      f.rotation_step = 0.25 * M_PI / 180.0;
      f.correlation.max_shift = 10;
    }
    const Registration d = FmtRegister(engine_, ref, drawn, f);
    const Registration r = FmtRegister(engine_, ref, Render(scene, n, n, th, tx, ty), f);
    SCOPED_TRACE("rotation " + std::to_string(deg));
    EXPECT_NEAR(d.rotation, th, 0.03 * M_PI / 180.0);
    EXPECT_NEAR(d.dx, tx, 0.1);
    EXPECT_NEAR(d.dy, ty, 0.1);
    EXPECT_NEAR(d.rotation, r.rotation, 0.03 * M_PI / 180.0);
    EXPECT_NEAR(d.dx, r.dx, 0.1);
    EXPECT_NEAR(d.dy, r.dy, 0.1);
    EXPECT_GT(d.psr, 10.0);
    EXPECT_EQ(d.rotation_peak == 0.0, bounded) << "the polar step runs unbounded only";
  }
  EXPECT_EQ(testing::ErrorCodeOf([&] { FmtRegister(engine_, ref, RotatedImageFn{}); }),
            ErrorCode::kInvalidArgument);
  const RotatedImageFn broken = [&](double, float* pixels) {
    std::copy(ref.data.begin(), ref.data.end(), pixels);
    pixels[17] = std::nanf("");
  };
  EXPECT_EQ(testing::ErrorCodeOf([&] { FmtRegister(engine_, ref, broken); }),
            ErrorCode::kInvalidArgument);
}

// FmtRegister with the moving image also drawn at half size (as MatchFmt draws a scan: DrawCloud
// on a lattice of twice the cell size, the splat widened by the halving's variance) registers
// like the full-size drawings that are halved: the same rotation, shift and peak (POMF's scale
// from the full-size energy). With a window the full-size images are drawn as before; an empty
// or non-finite half is refused.
TEST_P(Spectral, DrawnHalvesRegisterLikeHalvedFullSizeDrawings) {
  const int n = 256;
  const double res = 0.1, sigma = 0.7;
  // Walls (segments) and scattered points within 12 m of the sensor at the window's centre.
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  WeightedCloud cloud;
  for (int wall = 0; wall < 12; ++wall) {
    const double x0 = 11.0 * u(rng), y0 = 11.0 * u(rng), a = M_PI * u(rng),
                 len = 3.0 + 3.0 * u(rng);
    for (double t = 0.0; t < len; t += 0.03)
      cloud.points.push_back({static_cast<float>(x0 + t * std::cos(a)),
                              static_cast<float>(y0 + t * std::sin(a)), 0.0f, 1.0f});
  }
  for (int k = 0; k < 300; ++k)
    cloud.points.push_back({static_cast<float>(11.0 * u(rng)), static_cast<float>(11.0 * u(rng)),
                            0.0f, static_cast<float>(0.5 + 0.5 * u(rng))});
  cloud.points.erase(
      std::remove_if(cloud.points.begin(), cloud.points.end(),
                     [](const WeightedPoint& q) { return std::hypot(q.x, q.y) > 12.0; }),
      cloud.points.end());
  GridGeometry win;
  win.resolution = res;
  win.width = win.height = n;
  win.origin_x = win.origin_y = -0.5 * n * res;
  const double cx = win.origin_x + (n / 2 + 0.5) * res, cy = win.origin_y + (n / 2 + 0.5) * res;
  const Pose2 truth{cx + 0.137, cy - 0.211, 0.3 * M_PI / 180.0}, prediction{cx, cy, 0.0};
  const Image ref = ImageFromCloud(cloud, truth, win, sigma);
  GridGeometry half = win;
  half.resolution = 2.0 * res;
  half.width = half.height = n / 2;
  half.origin_x -= 0.5 * res;
  half.origin_y -= 0.5 * res;
  // The scan at the prediction turned by -theta about the centre pixel (MatchFmt's drawing).
  const auto turned = [&](double theta) {
    const double c = std::cos(theta), s = std::sin(theta);
    const double px = prediction.x - cx, py = prediction.y - cy;
    return Pose2{cx + c * px + s * py, cy - s * px + c * py, prediction.yaw - theta};
  };
  const RotatedImageFn full_size = [&](double theta, float* pixels) {
    DrawCloud(cloud, turned(theta), win, sigma, pixels);
  };
  const RotatedImageFn halved = [&](double theta, float* pixels) {
    DrawCloud(cloud, turned(theta), half, 0.5 * std::sqrt(sigma * sigma + kHalvedDrawVariance),
              pixels);
  };
  FmtOptions f;
  f.correlation.apodize = false;
  f.correlation.cross_power = CrossPower::kPomf;
  f.correlation.lowpass_sigma = 0.1;
  f.correlation.lowpass_cutoff = 0.24;
  f.correlation.max_shift = 15;
  f.max_rotation = 1.0 * M_PI / 180.0;
  f.rotation_step = 0.25 * M_PI / 180.0;
  for (const CrossPower cross_power : {CrossPower::kPomf, CrossPower::kSpomf}) {
    SCOPED_TRACE(cross_power == CrossPower::kPomf ? "POMF" : "SPOMF");
    f.correlation.cross_power = cross_power;
    const Registration a = FmtRegister(engine_, ref, full_size, halved, f);
    const Registration b = FmtRegister(engine_, ref, full_size, f);
    std::printf(
        "%s drawn halves vs halved drawings: rotation %.5f vs %.5f deg, shift (%.4f, %.4f) vs "
        "(%.4f, %.4f) px, peak %.5f vs %.5f, psr %.1f vs %.1f\n",
        GetParam().c_str(), a.rotation * 180.0 / M_PI, b.rotation * 180.0 / M_PI, a.dx, a.dy, b.dx,
        b.dy, a.peak, b.peak, a.psr, b.psr);
    EXPECT_NEAR(a.rotation, b.rotation, 0.005 * M_PI / 180.0);
    EXPECT_NEAR(a.dx, b.dx, 0.02);
    EXPECT_NEAR(a.dy, b.dy, 0.02);
    EXPECT_NEAR(a.peak, b.peak, 0.02 * b.peak);
    // (SPOMF's PSR is near 2 000, its sidelobe little more than what the two halvings fold in)
    EXPECT_NEAR(a.psr, b.psr, 0.15 * b.psr);
    // Both find the truth: the map A = P^ P^-1 turns by -0.3 deg about the centre.
    EXPECT_NEAR(a.rotation, -truth.yaw, 0.02 * M_PI / 180.0);
    EXPECT_GT(a.psr, 10.0);
  }
  // With a window the full-size drawings are halved as before: the same floats.
  FmtOptions windowed = f;
  windowed.correlation.apodize = true;
  const Registration a = FmtRegister(engine_, ref, full_size, halved, windowed);
  const Registration b = FmtRegister(engine_, ref, full_size, windowed);
  EXPECT_EQ(a.rotation, b.rotation);
  EXPECT_EQ(a.dx, b.dx);
  EXPECT_EQ(a.peak, b.peak);
  // Refused: no half drawing, an empty or a non-finite half.
  EXPECT_EQ(
      testing::ErrorCodeOf([&] { FmtRegister(engine_, ref, full_size, RotatedImageFn{}, f); }),
      ErrorCode::kInvalidArgument);
  const RotatedImageFn nothing = [](double, float*) {};
  const RotatedImageFn broken = [&](double theta, float* pixels) {
    halved(theta, pixels);
    pixels[17] = std::nanf("");
  };
  for (const CrossPower cross_power : {CrossPower::kPomf, CrossPower::kSpomf}) {
    f.correlation.cross_power = cross_power;
    EXPECT_EQ(testing::ErrorCodeOf([&] { FmtRegister(engine_, ref, full_size, nothing, f); }),
              ErrorCode::kInvalidArgument);
    EXPECT_EQ(testing::ErrorCodeOf([&] { FmtRegister(engine_, ref, full_size, broken, f); }),
              ErrorCode::kInvalidArgument);
  }
}

// The re-centred pass places its window from a pass on the images shrunk (2 x 2 means at 64 px,
// 4 x 4 at 256 px); images whose means vanish (content modulated by (-1)^(x + y) in constant
// 2 x 2 blocks) make that pass refuse them, and the full-size pass takes its place.
TEST_P(Spectral, ImagesThatVanishWhenShrunkAreCorrelatedAtFullSize) {
  for (const int n : {64, 256}) {
    SCOPED_TRACE(n);
    const Image smooth = Render(RandomScene(5, n, n), n, n);
    auto modulated = [&](int sx, int sy) {
      Image img(n, n);
      for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) {
          const int u = ((x - sx) % n + n) % n, v = ((y - sy) % n + n) % n;
          img.at(x, y) = smooth.at(u & ~1, v & ~1) * (((u + v) & 1) ? -1.0f : 1.0f);
        }
      return img;
    };
    const PhaseCorrelation r = PhaseCorrelate(engine_, modulated(0, 0), modulated(4, -6));
    EXPECT_NEAR(r.dx, 4.0, 0.05);
    EXPECT_NEAR(r.dy, -6.0, 0.05);
    EXPECT_GT(r.psr, 10.0);
  }
}

// SPOMF is blind to the images' scale: both scaled by 1e21 (the windowed pixels' squares, of
// which the spectral RMS is made, overflow a float) or by 1e-24 (they underflow one), the peak is
// where it was, and nothing is refused.
TEST_P(Spectral, ScalingBothImagesChangesNothing) {
  const int n = 128;
  const SyntheticScene scene = RandomScene(17, n, n);
  const Image ref = Render(scene, n, n), mov = Render(scene, n, n, 0.0, 3.4, -7.7);
  const PhaseCorrelation plain = PhaseCorrelate(engine_, ref, mov);
  EXPECT_NEAR(plain.dx, 3.4, 0.01);
  EXPECT_NEAR(plain.dy, -7.7, 0.01);
  for (const float scale : {1e21f, 1e-24f}) {
    Image a = ref, b = mov;
    for (float& v : a.data) v *= scale;
    for (float& v : b.data) v *= scale;
    const PhaseCorrelation r = PhaseCorrelate(engine_, a, b);
    EXPECT_NEAR(r.dx, plain.dx, 1e-4) << scale;
    EXPECT_NEAR(r.dy, plain.dy, 1e-4) << scale;
    EXPECT_NEAR(r.peak, plain.peak, 1e-4) << scale;
  }
}

TEST_P(Spectral, RefusesBadInputWithAClearMessage) {
  const Image ok = Render(RandomScene(1, 64, 64), 64, 64);
  auto message = [&](const Image& a, const Image& b, const PhaseCorrelationOptions& o = {}) {
    try {
      PhaseCorrelate(engine_, a, b, o);
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument) << e.what();
      return std::string(e.what());
    }
    ADD_FAILURE() << "no error";
    return std::string();
  };
  const Image odd(96, 64, 1.0f), tiny(4, 4, 1.0f), huge(4096, 8, 1.0f);
  EXPECT_NE(message(odd, odd).find("96 is not a power of two"), std::string::npos);
  EXPECT_NE(message(tiny, tiny).find("not a power of two in [8, 2048]"), std::string::npos);
  EXPECT_NE(message(huge, huge).find("4096"), std::string::npos);
  EXPECT_NE(message(ok, Image(32, 64, 1.0f)).find("differ in size"), std::string::npos);
  EXPECT_NE(message(Image(), ok).find("empty"), std::string::npos);
  Image nan = ok;
  nan.at(5, 7) = std::nanf("");
  EXPECT_NE(message(ok, nan).find("non-finite pixel at (5, 7)"), std::string::npos);
  Image inf = ok;
  inf.at(0, 0) = INFINITY;
  EXPECT_NE(message(inf, ok).find("non-finite"), std::string::npos);
  EXPECT_NE(message(ok, Image(64, 64, 0.0f)).find("zero everywhere"), std::string::npos);
  Image short_data = ok;
  short_data.data.pop_back();
  EXPECT_NE(message(ok, short_data).find("values for"), std::string::npos);
  PhaseCorrelationOptions bad;
  for (double epsilon : {-1.0, 1e-25}) {  // (the kernels guard its square: 1e-25 would be 0)
    bad.epsilon = epsilon;
    EXPECT_NE(message(ok, ok, bad).find("epsilon"), std::string::npos);
  }
  bad = {};
  bad.sidelobe_radius = 0;
  EXPECT_NE(message(ok, ok, bad).find("sidelobe_radius"), std::string::npos);
  for (double cutoff : {-0.1, static_cast<double>(NAN), static_cast<double>(INFINITY)}) {
    bad = {};
    bad.lowpass_cutoff = cutoff;
    EXPECT_NE(message(ok, ok, bad).find("lowpass_cutoff"), std::string::npos);
  }
  FmtOptions fo;
  fo.angles = 100;
  EXPECT_EQ(testing::ErrorCodeOf([&] { FmtRegister(engine_, ok, ok, fo); }),
            ErrorCode::kInvalidArgument);
  fo = {};
  fo.min_radius = 0.5;
  EXPECT_EQ(testing::ErrorCodeOf([&] { FmtRegister(engine_, ok, ok, fo); }),
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(testing::ErrorCodeOf([&] { FmtRegister(engine_, ok, nan); }),
            ErrorCode::kInvalidArgument);
}

TEST(SpectralImages, CloudSplatKeepsTheWeightAndItsCentroid) {
  WeightedCloud cloud;
  cloud.points = {
      {1.03f, 0.51f, 0.0f, 2.0f}, {-0.77f, 0.12f, 1.0f, 1.0f}, {0.0f, 0.0f, 0.0f, 0.0f}};
  const GridGeometry g = GridGeometry::Centered(0.0, 0.0, 3.2, 0.1);
  const Pose2 pose{0.2, -0.1, 0.3};
  double ex = 0.0, ey = 0.0;
  for (const WeightedPoint& q : cloud.points) {
    ex += q.w * (pose.x + std::cos(pose.yaw) * q.x - std::sin(pose.yaw) * q.y);
    ey += q.w * (pose.y + std::sin(pose.yaw) * q.x + std::cos(pose.yaw) * q.y);
  }
  // Bilinear (0) and Gaussian splats keep the weight and its centroid: exactly, and for a
  // Gaussian of 0.7 cells within 5e-4 cell (its truncation to 6 cells per axis, asymmetric about
  // the point, moves it by up to 3e-4 cell).
  for (const double sigma : {0.0, 0.7}) {
    const double tol = sigma > 0.0 ? 5e-4 * g.resolution : 1e-5;
    const Image img = ImageFromCloud(cloud, pose, g, sigma);
    double total = 0.0, mx = 0.0, my = 0.0;
    for (int y = 0; y < img.height; ++y)
      for (int x = 0; x < img.width; ++x) {
        total += img.at(x, y);
        mx += img.at(x, y) * (g.origin_x + (x + 0.5) * g.resolution);
        my += img.at(x, y) * (g.origin_y + (y + 0.5) * g.resolution);
      }
    EXPECT_NEAR(total, 3.0, 1e-5) << sigma;
    EXPECT_NEAR(mx / total, ex / 3.0, tol) << sigma;
    EXPECT_NEAR(my / total, ey / 3.0, tol) << sigma;
    // DrawCloud adds into what is there.
    Image twice = img;
    DrawCloud(cloud, pose, g, sigma, twice.data.data());
    for (size_t i = 0; i < img.data.size(); ++i) ASSERT_EQ(twice.data[i], 2.0f * img.data[i]);
  }
  // What a splat is for: the image of one point, at 0.24 cycles per cell, is the same up to its
  // phase wherever within a cell the point lies (the Gaussian's magnitude within 1.3 %, the
  // bilinear splat's within 27 %).
  const auto magnitude = [&](double sigma, double sub_cell) {
    WeightedCloud one;
    one.points = {{static_cast<float>(sub_cell * g.resolution), 0.0f, 0.0f, 1.0f}};
    const Image img = ImageFromCloud(one, Pose2{}, g, sigma);
    std::complex<double> sum = 0.0;
    for (int y = 0; y < img.height; ++y)
      for (int x = 0; x < img.width; ++x)
        sum += static_cast<double>(img.at(x, y)) * std::polar(1.0, -2.0 * M_PI * 0.24 * x);
    return std::abs(sum);
  };
  for (const auto& [sigma, spread] : {std::pair{0.0, 0.30}, std::pair{0.7, 0.014}}) {
    double lo = 1e9, hi = 0.0;
    for (double d = 0.0; d < 1.0; d += 0.05) {
      lo = std::min(lo, magnitude(sigma, d));
      hi = std::max(hi, magnitude(sigma, d));
    }
    EXPECT_LT((hi - lo) / hi, spread) << sigma;
    if (sigma == 0.0) {
      EXPECT_GT((hi - lo) / hi, 0.2) << "the bilinear splat's varies";
    }
  }
  WeightedCloud nan = cloud;
  nan.points[0].y = std::nanf("");
  EXPECT_THROW(ImageFromCloud(nan, pose, g), Error);
  EXPECT_THROW(ImageFromCloud(cloud, {std::nan(""), 0.0, 0.0}, g), Error);
  EXPECT_THROW(ImageFromCloud(cloud, pose, GridGeometry{}), Error);
  for (const double bad : {-0.1, 4.5, std::nan("")})
    EXPECT_EQ(testing::ErrorCodeOf([&] { ImageFromCloud(cloud, pose, g, bad); }),
              ErrorCode::kInvalidArgument)
        << bad;
  Grid grid(GridGeometry::Centered(0.0, 0.0, 1.6, 0.1));
  grid.value()[grid.CellIndex(0.35, -0.25)] = 77;
  const Image from_grid = ImageFromGrid(grid);
  EXPECT_EQ(from_grid.width, 32);
  EXPECT_EQ(from_grid.at(19, 13), 77.0f);
  EXPECT_THROW(ImageFromGrid(Grid{}), Error);
  grid.weight_q()[grid.CellIndex(-0.05, 0.45)] = static_cast<int64_t>(2.5 * Grid::kWeightScale);
  const Image weights = ImageFromGrid(grid, GridChannel::kWeight);
  EXPECT_EQ(weights.at(15, 20), 2.5f);
  EXPECT_EQ(weights.at(19, 13), 0.0f);
  grid.set_content(GridContent::kValues);
  EXPECT_THROW(ImageFromGrid(grid, GridChannel::kWeight), Error);
}

TEST(SpectralHost, ParaboloidFindsTheVertexOfAQuadratic) {
  for (auto [x0, y0, e] : {std::tuple{0.3, -0.2, 0.0}, std::tuple{-0.45, 0.1, 0.6}}) {
    float z[9];
    for (int j = -1; j <= 1; ++j)
      for (int i = -1; i <= 1; ++i)
        z[(j + 1) * 3 + i + 1] = static_cast<float>(2.0 - 1.5 * (i - x0) * (i - x0) -
                                                    e * (i - x0) * (j - y0) - (j - y0) * (j - y0));
    double ox, oy, v;
    internal::ParaboloidPeak(z, &ox, &oy, &v);
    EXPECT_NEAR(ox, x0, 1e-5);
    EXPECT_NEAR(oy, y0, 1e-5);
    EXPECT_NEAR(v, 2.0, 1e-5);
  }
}

TEST(SpectralHost, GaussianFindsTheVertexOfASampledGaussian) {
  for (auto [x0, y0, e] : {std::tuple{0.3, -0.2, 0.0}, std::tuple{-0.45, 0.8, 0.3}}) {
    float z[9];
    for (int j = -1; j <= 1; ++j)
      for (int i = -1; i <= 1; ++i)
        z[(j + 1) * 3 + i + 1] =
            static_cast<float>(0.7 * std::exp(-0.2 * (i - x0) * (i - x0) - e * (i - x0) * (j - y0) -
                                              0.3 * (j - y0) * (j - y0)));
    double ox, oy, v;
    ASSERT_TRUE(internal::GaussianPeak(z, &ox, &oy, &v));
    EXPECT_NEAR(ox, x0, 1e-5);
    EXPECT_NEAR(oy, y0, 1e-5);
    EXPECT_NEAR(v, 0.7, 1e-5);
    z[7] = 0.0f;  // no logarithm: refused, the outputs left alone
    ox = oy = v = 5.0;
    EXPECT_FALSE(internal::GaussianPeak(z, &ox, &oy, &v));
    EXPECT_EQ(ox, 5.0);
    EXPECT_EQ(v, 5.0);
  }
}

INSTANTIATE_TEST_SUITE_P(Backends, Spectral, ::testing::ValuesIn(testing::BackendKinds()),
                         [](const auto& info) { return info.param; });

}  // namespace
}  // namespace gridloc
