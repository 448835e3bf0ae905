// Moving traffic: lane polylines from random walks and vehicle poses over time.
#include "host/sim/traffic.hpp"

#include <algorithm>
#include <cmath>

#include "host/sim/random.hpp"

namespace gridloc::sim {
namespace {

using Eigen::Vector2d;

Vector2d Right(const Vector2d& d) { return Vector2d(d.y(), -d.x()); }

}  // namespace

std::vector<Vehicle> MakeTraffic(const City& city, uint64_t seed, uint64_t run, double duration) {
  Rng rng(seed, kStreamTraffic, run);
  std::vector<double> cum_len{0.0};
  for (const Road& r : city.roads) cum_len.push_back(cum_len.back() + r.Length());
  const int count = static_cast<int>(cum_len.back() / 110.0);
  std::vector<Vehicle> out;
  out.reserve(count);
  for (int i = 0; i < count; ++i) {
    Vehicle v;
    // A road drawn by length, a direction, a lane.
    const double pick = rng.Uniform() * cum_len.back();
    int road =
        static_cast<int>(std::upper_bound(cum_len.begin(), cum_len.end(), pick) - cum_len.begin()) -
        1;
    road = std::clamp(road, 0, static_cast<int>(city.roads.size()) - 1);
    int from = rng.Chance(0.5) ? city.roads[road].a : city.roads[road].b;
    const int lane = rng.Int(city.roads[road].lanes);
    const double kind = rng.Uniform();
    ParkedCar& b = v.body;
    if (kind < 0.1) {  // truck or bus
      b.style = 3;
      b.length = rng.Uniform(8.0, 12.0);
      b.width = rng.Uniform(2.4, 2.55);
      b.height = rng.Uniform(3.0, 3.6);
      v.speed = rng.Uniform(6.0, 10.0);
    } else if (kind < 0.25) {
      b.style = 2;
      b.length = rng.Uniform(4.8, 5.5);
      b.width = rng.Uniform(1.9, 2.05);
      b.height = rng.Uniform(1.8, 2.3);
      v.speed = rng.Uniform(6.0, 12.0);
    } else {
      b.style = 0;
      b.length = rng.Uniform(3.8, 4.9);
      b.width = rng.Uniform(1.7, 1.9);
      b.height = rng.Uniform(1.4, 1.6);
      v.speed = rng.Uniform(6.0, 12.5);
    }
    b.reflectivity = static_cast<float>(rng.Uniform(0.1, 0.8));
    b.id = i;
    v.s0 = rng.Uniform() * city.roads[road].Length();
    // Random walk until the path covers the run.
    const double need = v.s0 + v.speed * duration + 20.0;
    double total = 0.0;
    while (total < need || v.pts.size() < 2) {
      const Road& r = city.roads[road];
      std::vector<Vector2d> pts = r.line;
      if (from != r.a) std::reverse(pts.begin(), pts.end());
      const double off = (std::min(lane, r.lanes - 1) + 0.5) * r.lane_width;
      for (size_t k = 0; k + 1 < pts.size(); ++k) {
        const Vector2d d = (pts[k + 1] - pts[k]).normalized();
        const Vector2d ends[2] = {pts[k] + off * Right(d), pts[k + 1] + off * Right(d)};
        for (const Vector2d& p : ends) {
          if (!v.pts.empty()) total += (p - v.pts.back()).norm();
          v.pts.push_back(p);
          v.cum.push_back(total);
        }
      }
      const int at = from == r.a ? r.b : r.a;
      const auto& options = city.node_roads[at];
      int next = road;
      if (options.size() > 1) {
        do {
          next = options[rng.Int(static_cast<int>(options.size()))];
        } while (next == road);
      }
      road = next;
      from = at;
    }
    out.push_back(std::move(v));
  }
  return out;
}

void VehiclePose(const Vehicle& v, double t, double* x, double* y, double* yaw) {
  const double s = std::clamp(v.s0 + v.speed * t, 0.0, v.cum.back());
  size_t k = static_cast<size_t>(std::upper_bound(v.cum.begin(), v.cum.end(), s) - v.cum.begin());
  k = std::clamp<size_t>(k, 1, v.pts.size() - 1);
  // Skip zero-length joints (both lane ends at one node).
  size_t a = k - 1;
  while (a > 0 && v.cum[k] - v.cum[a] < 1e-9) --a;
  const Vector2d d = v.pts[k] - v.pts[a];
  const double len = v.cum[k] - v.cum[a];
  const double w = len > 1e-9 ? (s - v.cum[a]) / len : 0.0;
  const Vector2d p = v.pts[a] + w * d;
  *x = p.x();
  *y = p.y();
  *yaw = std::atan2(d.y(), d.x());
}

void TrafficPrims(const std::vector<Vehicle>& traffic, double t, double x, double y, double radius,
                  std::vector<Prim>* out) {
  for (const Vehicle& v : traffic) {
    ParkedCar b = v.body;
    VehiclePose(v, t, &b.x, &b.y, &b.yaw);
    const double dx = b.x - x, dy = b.y - y;
    if (dx * dx + dy * dy > radius * radius) continue;
    AppendCarPrims(b, ObjectKind::kMovingVehicle, out);
  }
}

}  // namespace gridloc::sim
