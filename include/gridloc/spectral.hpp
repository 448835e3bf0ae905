// Spectral registration of float images (Rohde §III-B): phase correlation with the SPOMF or POMF
// cross-power spectrum (Rohde eqs. 2-3) and a sub-pixel peak, and Fourier-Mellin registration
// (rotation from the phase correlation of polar magnitude spectra, Reddy & Chatterji 1996, then
// translation). Grids become images with ImageFromGrid or ImageFromCloud.
#pragma once

#include <functional>
#include <vector>

#include "gridloc/dataset.hpp"
#include "gridloc/grid.hpp"
#include "gridloc/types.hpp"

namespace gridloc {

class Engine;

// A float image, row-major (x fastest). Pixel (x, y) is the cell (x, y) of the grid it came from
// (row 0 at the grid's origin, y up). Pixel centres are at integer coordinates.
struct Image {
  int width = 0;
  int height = 0;
  std::vector<float> data;  // width * height values

  Image() = default;
  Image(int w, int h, float fill = 0.0f);
  float& at(int x, int y) { return data[static_cast<size_t>(y) * width + x]; }
  float at(int x, int y) const { return data[static_cast<size_t>(y) * width + x]; }
};

// What ImageFromGrid reads from each cell.
enum class GridChannel {
  kValue,   // the cell value M (Guo Algorithm 1; 0 below min_points points)
  kWeight,  // the sum of the points' weights (Grid::WeightSum): every point counts, linearly
};
// A grid as an image of its size, one pixel per cell. Throws Error for an empty grid, and for
// kWeight on a values-only grid (it has no weights).
Image ImageFromGrid(const Grid& grid, GridChannel channel = GridChannel::kValue);
// The weights of a cloud (sensor frame) placed at `pose` (sensor in the frame of `geometry`,
// metres and radians, z ignored), splatted onto the cell centres of `geometry` (pixel (x, y) =
// cell (x, y)): bilinearly (splat_sigma 0), or by a Gaussian of splat_sigma cells over the
// 2 ceil(3 splat_sigma) cells per axis around the point, normalized to the point's weight.
// Along an axis, a bilinear splat's response to a point varies with its sub-cell position by up
// to 27 % in magnitude at 0.24 cycles per cell (5 % at 0.1), a Gaussian's of 0.7 cells by 1.3 %
// (0.07 %): images of a cloud drawn at nearby poses then differ by the motion alone. Throws Error
// for an empty geometry, non-finite points or pose, and a splat_sigma outside [0, 4].
Image ImageFromCloud(const WeightedCloud& cloud, const Pose2& pose, const GridGeometry& geometry,
                     double splat_sigma = 0.0);
// The same added into `pixels` (geometry.width x geometry.height, row-major).
void DrawCloud(const WeightedCloud& cloud, const Pose2& pose, const GridGeometry& geometry,
               double splat_sigma, float* pixels);
// The points of `cloud` with a positive weight within range_m of the sensor in the plane (what a
// scan image is made of: LiDAR odometry and FMT map matching); the stamp is kept.
WeightedCloud PointsWithin(const WeightedCloud& cloud, double range_m);

// How the cross-power spectrum is normalized.
enum class CrossPower {
  kSpomf,  // symmetric phase-only: Q = D C* / (|D| |C|) (Rohde eq. 2)
  kPomf,   // phase-only on the reference side: Q = D C* / (|C| rms|D|) (Chen et al. 1994);
           // its peak is a correlation coefficient (<= 1) without the low-pass only
};
// How the peak of the correlation surface is located between pixels.
enum class SubPixel {
  kNone,          // the integer peak
  kParaboloid,    // least-squares paraboloid through the 3 x 3 pixels around the peak
  kUpsampledDft,  // the DFT-interpolated surface sampled at 0.05 px around the Gaussian through
                  // the 3 x 3 pixels (first at 0.1 px where that start is off), and a
                  // paraboloid through the finest samples (Guizar-Sicairos et al. 2008,
                  // matrix-multiply DFT)
};

struct PhaseCorrelationOptions {
  CrossPower cross_power = CrossPower::kSpomf;
  SubPixel subpixel = SubPixel::kUpsampledDft;
  bool apodize = true;  // Hann window along both axes (else the borders dominate)
  // A second pass with the moving image's window centred where the first pass found the
  // reference's window centre: a window that stays put while the content moves pulls the peak
  // towards zero shift (by about 0.05 px at a 20 px shift on 128 px), one that follows it does
  // not. Doubles the work.
  bool recentre_window = true;
  double epsilon = 1e-4;  // |X| is guarded as max(|X|, epsilon rms|X|), rms over the spectrum
                          // (0, or at least 1e-19)
  // Gaussian weight exp(-(xi^2 + eta^2) / (2 sigma^2)) of the cross-power spectrum (xi, eta in
  // cycles per pixel), scaled to mean 1; 0: none (plain SPOMF / POMF). The cells of a grid
  // quantize the points' positions, which scrambles the phase of the high frequencies: on KITTI
  // grids 0.05 cuts the worst sub-pixel error from 0.18 to 0.05 cell (tests/integration).
  double lowpass_sigma = 0.05;
  // > 0: the weight is cut to 0 beyond |xi|, |eta| > lowpass_cutoff cycles per pixel (a square
  // band; a cutoff below 0.25 lets the surface be decimated, decimate_surface) and rescaled to
  // mean 1; 0: beyond 4.8 sigma, where it falls below 1e-5 of its peak.
  double lowpass_cutoff = 0.0;
  int sidelobe_radius = 5;  // the sidelobe of the PSR is the surface outside (2r + 1)^2 pixels
  // > 0: the peak is sought only among shifts within +-max_shift pixels along each axis (a
  // motion prior bounds the shift; elsewhere a repeated facade can correlate better); 0: anywhere.
  int max_shift = 0;
  // With a low-pass whose band (4.8 sigma rounded up to whole bins, or the cutoff) lies below a
  // quarter of the sampling rate (the default sigma on sides of 128 px and more), the
  // correlation surface is band-limited,
  // so its samples at every other pixel are the inverse FFT of the band at a quarter of the
  // size, exactly (the sampling theorem); the peak is then sought on those samples, and the
  // sub-pixel step starts from the Gaussian through the 3 x 3 of them around it (the low-passed
  // peak is the low-pass weight's transform, a Gaussian). The PSR is measured on the same
  // samples, the peak's shape (hxx, hxy, hyy) is the Gaussian's curvature at its vertex, and
  // peak_x, peak_y are the pixel nearest the sub-pixel peak. Needs sub-pixel estimation (not
  // kNone). false: every pixel of the surface, always.
  bool decimate_surface = true;
  // Where the surface is decimated (above), both passes run on the images low-passed by the
  // binomial filter of 9 taps ([1 8 28 56 70 56 28 8 1] / 256, response cos^8(pi f)) along each
  // axis and sampled at every other pixel: a quarter of the pixels for the same surface samples.
  // SPOMF keeps only the phase, so the filter's response (real and positive) divides out of the
  // band; POMF keeps the moving image's magnitude, so the frequency weights carry 1 / cos^8(pi f)
  // (at most 16 within the halves' band) and the halves enter at a quarter of the full-size
  // images' RMS: the full-size surface, peak height included. On the large simulated run's
  // first 1 500 frames, FMT map matching (POMF) on the halves had the same errors (mean / median
  // 0.0116 / 0.0100 m, 0.0155 against 0.0156 deg median) in 0.62-0.87 of the time
  // (bench/RESULTS.md). What the decimation folds into the band is the
  // filter's response at 0.5 - f, tan^8(pi f) of that at f: 4e-7 at f = 0.05 (the default sigma),
  // 1.2e-4 at 0.1, 0.5 % at 0.15, where the low-pass weight is 1 %. On the real KITTI scan
  // images of tests/integration/test_kitti_spectral.cpp the shifts are as accurate as at full
  // size (bilinear splat: worst / mean error 0.0021 / 0.0009 cell against 0.0017 / 0.0009;
  // grid weights 0.0160 / 0.0121 against 0.0163 / 0.0121), in 0.65-0.85 of the time at 512 x 512
  // (bench/RESULTS.md). (The 5-tap binomial, [1 4 6 4 1] / 16, let 1.1 % fold in at f = 0.1: a
  // worst error of 0.0105 cell on the splats.) Images whose halves the kernels do not take, a
  // max_shift of 1, and halves refused (nothing under the window) run at full size. false: at
  // full size always.
  bool decimate_images = true;
};

// The shift that best aligns `moving` to `reference`: moving(x, y) ~ reference(x - dx, y - dy),
// i.e. the moving image's content lies (dx, dy) pixels further along x and y. The shift is
// circular and reported in [-width/2, width/2) x [-height/2, height/2).
struct PhaseCorrelation {
  double dx = 0.0;  // pixels
  double dy = 0.0;
  int peak_x = 0;  // the integer peak of the surface, in [0, width) x [0, height)
  int peak_y = 0;
  double peak = 0.0;  // the surface's height at the (sub-pixel) peak: Rohde's correlation
                      // coefficient (1 for identical images under SPOMF)
  double psr = 0.0;   // peak-to-sidelobe ratio: (integer peak - mean) / std of the sidelobe
  // The peak's shape: second differences of the surface at the integer peak (per px^2), a
  // negative definite matrix for a peak; small along a direction the images do not constrain.
  double hxx = 0.0, hxy = 0.0, hyy = 0.0;
};

// Phase correlation of two images of the same power-of-two size (8 to 2048 pixels per side).
// Throws Error(kInvalidArgument) for other sizes, different sizes, non-finite pixels, an image
// that is zero everywhere (after the window) or bad options.
PhaseCorrelation PhaseCorrelate(const Engine& engine, const Image& reference, const Image& moving,
                                const PhaseCorrelationOptions& options = {});
// Every moving image against the same reference, in one launch per stage.
std::vector<PhaseCorrelation> PhaseCorrelate(const Engine& engine, const Image& reference,
                                             const std::vector<Image>& moving,
                                             const PhaseCorrelationOptions& options = {});

struct FmtOptions {
  PhaseCorrelationOptions correlation;  // for the polar and the translation correlations
  int angles = 0;                       // polar samples over [0, pi) (a power of two); 0: max(w, h)
  int radii = 0;             // polar samples along the radius (a power of two); 0: min(w, h) / 2
  double min_radius = 0.02;  // cycles per pixel: the radii cover [min_radius, 0.5)
  // Rotation refinement: the translation correlation is run for 2 refine_steps + 1 rotations
  // around the polar estimate, refine_step apart, in one batch (the moving window centred on the
  // translation found); the vertex of the least-squares parabola through their peak heights
  // gives the rotation. 0 steps: the polar estimate as it is.
  int refine_steps = 2;
  double refine_step = 0.0;  // radians; 0: a quarter of the polar (or bounded) angle step
  // A rotation known to lie within +-max_rotation radians (a motion prior, as in map matching)
  // skips the polar step, which can lock onto the 90 degree symmetry of a city grid: a batch of
  // rotations rotation_step apart (0: max_rotation / 3) across the window, the highest
  // translation peak wins, and the refinement starts there. 0: the polar estimate, any rotation.
  double max_rotation = 0.0;
  double rotation_step = 0.0;
};

// moving(R(rotation) (p - c) + c + (dx, dy)) ~ reference(p) for pixel positions p, with
// c = (width / 2, height / 2): the moving image is the reference rotated by `rotation`
// (counter-clockwise with x right, y up) about c, then shifted by (dx, dy) pixels.
struct Registration {
  double rotation = 0.0;  // radians, in [-pi, pi)
  double dx = 0.0;        // pixels
  double dy = 0.0;
  double peak = 0.0;           // of the translation correlation at the result
  double psr = 0.0;            // of the translation correlation at the result
  double rotation_peak = 0.0;  // of the polar (rotation) correlation (0 with max_rotation)
  double rotation_psr = 0.0;
  bool flipped = false;  // the polar estimate plus pi won (the magnitude spectrum only
                         // knows the rotation modulo pi)
  // The translation peak's shape (PhaseCorrelation::hxx...), in the reference's pixel axes.
  double hxx = 0.0, hxy = 0.0, hyy = 0.0;
  // With refinement: the second derivative of the translation peak height over the rotation
  // (per rad^2, negative at a maximum) from the refinement's parabola; 0 without.
  double rotation_curvature = 0.0;
};

// Fourier-Mellin registration (Rohde §III-B): the rotation from the phase correlation of the
// polar resampled, high-pass emphasized magnitude spectra (modulo pi), resolved by correlating
// the moving image unrotated by theta and by theta + pi and keeping the higher peak, refined
// (FmtOptions::refine_steps), then the translation of the unrotated moving image. Both images
// must have the same power-of-two size; throws Error like PhaseCorrelate.
Registration FmtRegister(const Engine& engine, const Image& reference, const Image& moving,
                         const FmtOptions& options = {});

// Draws the moving image unrotated by `rotation` radians into `pixels` (the reference's size,
// row-major, zero on entry): what FmtRegister samples from a raster moving image m at pixel p,
// m(R(rotation) (p - c) + c), drawn from the content itself instead (e.g. a scan by DrawCloud at
// its pose turned by -rotation about the centre of pixel c). Called for several rotations at
// once from different threads.
using RotatedImageFn = std::function<void(double rotation, float* pixels)>;
// FmtRegister with every rotation the correlations try drawn by `moving` instead of resampled.
// Bilinear resampling attenuates fine structure by an amount that varies across the image at any
// rotation but 0, so that rotations near 0 correlate better than they should: on the large
// simulated run, map matches from predictions 0.3 deg off in heading corrected about half of
// it. Drawn (with a Gaussian splat, ImageFromCloud), their headings from predictions 0.3 deg
// either side of the truth lie within 0.03 deg of each other (tests/integration/
// test_fmt_matching.cpp). Throws Error like the raster form.
Registration FmtRegister(const Engine& engine, const Image& reference, const RotatedImageFn& moving,
                         const FmtOptions& options = {});

// The variance (full-size pixels^2) that FmtRegister's drawn halves add to what `moving` draws:
// that of the binomial filter of the halving (PhaseCorrelationOptions::decimate_images), whose
// Gaussian approximation they are.
constexpr double kHalvedDrawVariance = 2.0;
// FmtRegister with every rotation drawn, at half the size where the correlations run on halved
// images (PhaseCorrelationOptions::decimate_images) without a window. `moving_halved` draws the
// moving image unrotated by `rotation` as `moving` does (each point's whole weight on the pixels
// around it), into (width / 2) x (height / 2) pixels (zero on entry) whose pixel (x, y) is
// centred on the reference's pixel (2 x, 2 y), blurred by a further Gaussian of variance
// kHalvedDrawVariance: e.g. DrawCloud on a lattice of twice the cell size, shifted by half a
// cell, with the splat's sigma s widened to sqrt(s^2 + kHalvedDrawVariance) / 2 of its cells.
// That replaces the halving of a full-size image: a quarter of the pixels to clear and none to
// filter (POMF's weights undo the Gaussian's response instead of the binomial's). `moving` still
// draws one full-size image per registration, for the full-size energy POMF's scale takes (the
// halves' energies times the ratio of the two at that rotation). Elsewhere (a window, images
// the options do not halve) as the form above. Throws Error like it; an empty or non-finite half
// is refused like an image.
Registration FmtRegister(const Engine& engine, const Image& reference, const RotatedImageFn& moving,
                         const RotatedImageFn& moving_halved, const FmtOptions& options);

}  // namespace gridloc
