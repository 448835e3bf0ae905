// The urban simulator behind `gridloc simulate`: a procedural city district, a vehicle route with
// wheel odometry, IMU, consumer GPS and multi-beam LiDAR, written as two KITTI-style runs.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <string>

#include "gridloc/beam_table.hpp"

namespace gridloc {

// Options of Simulate(). Lengths in metres, times in seconds, speeds as named. The output is a
// pure function of these options: the same options give the same bytes in every file, with any
// number of threads.
struct SimulatorOptions {
  // "tiny" (about 10 s of driving, for unit tests), "small" (about 1 min), "large" (at least
  // 10 km of driving per run, in a larger district).
  std::string scenario = "small";
  uint32_t seed = 1;

  // The LiDAR of each run: BeamTable::Vlp16(), Hdl64e() or Planar() (the tables the dataset
  // readers know by name; others are refused). Mounting height of the sensor above the road
  // surface z = 0 (Rohde §V: the map and the localization run used different sensor setups).
  BeamTable mapping_lidar = BeamTable::Vlp16();
  BeamTable localization_lidar = BeamTable::Vlp16();
  double mapping_height = 1.8;       // m, in [0.3, 5]
  double localization_height = 1.8;  // m, in [0.3, 5]

  // Share of the mapping run's parked cars that are moved, removed or added (a third each) by
  // the time of the localization run, in [0, 1] (Rohde §V: a map recorded two years before).
  double parked_change_share = 0.3;

  // LiDAR model. 0 selects the model's own value: firings per revolution (VLP-16 1800, HDL-64E
  // 2000, planar 1440) and maximum range (VLP-16 100 m, HDL-64E 120 m, planar 80 m).
  int azimuth_steps = 0;
  double max_range = 0.0;      // m
  double range_noise = 0.01;   // m, 1-sigma Gaussian range noise
  double dropout = 0.005;      // probability of no return, rising towards the maximum range
  double scan_rate_hz = 10.0;  // sweeps per second (one revolution per sweep)

  // Route. Cruise speed of each run drawn in [speed_min_kmh, speed_max_kmh]; the vehicle slows
  // down for turns (lateral acceleration <= 1.8 m/s^2) and speeds up again after them.
  double speed_min_kmh = 25.0;
  double speed_max_kmh = 30.0;
  // 0: the scenario's length of driving (tiny 10 s, small 60 s, large 10.3 km); else seconds.
  double duration_s = 0.0;
  // The localization run drives the same route, starting this far along it (m, >= 0).
  double localization_start_offset_m = 15.0;

  // Wheel odometry: distance scale error (fraction, 0.008 = the encoders count 0.8 % too far)
  // and white relative noise per 100 Hz increment (fraction).
  double odometry_scale_error = 0.008;
  double odometry_noise = 0.01;
  // IMU yaw rate: bias magnitude (deg/s; each run draws its own sign and 0.7..1.3 of it) and
  // white noise (deg/s, 1-sigma per 100 Hz sample).
  double imu_bias_deg_s = 0.3;
  double imu_noise_deg_s = 0.2;
  // Consumer GPS at 1 Hz: mean horizontal error (m), its correlation time (s), and the rate of
  // multipath jumps (15..40 m, lasting 3..20 s) per hour.
  double gps_error_m = 10.0;
  double gps_correlation_s = 120.0;
  double gps_jumps_per_hour = 6.0;

  // OpenMP threads for ray casting; 0: the OpenMP default.
  int threads = 0;
};

// Figures of one simulated run.
struct SimulationRunSummary {
  std::string run;            // "mapping" | "localization"
  std::string lidar;          // "vlp16" | "hdl64e" | "planar"
  double mount_height = 0.0;  // m
  int scans = 0;
  int64_t points = 0;
  double route_length_m = 0.0;  // driven (true) path length
  double duration_s = 0.0;
  double cruise_speed_kmh = 0.0;
  double open_stretch_m = 0.0;  // driven length along streets without buildings
  int turns = 0;                // heading changes of more than 30 degrees
  double gps_error_mean_m = 0.0;
  double gps_error_max_m = 0.0;
  double odometry_scale = 0.0;  // odometry distance over true distance
  double imu_bias_deg_s = 0.0;  // the bias drawn for this run (at the start)
  int parked_cars = 0;          // in the whole district
  int moving_vehicles = 0;      // in the whole district
  uint64_t bytes = 0;           // written to the run folder
  double seconds = 0.0;         // wall time of this run
};

// What Simulate() built and wrote.
struct SimulationSummary {
  std::string scenario;
  uint32_t seed = 0;
  double district_width_m = 0.0, district_height_m = 0.0;  // the street network's extent
  int intersections = 0;                                   // nodes where three or more streets meet
  int street_segments = 0;                                 // streets between nodes
  double street_length_m = 0.0;
  // Objects per kind: "buildings", "trees", "park_trees", "poles", "signs", "sidewalks",
  // "parked_cars" (mapping run), "bushes", "primitives".
  std::map<std::string, int> objects;
  int parked_cars_removed = 0, parked_cars_moved = 0, parked_cars_added = 0;
  double parked_change_share = 0.0;  // (removed + moved + added) / mapping run's parked cars
  SimulationRunSummary mapping, localization;
  double city_seconds = 0.0;  // building the district
  double seconds = 0.0;       // wall time of the whole call
};

// Simulates both runs of `options` and writes out_dir/mapping/ and out_dir/localization/, each a
// dataset in the KITTI odometry layout plus rings, sensor description and sensor logs (see
// docs/DATASET_LAYOUT.md). Scan files already in those folders are removed first. `progress`, if
// set, is called with a stage ("city", "mapping", "localization") and the fraction done in [0, 1].
// Throws Error(kInvalidArgument) for bad options and Error(kIo) when out_dir cannot be written.
SimulationSummary Simulate(
    const SimulatorOptions& options, const std::string& out_dir,
    const std::function<void(const std::string& stage, double fraction)>& progress = {});

}  // namespace gridloc
