// Moving traffic of the simulator: cars, vans and trucks driving the lanes of the street graph
// at constant speed along random walks (no U-turns). Map frame, metres, seconds.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "host/sim/city.hpp"

namespace gridloc::sim {

struct Vehicle {
  ParkedCar body;       // dimensions, style (3: truck) and reflectivity; the pose is set per time
  double speed = 10.0;  // m/s
  double s0 = 0.0;      // position along `pts` at t = 0
  std::vector<Eigen::Vector2d> pts;  // lane polyline
  std::vector<double> cum;           // arc length at each point
};

// About one vehicle per 110 m of street, each on its own random walk long enough for
// `duration` seconds.
std::vector<Vehicle> MakeTraffic(const City& city, uint64_t seed, uint64_t run, double duration);

// The vehicle's footprint centre and heading at time t (clamped to its path).
void VehiclePose(const Vehicle& v, double t, double* x, double* y, double* yaw);

// The surfaces of the vehicles within `radius` of (x, y) at time t.
void TrafficPrims(const std::vector<Vehicle>& traffic, double t, double x, double y, double radius,
                  std::vector<Prim>* out);

}  // namespace gridloc::sim
