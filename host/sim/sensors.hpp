// The simulated vehicle's other sensors along a trajectory: ground truth and wheel odometry at
// 100 Hz, IMU yaw rate at 100 Hz, consumer GPS at 1 Hz. Map frame, metres, radians, seconds.
#pragma once

#include <cstdint>
#include <vector>

#include "gridloc/dataset.hpp"
#include "host/sim/route.hpp"

namespace gridloc::sim {

struct TruthSample {
  double stamp = 0.0;
  double x = 0.0, y = 0.0, yaw = 0.0;  // yaw wrapped to (-pi, pi]
};

struct SensorModel {
  double odometry_scale_error = 0.008;  // fraction
  double odometry_noise = 0.01;         // fraction per increment, 1-sigma
  double imu_bias_deg_s = 0.3;          // magnitude
  double imu_noise_deg_s = 0.2;         // 1-sigma per sample
  double imu_bias_walk_deg_s = 0.002;   // per sqrt(s): the bias's random walk
  double gps_error_m = 10.0;            // mean horizontal error
  double gps_correlation_s = 120.0;
  double gps_jumps_per_hour = 6.0;
};

struct SensorLogs {
  std::vector<TruthSample> truth;
  std::vector<OdometrySample> odometry;
  std::vector<ImuSample> imu;
  std::vector<GpsFix> gps;
  double imu_bias0_deg_s = 0.0;  // the bias drawn at the start
  double gps_error_mean_m = 0.0, gps_error_max_m = 0.0;
  double odometry_scale = 1.0;  // final odometry distance over the true distance
};

// Samples every sensor at the trajectory's 10 ms steps (GPS every 100th). The IMU reports the
// mean yaw rate over the last step plus a slowly wandering bias and white noise; odometry counts
// each step's distance with the scale error and relative noise; the GPS error is a
// Gauss-Markov magnitude around gps_error_m in a slowly turning direction, plus white noise and
// occasional multipath jumps.
SensorLogs SimulateSensors(const Path& path, const Trajectory& trajectory, const SensorModel& model,
                           uint64_t seed, uint64_t run);

// The noise of these sensors as a log states it (Dataset::sensor_noise; written to sensor.txt):
// the odometry's scale error as its sigma, its relative noise per 10 ms step as a variance per
// metre at max_speed_mps (the run's top speed; less at lower speeds), the IMU's bias magnitude as
// its sigma, its bias walk, its white noise per sample as a noise density; no scale walk, gyro
// scale error, per-metre yaw noise or side slip (the simulated vehicle has none).
SensorNoise StatedNoise(const SensorModel& model, double max_speed_mps);

}  // namespace gridloc::sim
