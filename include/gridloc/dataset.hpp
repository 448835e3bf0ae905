// A log of scans with their stamps, trusted poses where known, and the vehicle's other sensors:
// one interface over KITTI sequences, simulated runs (`gridloc simulate`) and CARMEN logs.
#pragma once

#include <Eigen/Geometry>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "gridloc/types.hpp"
#include "gridloc/weighting.hpp"

namespace gridloc {

// Wheel odometry: the travelled distance as the encoders count it (scale error and noise
// included), cumulative from the start of the log.
struct OdometrySample {
  double stamp = 0.0;       // seconds
  double distance_m = 0.0;  // cumulative
  double speed_mps = 0.0;
};

// IMU yaw rate about the vehicle's z axis (bias and noise included).
struct ImuSample {
  double stamp = 0.0;
  double yaw_rate = 0.0;  // rad/s, counter-clockwise positive
};

// What an IMU sample's yaw rate is: the rate at its stamp (integrated by the trapezoid between
// samples), or the mean rate over the interval since the previous sample (an integrating gyro;
// the KITTI layout's imu.csv, docs/DATASET_LAYOUT.md), constant over that interval. Interval
// means taken as instantaneous rates lag half a sample: 5 ms at 100 Hz, the heading 0.09 deg
// behind through a turn at 0.3 rad/s.
enum class YawRateSamples { kInstantaneous, kIntervalMeans };

// A consumer GPS fix in the map frame (x east, y north, metres).
struct GpsFix {
  double stamp = 0.0;
  double x = 0.0, y = 0.0;
  double sigma_m = 10.0;  // the receiver's stated 1-sigma horizontal error
};

// A 2D pose in the map frame: metres and radians.
struct Pose2 {
  double x = 0.0, y = 0.0, yaw = 0.0;
};

// What a log states of its wheel odometry's and gyro's noise, as 1-sigma values (a spec sheet's
// figures, or a simulated run's own; sensor.txt in the KITTI layout, docs/DATASET_LAYOUT.md):
// each unset where the log says nothing. UseStatedNoise (localizer_presets.hpp) puts the values
// stated in place of the motion model's and the localizer's defaults. Distances in metres, angles
// in radians.
struct SensorNoise {
  std::optional<double> odometry_scale_sigma;      // fraction of the distance
  std::optional<double> odometry_noise_var_per_m;  // m^2 per metre (white encoder noise)
  std::optional<double> odometry_scale_walk;       // per sqrt(s): how the scale drifts
  std::optional<double> gyro_scale_sigma;          // fraction of the yaw change
  std::optional<double> gyro_bias_sigma;           // rad/s: the bias at the start
  std::optional<double> gyro_bias_walk;            // rad/s per sqrt(s): how the bias drifts
  std::optional<double> gyro_noise_density;        // rad per sqrt(s): angle random walk
  std::optional<double> yaw_sigma_per_m;           // rad per metre (wheel slip, uneven road)
  std::optional<double> lateral_sigma_per_m;       // m per metre (side slip)
};

// sensor.txt's key for each field of SensorNoise: the field's name.
struct SensorNoiseKey {
  const char* key;
  std::optional<double> SensorNoise::*field;
};
inline constexpr SensorNoiseKey kSensorNoiseKeys[] = {
    {"odometry_scale_sigma", &SensorNoise::odometry_scale_sigma},
    {"odometry_noise_var_per_m", &SensorNoise::odometry_noise_var_per_m},
    {"odometry_scale_walk", &SensorNoise::odometry_scale_walk},
    {"gyro_scale_sigma", &SensorNoise::gyro_scale_sigma},
    {"gyro_bias_sigma", &SensorNoise::gyro_bias_sigma},
    {"gyro_bias_walk", &SensorNoise::gyro_bias_walk},
    {"gyro_noise_density", &SensorNoise::gyro_noise_density},
    {"yaw_sigma_per_m", &SensorNoise::yaw_sigma_per_m},
    {"lateral_sigma_per_m", &SensorNoise::lateral_sigma_per_m}};

// Whether `noise` states any of its fields.
inline bool StatesAny(const SensorNoise& noise) {
  for (const SensorNoiseKey& k : kSensorNoiseKeys)
    if (noise.*k.field) return true;
  return false;
}

// `pose` followed by `increment` (expressed in the frame of `pose`).
Pose2 ComposePlanar(const Pose2& pose, const Pose2& increment);
// The increment from `from` to `to`, in the frame of `from` (the inverse of ComposePlanar).
Pose2 RelativePlanar(const Pose2& from, const Pose2& to);

class Dataset {
 public:
  virtual ~Dataset() = default;

  virtual std::string kind() const = 0;  // "kitti" | "sim" | "carmen"
  virtual const std::string& path() const = 0;
  virtual int size() const = 0;           // number of scans
  virtual double stamp(int k) const = 0;  // seconds, non-decreasing
  // Scan k in the sensor frame. Throws Error(kIo) for a missing or corrupt scan.
  virtual Scan ReadScan(int k) const = 0;
  // Whether trusted poses (ground truth, RTK, SLAM-corrected) are known.
  virtual bool has_poses() const = 0;
  // Pose of the sensor at scan k in the map frame (Error(kInvalidInput) without poses).
  virtual Eigen::Isometry3d T_map_sensor(int k) const = 0;
  // Weighting options that suit this sensor (beam table, mounting height, extractors).
  virtual WeightingOptions DefaultWeighting() const = 0;

  // The other sensors, empty where the log has none.
  virtual const std::vector<OdometrySample>& odometry() const { return no_odometry_; }
  virtual const std::vector<ImuSample>& imu() const { return no_imu_; }
  virtual const std::vector<GpsFix>& gps() const { return no_gps_; }
  // What imu()'s yaw rates are (instantaneous by default).
  virtual YawRateSamples imu_rates() const { return YawRateSamples::kInstantaneous; }
  // What the log states of its odometry's and gyro's noise (nothing by default).
  virtual const SensorNoise& sensor_noise() const { return no_noise_; }

 private:
  std::vector<OdometrySample> no_odometry_;
  std::vector<ImuSample> no_imu_;
  std::vector<GpsFix> no_gps_;
  SensorNoise no_noise_;
};

// Opens a dataset by what `path` is: a folder in the KITTI odometry layout (simulated runs use
// it too, with ring files, sensor.txt and the sensor CSVs), or a CARMEN log file (.log, .clf,
// optionally .gz or .bz2). Throws Error(kIo) when it is none of these or is malformed.
std::unique_ptr<Dataset> OpenDataset(const std::string& path);

}  // namespace gridloc
