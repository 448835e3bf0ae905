// The motion model of Guo §IV-B eqs. (6)-(8): the pose increment between two timestamps from the
// cumulative wheel distance and the IMU yaw rate, with a covariance growing with both.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "gridloc/dataset.hpp"

namespace gridloc {

// Noise of the motion model, as 1-sigma values. Distances in metres, angles in radians.
// Per increment of distance ds, yaw change dtheta over dt seconds:
//   var(ds)      = (distance_scale_sigma ds)^2 + distance_noise_var_per_m |ds|
//   var(dtheta)  = (yaw_scale_sigma dtheta)^2 + (yaw_rate_bias_sigma dt)^2
//                  + yaw_noise_var_per_s dt + (yaw_sigma_per_m ds)^2
//   var(lateral) = (lateral_sigma_per_m ds)^2   (side slip, across the direction of travel)
struct MotionNoise {
  double distance_scale_sigma = 0.02;      // fraction of the distance (encoder scale error)
  double distance_noise_var_per_m = 1e-4;  // m^2 per metre (white encoder noise)
  double yaw_scale_sigma = 0.02;           // fraction of the yaw change (gyro scale error)
  double yaw_rate_bias_sigma = 0.0105;     // rad/s (0.6 deg/s: an uncalibrated MEMS gyro)
  double yaw_noise_var_per_s = 1.2e-5;     // rad^2 per second (angle random walk)
  double yaw_sigma_per_m = 0.001;          // rad per metre (wheel slip, uneven road)
  double lateral_sigma_per_m = 0.01;       // m per metre (side slip)
};

struct MotionModelOptions {
  MotionNoise noise;
  // What the IMU samples' yaw rates are (Dataset::imu_rates).
  YawRateSamples yaw_rate_samples = YawRateSamples::kInstantaneous;
  // A gap between consecutive samples of one stream longer than this (seconds) counts as
  // missing data, as does an interval reaching outside the stream.
  double max_sample_gap_s = 0.25;
  // Over missing odometry the distance is extrapolated with the speed of the nearest sample and
  // its variance grows by (missing_speed_sigma_mps * missing time)^2; over missing IMU data the
  // yaw rate is taken as 0 and the yaw variance grows by (missing_yaw_rate_sigma * time)^2.
  double missing_speed_sigma_mps = 3.0;
  double missing_yaw_rate_sigma = 0.35;  // rad/s (20 deg/s)
};

// kOk: both streams cover the interval. kDegraded: part of it was bridged (see `reason`); the
// increment is an extrapolation and its covariance says so.
enum class MotionStatus { kOk, kDegraded };
const char* MotionStatusName(MotionStatus status);

// The vehicle's motion from t0 to t1, in the frame of the pose at t0 (x forward, y left).
struct MotionIncrement {
  double t0 = 0.0, t1 = 0.0;  // seconds
  double distance_m = 0.0;    // delta s: the (signed) distance travelled along the path
  double dyaw = 0.0;          // delta theta = integral of the yaw rate (rad)
  double dx = 0.0, dy = 0.0;  // position at t1 in the frame of the pose at t0 (m)
  // Covariance of (dx, dy, dyaw) in the frame of the pose at t0 (m^2, m rad, rad^2).
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  MotionStatus status = MotionStatus::kOk;
  double missing_odometry_s = 0.0;  // time of the interval without odometry
  double missing_imu_s = 0.0;       // time of the interval without IMU data
  std::string reason;               // why degraded; empty when kOk
};

// Known errors of the streams, taken out while integrating: the gyro's yaw-rate bias (rad/s)
// is subtracted from every sample's rate, and the wheel distance is multiplied by
// distance_scale. (Taking the bias out of the total yaw change alone would leave x, y
// integrated along the biased heading: over an outage of 20 s at 10 m/s with a bias of
// 0.3 deg/s that is 10.5 m to the side of the 200 m.)
struct MotionCorrection {
  double yaw_rate_bias = 0.0;   // rad/s
  double distance_scale = 1.0;  // true distance per measured distance
};

class MotionModel {
 public:
  // Copies the streams. Throws Error(kInvalidArgument) for stamps that decrease, non-finite
  // values or negative noise parameters. Empty streams are allowed (every increment is then
  // degraded).
  MotionModel(std::vector<OdometrySample> odometry, std::vector<ImuSample> imu,
              const MotionModelOptions& options = {});

  const MotionModelOptions& options() const { return options_; }
  const std::vector<OdometrySample>& odometry() const { return odometry_; }
  const std::vector<ImuSample>& imu() const { return imu_; }

  // The cumulative wheel distance at time t, linearly interpolated (m). Outside the stream it is
  // extrapolated with the speed of the end sample; an empty stream gives 0.
  double DistanceAt(double t) const;

  // Guo eqs. (6)-(8) from t0 to t1 (seconds): delta s from the interpolated cumulative distance,
  // delta theta as the trapezoidal integral of the linearly interpolated yaw rate (of the
  // samples' interval means, each constant over its interval, with kIntervalMeans), and x, y
  // integrated along the path over the sub-intervals between samples, each step along its
  // mid-heading theta + dtheta/2 with the chord length ds * sinc(dtheta/2) (exact for constant
  // curvature, Guo's ds for small dtheta). Throws Error(kInvalidArgument) when t1 < t0 (time
  // going backwards) or a time is not finite; missing data gives a kDegraded increment.
  MotionIncrement Increment(double t0, double t1) const;
  // The same increment with its covariance from `noise` in place of options().noise (a caller
  // that has estimated the gyro bias or the distance scale knows them better than the model).
  MotionIncrement Increment(double t0, double t1, const MotionNoise& noise) const;
  // The same with the streams' known errors taken out (MotionCorrection) before the integration;
  // its covariance is that of the corrected totals. Over missing IMU data the rate is still
  // taken as 0 (no gyro, no gyro bias).
  MotionIncrement Increment(double t0, double t1, const MotionNoise& noise,
                            const MotionCorrection& correction) const;

 private:
  double YawRateAt(double t) const;

  std::vector<OdometrySample> odometry_;
  std::vector<ImuSample> imu_;
  MotionModelOptions options_;
};

// The pose reached by applying `increment` at `pose` (map frame).
Pose2 ComposePose(const Pose2& pose, const MotionIncrement& increment);
// The covariance of ComposePose(pose, increment) given the covariance of `pose` (x, y, yaw in
// the map frame): J_pose P J_pose^T + R Q R^T with R the rotation of the pose's heading.
Eigen::Matrix3d ComposeCovariance(const Pose2& pose, const Eigen::Matrix3d& pose_covariance,
                                  const MotionIncrement& increment);
// Wraps an angle to (-pi, pi].
double WrapAngle(double angle);

}  // namespace gridloc
