// The simulated vehicle's route and motion: a random walk over the street graph, the lane line
// turned into straight pieces joined by circular arcs, a speed profile with bounded lateral
// acceleration, and the arc length over time. Map frame, metres, radians, seconds.
#pragma once

#include <cstdint>
#include <vector>

#include "host/sim/city.hpp"

namespace gridloc::sim {

// A piece of a path: straight (curvature 0) or a circular arc of signed curvature (1/m, left
// turns positive), from a start pose.
struct PathPiece {
  double s0 = 0.0, length = 0.0;
  double x0 = 0.0, y0 = 0.0, heading0 = 0.0;  // heading unwrapped along the path
  double curvature = 0.0;
  int road = -1;  // the street it lies on
};

class Path {
 public:
  // Straight on from the end (or from (x, y, heading) for the first piece).
  void Start(double x, double y, double heading);
  void AddLine(double length, int road);
  void AddArc(double curvature, double length, int road);

  double length() const {
    return pieces_.empty() ? 0.0 : pieces_.back().s0 + pieces_.back().length;
  }
  const std::vector<PathPiece>& pieces() const { return pieces_; }
  // Pose at arc length s, clamped to the path: position, unwrapped heading, curvature, road.
  void At(double s, double* x, double* y, double* heading, double* curvature = nullptr,
          int* road = nullptr) const;
  // End pose of the path so far.
  void End(double* x, double* y, double* heading) const;

 private:
  std::vector<PathPiece> pieces_;
  double sx_ = 0.0, sy_ = 0.0, sh_ = 0.0;
};

// A route through `city` at least `length` metres long, in the right lane (right-hand traffic),
// starting on an urban street. Turns take arcs of 9 m (right) or 14 m (left) radius.
Path PlanRoute(const City& city, uint64_t seed, double length);

// The arc length of the vehicle every 10 ms from t = 0, driving `path` from s_start until
// s_end or t_max, whichever comes first, at `cruise` m/s with slow-downs for curves
// (lateral acceleration <= 1.8 m/s^2, braking 1.3 m/s^2, accelerating 1.0 m/s^2).
struct Trajectory {
  static constexpr double kDt = 0.01;
  std::vector<double> s;
  double duration() const { return s.empty() ? 0.0 : (s.size() - 1) * kDt; }
  double SAt(double t) const;  // linear between samples, clamped
};
Trajectory Drive(const Path& path, double s_start, double s_end, double t_max, double cruise);

}  // namespace gridloc::sim
