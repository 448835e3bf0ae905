// Ground truth, wheel odometry, IMU yaw rate and GPS along a simulated trajectory.
#include "host/sim/sensors.hpp"

#include <algorithm>
#include <cmath>

#include "host/sim/random.hpp"

namespace gridloc::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

double Wrap(double a) {
  a = std::fmod(a + kPi, 2.0 * kPi);
  if (a <= 0.0) a += 2.0 * kPi;
  return a - kPi;
}

}  // namespace

SensorNoise StatedNoise(const SensorModel& model, double max_speed_mps) {
  const double dt = Trajectory::kDt;
  SensorNoise n;
  n.odometry_scale_sigma = std::fabs(model.odometry_scale_error);
  n.odometry_noise_var_per_m = model.odometry_noise * model.odometry_noise * max_speed_mps * dt;
  n.odometry_scale_walk = 0.0;
  n.gyro_scale_sigma = 0.0;
  n.gyro_bias_sigma = model.imu_bias_deg_s * kDeg;
  n.gyro_bias_walk = model.imu_bias_walk_deg_s * kDeg;
  n.gyro_noise_density = model.imu_noise_deg_s * kDeg * std::sqrt(dt);
  n.yaw_sigma_per_m = 0.0;
  n.lateral_sigma_per_m = 0.0;
  return n;
}

SensorLogs SimulateSensors(const Path& path, const Trajectory& trajectory, const SensorModel& model,
                           uint64_t seed, uint64_t run) {
  SensorLogs logs;
  const size_t n = trajectory.s.size();
  const double dt = Trajectory::kDt;
  std::vector<double> heading(n), xs(n), ys(n);
  for (size_t k = 0; k < n; ++k) path.At(trajectory.s[k], &xs[k], &ys[k], &heading[k]);

  // Ground truth.
  logs.truth.resize(n);
  for (size_t k = 0; k < n; ++k) logs.truth[k] = {k * dt, xs[k], ys[k], Wrap(heading[k])};

  // Wheel odometry: distance increments with the scale error and relative noise.
  Rng odo(seed, kStreamOdometry, run);
  logs.odometry.resize(n);
  double dist = 0.0;
  for (size_t k = 0; k < n; ++k) {
    double inc = 0.0;
    if (k > 0) {
      const double true_inc = trajectory.s[k] - trajectory.s[k - 1];
      inc = std::max(
          0.0, true_inc * (1.0 + model.odometry_scale_error + model.odometry_noise * odo.Normal()));
    } else if (n > 1) {
      inc = (trajectory.s[1] - trajectory.s[0]) * (1.0 + model.odometry_scale_error);
    }
    if (k > 0) dist += inc;
    logs.odometry[k] = {k * dt, dist, inc / dt};
  }
  const double true_len = n > 1 ? trajectory.s.back() - trajectory.s.front() : 0.0;
  logs.odometry_scale = true_len > 0.0 ? dist / true_len : 1.0;

  // IMU yaw rate: mean rate over the last step + bias (random walk) + white noise.
  Rng imu(seed, kStreamImu, run);
  const double sign = imu.Chance(0.5) ? 1.0 : -1.0;
  double bias = sign * model.imu_bias_deg_s * imu.Uniform(0.7, 1.3) * kDeg;
  logs.imu_bias0_deg_s = bias / kDeg;
  const double bias_walk = model.imu_bias_walk_deg_s * kDeg * std::sqrt(dt);  // per sample
  logs.imu.resize(n);
  for (size_t k = 0; k < n; ++k) {
    double rate = 0.0;
    if (n > 1) {
      const size_t a = k > 0 ? k - 1 : 0, b = k > 0 ? k : 1;
      rate = (heading[b] - heading[a]) / dt;
    }
    if (k > 0) bias += bias_walk * imu.Normal();
    logs.imu[k] = {k * dt, rate + bias + model.imu_noise_deg_s * kDeg * imu.Normal()};
  }

  // GPS at 1 Hz.
  Rng gps(seed, kStreamGps, run);
  const double mu = model.gps_error_m;
  const double tau = std::max(model.gps_correlation_s, 1.0);
  const double phi = std::exp(-1.0 / tau);
  double mag = mu + 0.2 * mu * gps.Normal();
  double dir = gps.Uniform(0.0, 2.0 * kPi);
  double jump_left = 0.0, jump_x = 0.0, jump_y = 0.0;
  double sum = 0.0;
  for (size_t k = 0; k < n; k += 100) {
    if (k > 0) {
      mag = mu + (mag - mu) * phi + 0.2 * mu * std::sqrt(1.0 - phi * phi) * gps.Normal();
      dir += std::sqrt(2.0 / tau) * gps.Normal();
      jump_left -= 1.0;
    }
    const double m = std::max(mag, 0.05 * mu);
    if (jump_left <= 0.0 && gps.Chance(model.gps_jumps_per_hour / 3600.0)) {
      const double jm = gps.Uniform(15.0, 40.0), jd = gps.Uniform(0.0, 2.0 * kPi);
      jump_x = jm * std::cos(jd);
      jump_y = jm * std::sin(jd);
      jump_left = gps.Uniform(3.0, 20.0);
    }
    const bool jumping = jump_left > 0.0;
    const double ex = m * std::cos(dir) + (jumping ? jump_x : 0.0) + 0.05 * mu * gps.Normal();
    const double ey = m * std::sin(dir) + (jumping ? jump_y : 0.0) + 0.05 * mu * gps.Normal();
    logs.gps.push_back({k * dt, xs[k] + ex, ys[k] + ey, mu});
    const double e = std::sqrt(ex * ex + ey * ey);
    sum += e;
    logs.gps_error_max_m = std::max(logs.gps_error_max_m, e);
  }
  logs.gps_error_mean_m = logs.gps.empty() ? 0.0 : sum / logs.gps.size();
  return logs;
}

}  // namespace gridloc::sim
