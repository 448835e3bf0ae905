// LocalizerOptions per dataset kind (see gridloc/localizer_presets.hpp for the measurements).
#include "gridloc/localizer_presets.hpp"

namespace gridloc {

LocalizerOptions LocalizerOptionsFor(const Dataset& dataset) {
  LocalizerOptions options;
  if (dataset.kind() == "carmen") {
    options.min_measurement = kPlanarLaserMinMeasurement;
    options.init.min_points = kPlanarLaserMinInitPoints;
    options.init.max_peak_ratio = kPlanarLaserMaxPeakRatio;
    options.init_confirmations = kPlanarLaserConfirmations;
  }
  return options;
}

void UseStatedNoise(const Dataset& dataset, MotionModelOptions* motion,
                    LocalizerOptions* localizer) {
  const SensorNoise& stated = dataset.sensor_noise();
  motion->yaw_rate_samples = dataset.imu_rates();
  MotionNoise& n = motion->noise;
  n.distance_scale_sigma = stated.odometry_scale_sigma.value_or(n.distance_scale_sigma);
  n.distance_noise_var_per_m = stated.odometry_noise_var_per_m.value_or(n.distance_noise_var_per_m);
  n.yaw_scale_sigma = stated.gyro_scale_sigma.value_or(n.yaw_scale_sigma);
  n.yaw_rate_bias_sigma = stated.gyro_bias_sigma.value_or(n.yaw_rate_bias_sigma);
  if (stated.gyro_noise_density)
    n.yaw_noise_var_per_s = *stated.gyro_noise_density * *stated.gyro_noise_density;
  n.yaw_sigma_per_m = stated.yaw_sigma_per_m.value_or(n.yaw_sigma_per_m);
  n.lateral_sigma_per_m = stated.lateral_sigma_per_m.value_or(n.lateral_sigma_per_m);
  localizer->gyro_bias_walk = stated.gyro_bias_walk.value_or(localizer->gyro_bias_walk);
  localizer->odometry_scale_walk =
      stated.odometry_scale_walk.value_or(localizer->odometry_scale_walk);
}

}  // namespace gridloc
