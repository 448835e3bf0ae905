// LiDAR odometry by Fourier-Mellin registration of consecutive scan images (Rohde §IV-B).
#include "gridloc/lidar_odometry.hpp"

#include <cmath>

#include "gridloc/engine.hpp"
#include "gridloc/error.hpp"
#include "host/stopwatch.hpp"

namespace gridloc {

LidarOdometry::LidarOdometry(const Engine& engine, const WeightingOptions& weighting,
                             const LidarOdometryOptions& options, const Pose2& start)
    : engine_(engine), weighting_(weighting), options_(options), pose_(start) {
  const int n = options.image_size;
  if (n < 8 || n > 2048 || (n & (n - 1)) != 0)
    throw Error(ErrorCode::kInvalidArgument, "lidar odometry: image_size " + std::to_string(n) +
                                                 " is not a power of two in [8, 2048]");
  if (!(options.resolution > 0.0) || !std::isfinite(options.resolution))
    throw Error(ErrorCode::kInvalidArgument, "lidar odometry: resolution must be positive");
  if (!(options.max_range > 0.0) || !std::isfinite(options.max_range))
    throw Error(ErrorCode::kInvalidArgument, "lidar odometry: max_range must be positive");
  if (!(options.range_exponent >= 0.0 && options.range_exponent <= 4.0))
    throw Error(ErrorCode::kInvalidArgument, "lidar odometry: range_exponent must be in [0, 4]");
  if (!(options.splat_sigma >= 0.0 && options.splat_sigma <= 4.0))
    throw Error(ErrorCode::kInvalidArgument, "lidar odometry: splat_sigma must be in [0, 4] cells");
  if (!(options.min_peak >= 0.0))
    throw Error(ErrorCode::kInvalidArgument, "lidar odometry: min_peak must not be negative");
  if (!(options.max_step_m > 0.0) || !(options.max_step_yaw > 0.0))
    throw Error(ErrorCode::kInvalidArgument, "lidar odometry: step bounds must be positive");
  if (!std::isfinite(start.x) || !std::isfinite(start.y) || !std::isfinite(start.yaw))
    throw Error(ErrorCode::kInvalidArgument, "lidar odometry: non-finite start pose");
  // Cell (n/2, n/2) centred on the sensor: the rotation centre of FmtRegister.
  geometry_.resolution = options.resolution;
  geometry_.origin_x = geometry_.origin_y = -(n / 2 + 0.5) * options.resolution;
  geometry_.width = geometry_.height = n;
}

Image LidarOdometry::MakeImage(const WeightedCloud& cloud, int* points) const {
  WeightedCloud near = PointsWithin(cloud, options_.max_range);
  if (points) *points = static_cast<int>(near.points.size());
  if (options_.range_exponent > 0.0)
    for (WeightedPoint& p : near.points)
      p.w *= static_cast<float>(
          std::pow(std::hypot(p.x, p.y) / options_.max_range, options_.range_exponent));
  return ImageFromCloud(near, Pose2{}, geometry_, options_.splat_sigma);
}

// Sign convention. The reference is the previous scan's image, the moving one the current
// scan's, each with its sensor at the centre c. A point at q (pixels, relative to c) in the
// previous sensor frame lies at R(-dyaw) (q - t / res) in the current one, where (t, dyaw) is
// the increment. FmtRegister reports moving(R(rotation) q + c + d) ~ reference(q + c), so
// rotation = -dyaw and d = -R(-dyaw) t / res, i.e. t = -res R(dyaw) d.
Pose2 LidarOdometry::IncrementFrom(const Registration& r) const {
  const double dyaw = -r.rotation;
  const double c = std::cos(dyaw), s = std::sin(dyaw), res = options_.resolution;
  return {-res * (c * r.dx - s * r.dy), -res * (s * r.dx + c * r.dy),
          std::remainder(dyaw, 2.0 * M_PI)};
}

OdometryStep LidarOdometry::Process(const Scan& scan, const Pose2& fallback) {
  const internal::Clock::time_point start = internal::Clock::now();
  OdometryStep step = Process(engine_.WeightPoints(scan, weighting_), scan.stamp, fallback);
  step.ms = internal::MsSince(start);
  return step;
}

OdometryStep LidarOdometry::Process(const WeightedCloud& cloud, double stamp,
                                    const Pose2& fallback) {
  if (!std::isfinite(fallback.x) || !std::isfinite(fallback.y) || !std::isfinite(fallback.yaw))
    throw Error(ErrorCode::kInvalidInput, "lidar odometry: non-finite fallback increment");
  const internal::Clock::time_point start = internal::Clock::now();
  OdometryStep step;
  step.stamp = stamp;
  Image image = MakeImage(cloud, &step.points);
  if (step.points == 0)
    throw Error(ErrorCode::kInvalidInput, "lidar odometry: scan at " + std::to_string(stamp) +
                                              " s has no weighted point within " +
                                              std::to_string(options_.max_range) + " m");
  if (scans_ == 0) {
    step.first = true;
  } else {
    step.registration = FmtRegister(engine_, previous_, image, options_.fmt);
    step.registered = IncrementFrom(step.registration);
    step.increment = step.registered;
    const double dist = std::hypot(step.registered.x, step.registered.y);
    if (!(step.registration.peak >= options_.min_peak)) {
      step.reason = "correlation peak " + std::to_string(step.registration.peak) + " below " +
                    std::to_string(options_.min_peak);
    } else if (dist > options_.max_step_m) {
      step.reason = "step of " + std::to_string(dist) + " m";
    } else if (std::fabs(step.registered.yaw) > options_.max_step_yaw) {
      step.reason = "turn of " + std::to_string(step.registered.yaw * 180.0 / M_PI) + " deg";
    }
    if (!step.reason.empty()) {
      step.degraded = true;
      step.increment = fallback;
    }
    pose_ = ComposePlanar(pose_, step.increment);
  }
  previous_ = std::move(image);
  ++scans_;
  step.pose = pose_;
  step.ms = internal::MsSince(start);
  return step;
}

}  // namespace gridloc
