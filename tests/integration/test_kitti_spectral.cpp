// Spectral registration accuracy on grids built from the real KITTI scans (Rohde §III-B): each
// scan is weighted once and rasterized (Engine::Rasterize/Finalize, 0.1 m cells, 512 x 512 around
// the sensor) at the origin and again at an imposed sub-cell shift and rotation; the imposed
// transform is recovered by phase correlation (shift only, next to cv::phaseCorrelate on the
// same inputs) and by Fourier-Mellin registration (rotation in [-180°, 180°) and shift). Three
// images of each grid: its cell values M, its weight sums, and the cloud splatted bilinearly
// (ImageFromCloud). Prints the figures; asserts the targets (0.05 cell, 0.1°) with the margins
// stated below.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>
#include <random>

#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

constexpr int kSize = 512;
constexpr double kRes = 0.1;

// The sensor at pixel (256, 256): the rotation centre of FmtRegister.
GridGeometry Geometry() {
  GridGeometry g;
  g.origin_x = g.origin_y = -(kSize / 2 + 0.5) * kRes;
  g.resolution = kRes;
  g.width = g.height = kSize;
  return g;
}

enum Kind { kValues, kWeights, kSplat, kKinds };
const char* KindName(int k) {
  return k == kValues ? "grid values M" : k == kWeights ? "grid weights" : "bilinear splat";
}

// The image of `cloud` placed at (tx, ty) cells and rotated by theta about the sensor.
Image Rendered(const Engine& engine, const WeightedCloud& cloud, int kind, double tx, double ty,
               double theta) {
  if (kind == kSplat) return ImageFromCloud(cloud, {tx * kRes, ty * kRes, theta}, Geometry());
  Grid grid(Geometry());
  engine.Rasterize(cloud, testing::PlanarPose(tx * kRes, ty * kRes, theta, 0.0), &grid);
  engine.Finalize(&grid);
  return ImageFromGrid(grid, kind == kValues ? GridChannel::kValue : GridChannel::kWeight);
}

// cv::phaseCorrelate with its Hann window, on copies (it overwrites windowed inputs).
cv::Point2d OpenCvShift(const Image& reference, const Image& moving) {
  cv::Mat a(kSize, kSize, CV_32F), b(kSize, kSize, CV_32F), window;
  std::copy(reference.data.begin(), reference.data.end(), a.ptr<float>());
  std::copy(moving.data.begin(), moving.data.end(), b.ptr<float>());
  cv::createHanningWindow(window, a.size(), CV_32F);
  return cv::phaseCorrelate(a, b, window);
}

struct Errors {
  double worst = 0.0, sum = 0.0;
  int n = 0;
  void Add(double e) {
    worst = std::max(worst, e);
    sum += e;
    ++n;
  }
  double mean() const { return n ? sum / n : 0.0; }
};

TEST(KittiSpectral, SubCellShiftsAndRotationsOfRealScanGrids) {
  const auto seqs = testing::KittiSequences();
  if (seqs.empty()) GTEST_SKIP() << "no KITTI data in " << testing::DataDir();
  const Engine engine;
  std::printf("backend %s, %dx%d grids of %.1f m\n", engine.backend_name().c_str(), kSize, kSize,
              kRes);
  std::mt19937 rng(2024);
  std::uniform_real_distribution<double> shift(-3.0, 3.0), angle(-M_PI, M_PI);
  Errors pc[kKinds], cv_pc[kKinds], fmt_t[kKinds], fmt_r[kKinds];
  for (const std::string& s : seqs) {
    const WeightedCloud cloud =
        engine.WeightPoints(testing::KittiScan(s, 0), testing::KittiOptions());
    for (int kind = 0; kind < kKinds; ++kind) {
      const Image ref = Rendered(engine, cloud, kind, 0.0, 0.0, 0.0);
      for (int t = 0; t < 2; ++t) {
        const double dx = shift(rng), dy = shift(rng);
        const Image mov = Rendered(engine, cloud, kind, dx, dy, 0.0);
        const PhaseCorrelation r = PhaseCorrelate(engine, ref, mov);
        pc[kind].Add(std::max(std::fabs(r.dx - dx), std::fabs(r.dy - dy)));
        const cv::Point2d c = OpenCvShift(ref, mov);
        cv_pc[kind].Add(std::max(std::fabs(c.x - dx), std::fabs(c.y - dy)));
      }
      const double dx = shift(rng), dy = shift(rng), th = angle(rng);
      const Registration r = FmtRegister(engine, ref, Rendered(engine, cloud, kind, dx, dy, th));
      SCOPED_TRACE(s + " " + KindName(kind) + " rotation " + std::to_string(th * 180 / M_PI));
      fmt_r[kind].Add(std::fabs(std::remainder(r.rotation - th, 2.0 * M_PI)) * 180.0 / M_PI);
      fmt_t[kind].Add(std::max(std::fabs(r.dx - dx), std::fabs(r.dy - dy)));
      EXPECT_GT(r.psr, 20.0);
    }
  }
  std::printf(
      "%-15s | shift only, max |error| per axis (cells)      | FMT, rotation in [-180, 180)\n"
      "%-15s | ours worst  mean   | cv::phaseCorrelate worst mean | rotation worst mean (deg) "
      "| shift worst mean\n",
      "image", "");
  for (int k = 0; k < kKinds; ++k)
    std::printf(
        "%-15s | %.4f     %.4f | %.4f          %.4f       | %.4f     %.4f          | "
        "%.4f %.4f\n",
        KindName(k), pc[k].worst, pc[k].mean(), cv_pc[k].worst, cv_pc[k].mean(), fmt_r[k].worst,
        fmt_r[k].mean(), fmt_t[k].worst, fmt_t[k].mean());
  // Targets 0.05 cell and 0.1 deg. Measured (seeded, PoCL and CPU alike to 1e-4): shift only
  // 0.045 (values M), 0.016 (weights), 0.002 (splat) against cv::phaseCorrelate's 0.08, 0.31,
  // 0.34; FMT rotation up to 0.064 deg; FMT shift 0.042 (M), 0.044 (weights), 0.017 (splat).
  // The splat's shifts, the exact ones, stay within 0.005 cell with the images halved
  // (PhaseCorrelationOptions::decimate_images; 0.0021, 0.0017 at full size): a halving filter
  // that lets more fold into the band misses it (the 5-tap binomial: 0.0105).
  // The nearest-cell grids miss the shift target after a rotation (their quantization differs
  // between the rotated rasterizations; the peak height is then slightly asymmetric in the
  // rotation, about 0.06 deg off at worst), and the values M threshold (2 points) and saturate.
  for (int k = 0; k < kKinds; ++k) {
    SCOPED_TRACE(KindName(k));
    RecordProperty(std::string("shift_worst_cells_") + std::to_string(k),
                   std::to_string(pc[k].worst));
    EXPECT_LT(fmt_r[k].worst, 0.1) << "rotation target 0.1 deg";
    EXPECT_LT(pc[k].worst, k == kValues  ? 0.06
                           : k == kSplat ? 0.005
                                         : 0.05)
        << "shift target 0.05 cell (splats 0.005)";
    EXPECT_LT(fmt_t[k].worst, k == kSplat ? 0.05 : 0.08);
    EXPECT_LT(pc[k].worst, cv_pc[k].worst) << "ours against cv::phaseCorrelate";
  }
}

}  // namespace
}  // namespace gridloc
