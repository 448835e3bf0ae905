// LocalizerOptions that suit a dataset's sensor: the defaults (tuned on simulated VLP-16 runs)
// for 3D LiDAR logs, a lower acceptance threshold for the 2D laser scans of CARMEN logs.
#pragma once

#include "gridloc/dataset.hpp"
#include "gridloc/localizer.hpp"
#include "gridloc/motion_model.hpp"

namespace gridloc {

// The acceptance threshold of a match (Guo eq. 10 measurement) for CARMEN 2D laser logs.
// Measured on freiburg-campus-corrected against the map of its first half (every 4th scan of
// the second half, at the corrected pose, points within 50 m): median 0.45, lower quartile 0.22
// over all 251 scans; median 0.67, 5th percentile 0.22 over the 127 within 5 m of a first-half
// pose. A planar scan has 100-250 weighted points, and where the route leaves the mapped places
// many of them hit structure the map never saw, so the VLP-16 threshold (0.35, where the true
// pose scores 0.62-0.97) rejects correct matches until the tracker is lost (frame 1069 of the
// second half, 0.2 m off); 0.2 tracks to frame 1430. The measurement does not separate wrong
// poses a few metres off for such scans (their best score in a 1 m window reaches 0.5-0.7
// along parallel walls), so it guards the tracker's +-1 m window rather than global integrity;
// started 8 m off (scans 1849 and 1242), the tracker still tracks no frame and is lost after 10.
constexpr double kPlanarLaserMinMeasurement = 0.2;

// The least merged points (0.2 m cells) for a branch-and-bound (re)localization of a planar scan:
// a 360-beam scan of the Freiburg campus merges into 100-250 points, below the 3D default (200).
constexpr int kPlanarLaserMinInitPoints = 60;
// Planar scans are weak evidence for a search over tens of metres and all headings: on the
// Freiburg second half the defaults (distinct modes up to 0.8 of the best, two agreeing attempts)
// relocalized once 23 m and 67 degrees off; these accept only a clearer best confirmed three times.
constexpr double kPlanarLaserMaxPeakRatio = 0.7;
constexpr int kPlanarLaserConfirmations = 3;

// LocalizerOptions{} for every dataset kind except "carmen", which gets
// min_measurement = kPlanarLaserMinMeasurement, init.min_points = kPlanarLaserMinInitPoints,
// init.max_peak_ratio = kPlanarLaserMaxPeakRatio and kPlanarLaserConfirmations confirmations. The
// sensor range stays 50 m: on the Freiburg log 80 m (the SICK's reach) changes the measurement at
// the true pose by under 0.01.
LocalizerOptions LocalizerOptionsFor(const Dataset& dataset);

// What a log states of its sensors in place of the defaults: each noise value it states
// (Dataset::sensor_noise) for the motion model's terms (yaw_noise_var_per_s as
// gyro_noise_density^2) and the localizer's gyro-bias and odometry-scale walks, and its IMU's
// rates as it says they are (Dataset::imu_rates). Not the default: `gridloc localize
// --stated-noise on` calls it. The defaults are 10-100x the simulated sensors' noise in
// variance, a margin that also covers match errors the filters take as independent when they are
// not. Measured on the large simulated run with the simulator's own noise and interval means
// (bench/RESULTS.md): `ml`'s dead reckoning through 15 outages of 20 s ended 0.15 m off on
// average, 0.27 m at most, reporting 0.24 m and 0.18 deg, all 15 ends within 3 sigma (the
// defaults: 0.28 and 0.66 m, reporting 2.17 m and 1.59 deg), and it tracked again 1.7 frames after
// each (22); its whole run is as before. Over the whole run `fmt` and `fused` lost 571 and 804
// frames (48 and 45) in the fields, and after an outage took about 128 frames to track again (21).
void UseStatedNoise(const Dataset& dataset, MotionModelOptions* motion,
                    LocalizerOptions* localizer);

}  // namespace gridloc
