// The odometry + IMU motion model (Guo §IV-B eqs. 6-8): increments between timestamps, their
// covariance, and composing them onto a map-frame pose.
#include "gridloc/motion_model.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "gridloc/error.hpp"

namespace gridloc {
namespace {

void Require(bool ok, const std::string& message) {
  if (!ok) throw Error(ErrorCode::kInvalidArgument, "MotionModel: " + message);
}

// sin(x) / x, 1 at 0.
double Sinc(double x) { return std::fabs(x) < 1e-6 ? 1.0 - x * x / 6.0 : std::sin(x) / x; }

// Index i of the last sample with stamp <= t (-1 when none), for a sorted stream.
template <typename Sample>
int LastAtOrBefore(const std::vector<Sample>& samples, double t) {
  const auto it = std::upper_bound(samples.begin(), samples.end(), t,
                                   [](double v, const Sample& s) { return v < s.stamp; });
  return static_cast<int>(it - samples.begin()) - 1;
}

// Whether [a, b] lies between two consecutive samples at most `max_gap` apart; *i is the first.
template <typename Sample>
bool Covered(const std::vector<Sample>& samples, double a, double b, double max_gap, int* i) {
  *i = LastAtOrBefore(samples, a);
  if (*i < 0) return false;
  if (samples[*i].stamp >= b) return true;  // a == b == stamp
  if (*i + 1 >= static_cast<int>(samples.size())) return false;
  const double t_next = samples[*i + 1].stamp;
  return t_next >= b && t_next - samples[*i].stamp <= max_gap;
}

}  // namespace

const char* MotionStatusName(MotionStatus status) {
  return status == MotionStatus::kOk ? "ok" : "degraded";
}

double WrapAngle(double angle) {
  double a = std::remainder(angle, 2.0 * M_PI);
  if (a <= -M_PI) a += 2.0 * M_PI;
  return a;
}

MotionModel::MotionModel(std::vector<OdometrySample> odometry, std::vector<ImuSample> imu,
                         const MotionModelOptions& options)
    : odometry_(std::move(odometry)), imu_(std::move(imu)), options_(options) {
  for (size_t k = 0; k < odometry_.size(); ++k) {
    const OdometrySample& s = odometry_[k];
    Require(std::isfinite(s.stamp) && std::isfinite(s.distance_m) && std::isfinite(s.speed_mps),
            "non-finite odometry sample " + std::to_string(k));
    Require(k == 0 || s.stamp >= odometry_[k - 1].stamp,
            "odometry stamps decrease at sample " + std::to_string(k));
  }
  for (size_t k = 0; k < imu_.size(); ++k) {
    Require(std::isfinite(imu_[k].stamp) && std::isfinite(imu_[k].yaw_rate),
            "non-finite IMU sample " + std::to_string(k));
    Require(k == 0 || imu_[k].stamp >= imu_[k - 1].stamp,
            "IMU stamps decrease at sample " + std::to_string(k));
  }
  const MotionNoise& n = options_.noise;
  for (double v :
       {n.distance_scale_sigma, n.distance_noise_var_per_m, n.yaw_scale_sigma,
        n.yaw_rate_bias_sigma, n.yaw_noise_var_per_s, n.yaw_sigma_per_m, n.lateral_sigma_per_m,
        options_.missing_speed_sigma_mps, options_.missing_yaw_rate_sigma})
    Require(std::isfinite(v) && v >= 0.0, "noise parameters must be finite and >= 0");
  Require(std::isfinite(options_.max_sample_gap_s) && options_.max_sample_gap_s > 0.0,
          "max_sample_gap_s must be > 0");
}

double MotionModel::DistanceAt(double t) const {
  if (odometry_.empty()) return 0.0;
  const int i = LastAtOrBefore(odometry_, t);
  if (i < 0) {
    const OdometrySample& s = odometry_.front();
    return s.distance_m + s.speed_mps * (t - s.stamp);
  }
  if (i + 1 >= static_cast<int>(odometry_.size())) {
    const OdometrySample& s = odometry_.back();
    return s.distance_m + s.speed_mps * (t - s.stamp);
  }
  const OdometrySample& a = odometry_[i];
  const OdometrySample& b = odometry_[i + 1];
  const double span = b.stamp - a.stamp;
  if (span <= 0.0) return b.distance_m;
  return a.distance_m + (b.distance_m - a.distance_m) * (t - a.stamp) / span;
}

double MotionModel::YawRateAt(double t) const {
  // Only called within the stream (Increment treats the time outside it as missing).
  if (imu_.empty()) return 0.0;
  const int i = LastAtOrBefore(imu_, t);
  if (i < 0) return imu_.front().yaw_rate;
  if (i + 1 >= static_cast<int>(imu_.size())) return imu_.back().yaw_rate;
  const ImuSample& a = imu_[i];
  const ImuSample& b = imu_[i + 1];
  const double span = b.stamp - a.stamp;
  if (span <= 0.0) return b.yaw_rate;
  return a.yaw_rate + (b.yaw_rate - a.yaw_rate) * (t - a.stamp) / span;
}

MotionIncrement MotionModel::Increment(double t0, double t1) const {
  return Increment(t0, t1, options_.noise);
}

MotionIncrement MotionModel::Increment(double t0, double t1, const MotionNoise& n) const {
  return Increment(t0, t1, n, MotionCorrection{});
}

MotionIncrement MotionModel::Increment(double t0, double t1, const MotionNoise& n,
                                       const MotionCorrection& correction) const {
  Require(std::isfinite(correction.yaw_rate_bias) && std::isfinite(correction.distance_scale),
          "non-finite motion correction");
  Require(std::isfinite(t0) && std::isfinite(t1), "non-finite time");
  if (t1 < t0) {
    std::ostringstream m;
    m.precision(9);
    m << "time goes backwards: increment from " << t0 << " s to " << t1 << " s";
    Require(false, m.str());
  }
  MotionIncrement inc;
  inc.t0 = t0;
  inc.t1 = t1;

  // Breakpoints: the ends and every sample stamp of either stream strictly inside.
  std::vector<double> cuts{t0};
  for (int i = LastAtOrBefore(odometry_, t0) + 1;
       i < static_cast<int>(odometry_.size()) && odometry_[i].stamp < t1; ++i)
    cuts.push_back(odometry_[i].stamp);
  for (int i = LastAtOrBefore(imu_, t0) + 1;
       i < static_cast<int>(imu_.size()) && imu_[i].stamp < t1; ++i)
    cuts.push_back(imu_[i].stamp);
  cuts.push_back(t1);
  std::sort(cuts.begin(), cuts.end());

  const double gap = options_.max_sample_gap_s;
  double x = 0.0, y = 0.0, yaw = 0.0;
  double d_prev = DistanceAt(t0);
  for (size_t k = 0; k + 1 < cuts.size(); ++k) {
    const double a = cuts[k], b = cuts[k + 1];
    if (b <= a) continue;
    int i = 0;
    if (!Covered(odometry_, a, b, gap, &i)) inc.missing_odometry_s += b - a;
    const double d_b = DistanceAt(b);
    const double ds = correction.distance_scale * (d_b - d_prev);
    d_prev = d_b;
    double dtheta = 0.0;
    if (Covered(imu_, a, b, gap, &i)) {
      if (options_.yaw_rate_samples == YawRateSamples::kIntervalMeans)  // (b > a: i + 1 exists)
        dtheta = imu_[i + 1].yaw_rate * (b - a);
      else
        dtheta = 0.5 * (YawRateAt(a) + YawRateAt(b)) * (b - a);  // trapezoid
      dtheta -= correction.yaw_rate_bias * (b - a);
    } else {
      inc.missing_imu_s += b - a;
    }
    // Guo eqs. (6)-(8) along the arc: chord along the mid-heading.
    const double chord = ds * Sinc(0.5 * dtheta);
    const double mid = yaw + 0.5 * dtheta;
    x += chord * std::cos(mid);
    y += chord * std::sin(mid);
    yaw += dtheta;
  }
  inc.distance_m = correction.distance_scale * (DistanceAt(t1) - DistanceAt(t0));
  inc.dyaw = yaw;
  inc.dx = x;
  inc.dy = y;

  // Covariance as one step of the totals (ds, dtheta, lateral) along the mid-heading.
  const double ds = inc.distance_m, dt = t1 - t0, ads = std::fabs(ds);
  double var_s = std::pow(n.distance_scale_sigma * ds, 2) + n.distance_noise_var_per_m * ads +
                 std::pow(options_.missing_speed_sigma_mps * inc.missing_odometry_s, 2);
  double var_yaw = std::pow(n.yaw_scale_sigma * yaw, 2) + std::pow(n.yaw_rate_bias_sigma * dt, 2) +
                   n.yaw_noise_var_per_s * dt + std::pow(n.yaw_sigma_per_m * ds, 2) +
                   std::pow(options_.missing_yaw_rate_sigma * inc.missing_imu_s, 2);
  const double var_lat = std::pow(n.lateral_sigma_per_m * ds, 2);
  const double phi = 0.5 * yaw, c = std::cos(phi), s = std::sin(phi);
  Eigen::Matrix3d G;
  G << c, -0.5 * ds * s, -s,  //
      s, 0.5 * ds * c, c,     //
      0.0, 1.0, 0.0;
  inc.covariance = G * Eigen::Vector3d(var_s, var_yaw, var_lat).asDiagonal() * G.transpose();

  if (inc.missing_odometry_s > 0.0 || inc.missing_imu_s > 0.0) {
    inc.status = MotionStatus::kDegraded;
    std::ostringstream m;
    m.precision(3);
    if (inc.missing_odometry_s > 0.0)
      m << "no odometry over " << inc.missing_odometry_s << " s (distance extrapolated)";
    if (inc.missing_imu_s > 0.0)
      m << (inc.missing_odometry_s > 0.0 ? "; " : "") << "no IMU data over " << inc.missing_imu_s
        << " s (yaw rate taken as 0)";
    inc.reason = m.str();
  }
  return inc;
}

Pose2 ComposePose(const Pose2& pose, const MotionIncrement& increment) {
  const double c = std::cos(pose.yaw), s = std::sin(pose.yaw);
  return Pose2{pose.x + c * increment.dx - s * increment.dy,
               pose.y + s * increment.dx + c * increment.dy, WrapAngle(pose.yaw + increment.dyaw)};
}

Eigen::Matrix3d ComposeCovariance(const Pose2& pose, const Eigen::Matrix3d& pose_covariance,
                                  const MotionIncrement& increment) {
  const double c = std::cos(pose.yaw), s = std::sin(pose.yaw);
  Eigen::Matrix3d J = Eigen::Matrix3d::Identity();
  J(0, 2) = -s * increment.dx - c * increment.dy;
  J(1, 2) = c * increment.dx - s * increment.dy;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  R(0, 0) = c;
  R(0, 1) = -s;
  R(1, 0) = s;
  R(1, 1) = c;
  const Eigen::Matrix3d P =
      J * pose_covariance * J.transpose() + R * increment.covariance * R.transpose();
  return 0.5 * (P + P.transpose());
}

}  // namespace gridloc
