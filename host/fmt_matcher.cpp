// FMT map matching (include/gridloc/fmt_matcher.hpp; Rohde §IV-A).
#include "gridloc/fmt_matcher.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <string>

#include "gridloc/engine.hpp"
#include "gridloc/error.hpp"

namespace gridloc {
namespace {

void Require(bool ok, const std::string& message) {
  if (!ok) throw Error(ErrorCode::kInvalidArgument, "fmt matcher: " + message);
}

}  // namespace

GridGeometry FmtWindow(const GridGeometry& lattice, double x, double y, int image_size) {
  const double res = lattice.resolution;
  GridGeometry g;
  g.resolution = res;
  g.width = g.height = image_size;
  g.origin_x = lattice.origin_x + std::round((x - lattice.origin_x) / res - 0.5 * image_size) * res;
  g.origin_y = lattice.origin_y + std::round((y - lattice.origin_y) / res - 0.5 * image_size) * res;
  return g;
}

namespace {

// The position (metres) of the centre of pixel (width / 2, height / 2) of g: FmtRegister's
// rotation centre c.
Eigen::Vector2d RotationCentre(const GridGeometry& g) {
  return {g.origin_x + (g.width / 2 + 0.5) * g.resolution,
          g.origin_y + (g.height / 2 + 0.5) * g.resolution};
}

}  // namespace

// FmtRegister: moving(R(rot) (p - c) + c + d) ~ reference(p) in pixels. The moving image is the
// scan rendered at the prediction P^, the reference the map, so in metres the map A = P^ P^-1
// (P the true pose) is q -> R(rot) (q - c) + c + res d, with c the centre pixel's position:
// P = A^-1 P^.
Pose2 PoseFromRegistration(const Registration& r, const Pose2& prediction, const GridGeometry& g) {
  const double res = g.resolution;
  const Eigen::Vector2d centre = RotationCentre(g);
  const double cx = centre.x(), cy = centre.y();
  const double c = std::cos(r.rotation), s = std::sin(r.rotation);
  const double tx = cx + res * r.dx - (c * cx - s * cy);
  const double ty = cy + res * r.dy - (s * cx + c * cy);
  const double px = prediction.x - tx, py = prediction.y - ty;
  return {c * px + s * py, -s * px + c * py,
          std::remainder(prediction.yaw - r.rotation, 2.0 * M_PI)};
}

namespace {

// MatchFmt on a submap of geometry sg whose cell c holds cell(c, weights): its weight sum
// (weights) or its value M / 255; has_weights: whether it holds weight sums.
template <typename Cell>
FmtMatch Match(const Engine& engine, const WeightedCloud& cloud, const GridGeometry& sg,
               bool has_weights, Cell&& cell, const Pose2& prediction, const FmtMatchOptions& o) {
  const int n = o.image_size;
  Require(n >= 8 && n <= 2048 && (n & (n - 1)) == 0,
          "image_size " + std::to_string(n) + " is not a power of two in [8, 2048]");
  Require(o.max_range_m > 0.0 && std::isfinite(o.max_range_m), "max_range_m must be > 0");
  Require(o.max_shift_m >= 0.0 && std::isfinite(o.max_shift_m), "max_shift_m must be >= 0");
  Require(o.taper_m >= 0.0 && o.taper_m < o.max_range_m, "taper_m must be in [0, max_range_m)");
  Require(o.splat_sigma >= 0.0 && o.splat_sigma <= 4.0, "splat_sigma must be in [0, 4] cells");
  Require(o.position_scale > 0.0 && o.heading_scale > 0.0 && o.min_curvature > 0.0 &&
              o.min_sigma_m > 0.0 && o.min_sigma_rad > 0.0,
          "covariance scales, min_curvature and sigma floors must be > 0");
  Require(o.points_sigma_m >= 0.0 && o.points_sigma_rad >= 0.0 && std::isfinite(o.points_sigma_m) &&
              std::isfinite(o.points_sigma_rad),
          "points_sigma_m and points_sigma_rad must be finite and >= 0");
  Require(
      std::isfinite(prediction.x) && std::isfinite(prediction.y) && std::isfinite(prediction.yaw),
      "non-finite prediction");
  Require(sg.cells() > 0, "empty submap");
  const double res = sg.resolution;
  const GridGeometry win = FmtWindow(sg, prediction.x, prediction.y, n);

  // The scan: points within range, rendered at the prediction.
  FmtMatch m;
  const WeightedCloud near = PointsWithin(cloud, o.max_range_m);
  m.points = static_cast<int>(near.points.size());
  if (near.points.empty())
    throw Error(ErrorCode::kInvalidInput, "fmt matcher: no weighted point within range");
  // The scan unrotated by theta about the window's centre pixel c (what FmtRegister would
  // sample from its image, drawn from the points instead): rendered at the prediction turned
  // by -theta about c.
  const Eigen::Vector2d centre = RotationCentre(win);
  const double cx = centre.x(), cy = centre.y();
  const auto turned = [&](double theta) {
    const double c = std::cos(theta), s = std::sin(theta);
    const double px = prediction.x - cx, py = prediction.y - cy;
    return Pose2{cx + c * px + s * py, cy - s * px + c * py, prediction.yaw - theta};
  };
  const RotatedImageFn moving = [&](double theta, float* pixels) {
    DrawCloud(near, turned(theta), win, o.splat_sigma, pixels);
  };
  // ... and at half the size where the registration halves its images (FmtRegister's drawn
  // halves): cells twice as large, centred on the window's even cells, the splat widened by the
  // halving's variance.
  GridGeometry half = win;
  half.resolution = 2.0 * res;
  half.width = half.height = n / 2;
  half.origin_x -= 0.5 * res;
  half.origin_y -= 0.5 * res;
  const double half_sigma = 0.5 * std::sqrt(o.splat_sigma * o.splat_sigma + kHalvedDrawVariance);
  const RotatedImageFn moving_halved = [&](double theta, float* pixels) {
    DrawCloud(near, turned(theta), half, half_sigma, pixels);
  };

  // The map: the window's cells of the submap, masked to the scan's disc.
  Image reference(n, n);
  const int ox = static_cast<int>(std::lround((win.origin_x - sg.origin_x) / res));
  const int oy = static_cast<int>(std::lround((win.origin_y - sg.origin_y) / res));
  const bool weights = o.map_channel == GridChannel::kWeight;
  Require(!weights || has_weights, "weight channel on a values-only map");
  const double inner = o.max_range_m - o.taper_m;
  const double range2 = o.max_range_m * o.max_range_m, inner2 = inner * inner;
  // The border's raised cosine over r^2 in [inner^2, range^2], tabulated at kTaper + 1 points
  // and interpolated linearly (within 1e-7 of it at 3 m of 25; a cosine per pixel of the ring
  // was a tenth of the stage's host time): 1 up to inner^2, 0 from range^2 on, both exactly.
  constexpr int kTaper = 2048;
  double taper[kTaper + 1] = {1.0};
  const double step2 = (range2 - inner2) / kTaper;
  if (o.taper_m > 0.0)
    for (int k = 1; k <= kTaper; ++k)
      taper[k] =
          k == kTaper
              ? 0.0
              : 0.5 * (1.0 + std::cos(M_PI * (std::sqrt(inner2 + k * step2) - inner) / o.taper_m));
  const double per_step2 = o.taper_m > 0.0 ? 1.0 / step2 : 0.0;
  const auto tapered = [&](double v, double r2) {
    const double u = std::clamp((r2 - inner2) * per_step2, 0.0, 1.0 * kTaper);
    const int k = std::min(static_cast<int>(u), kTaper - 1);
    const double t = o.taper_m > 0.0 ? taper[k] + (u - k) * (taper[k + 1] - taper[k])
                                     : (r2 < range2 ? 1.0 : 0.0);
    return v > 0.0 ? v * t : 0.0;
  };
  // Per row only the columns of the submap and (to a cell's margin) of the disc; within the
  // inner disc (to a cell's margin) the cells as they are.
  const int i_lo = std::max(0, -ox), i_hi = std::min(n, sg.width - ox);
  const double x0 = prediction.x - win.origin_x - 0.5 * res;  // i at wx = 0
  for (int j = std::max(0, -oy); j < std::min(n, sg.height - oy); ++j) {
    const int sy = oy + j;
    const double wy = win.origin_y + (j + 0.5) * res - prediction.y;
    if (wy * wy >= range2) continue;
    const double half = std::sqrt(range2 - wy * wy);
    const int a = std::max(i_lo, static_cast<int>(std::floor((x0 - half) / res)));
    const int b = std::min(i_hi, static_cast<int>(std::ceil((x0 + half) / res)) + 1);
    int ia = b, ib = b;  // the inner disc's columns
    if (wy * wy < inner2) {
      const double h = std::sqrt(inner2 - wy * wy);
      ia = std::clamp(static_cast<int>(std::ceil((x0 - h) / res)) + 1, a, b);
      ib = std::clamp(static_cast<int>(std::floor((x0 + h) / res)) - 1, ia, b);
    }
    const int64_t row = static_cast<int64_t>(sy) * sg.width + ox;
    float* out = &reference.at(0, j);
    double mass = 0.0;
    const auto ring = [&](int from, int to) {
      for (int i = from; i < to; ++i) {
        const double wx = win.origin_x + (i + 0.5) * res - prediction.x;
        const double vt = tapered(cell(row + i, weights), wx * wx + wy * wy);
        out[i] = static_cast<float>(vt);
        mass += vt;
      }
    };
    ring(a, ia);
#pragma omp simd reduction(+ : mass)
    for (int i = ia; i < ib; ++i) {
      const double v = cell(row + i, weights);
      const double vt = v > 0.0 ? v : 0.0;
      out[i] = static_cast<float>(vt);
      mass += vt;
    }
    ring(ib, b);
    m.map_mass += mass;
  }
  if (!(m.map_mass > 0.0))
    throw Error(ErrorCode::kInvalidInput, "fmt matcher: the map is empty around the prediction");

  FmtOptions fo = o.fmt;
  fo.correlation.max_shift =
      o.max_shift_m > 0.0 ? std::max(1, static_cast<int>(std::ceil(o.max_shift_m / res))) : 0;
  m.registration = FmtRegister(engine, reference, moving, moving_halved, fo);
  const Registration& reg = m.registration;
  m.pose = PoseFromRegistration(reg, prediction, win);

  // Covariance from the peak shape (see FmtMatchOptions).
  const double peak = std::max(reg.peak, 1e-6);
  const double psr2 = std::max(reg.psr, 1.0) * std::max(reg.psr, 1.0);
  Eigen::Matrix2d a;
  a << -reg.hxx / peak, -reg.hxy / peak, -reg.hxy / peak, -reg.hyy / peak;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(a);
  const Eigen::Vector2d lam = eig.eigenvalues().cwiseMax(o.min_curvature);
  Eigen::Matrix2d pos = eig.eigenvectors() * lam.cwiseInverse().asDiagonal() *
                        eig.eigenvectors().transpose() * (o.position_scale * res * res / psr2);
  const StructureSigma structure =
      ScanStructureSigma(m.points, o.points_sigma_m, o.points_sigma_rad);
  pos += Eigen::Matrix2d::Identity() * (o.min_sigma_m * o.min_sigma_m + structure.m * structure.m);
  const double angle_step = M_PI / (o.fmt.angles > 0 ? o.fmt.angles : n);
  double var_yaw = reg.rotation_curvature < 0.0
                       ? o.heading_scale * peak / -reg.rotation_curvature / psr2
                       : angle_step * angle_step;
  var_yaw += o.min_sigma_rad * o.min_sigma_rad + structure.rad * structure.rad;
  m.covariance.setZero();
  m.covariance.topLeftCorner<2, 2>() = 0.5 * (pos + pos.transpose());
  m.covariance(2, 2) = var_yaw;
  return m;
}

}  // namespace

StructureSigma ScanStructureSigma(int points, double sigma_m, double sigma_rad) {
  const double n = std::max(points, 1);
  return {sigma_m * std::pow(n, -0.75), sigma_rad / n};
}

FmtMatch MatchFmt(const Engine& engine, const WeightedCloud& cloud, const Grid& submap,
                  const Pose2& prediction, const FmtMatchOptions& options) {
  return Match(
      engine, cloud, submap.geometry(), !submap.values_only(),
      [&submap](int64_t c, bool weights) {
        return weights ? submap.WeightSum(c) : submap.value()[c] / 255.0;
      },
      prediction, options);
}

FmtMatch MatchFmt(const Engine& engine, const WeightedCloud& cloud, const SubmapValues& submap,
                  const Pose2& prediction, const FmtMatchOptions& options) {
  Require(submap.value.size() == static_cast<size_t>(submap.geometry.cells()),
          "the submap's values do not match its geometry");
  const bool has_weights = submap.content == GridContent::kAccumulators &&
                           submap.weight_sum.size() == submap.value.size();
  return Match(
      engine, cloud, submap.geometry, has_weights,
      [&submap](int64_t c, bool weights) {
        return weights ? static_cast<double>(submap.weight_sum[c]) : submap.value[c] / 255.0;
      },
      prediction, options);
}

}  // namespace gridloc
