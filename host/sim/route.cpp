// Route planning over the street graph, filleted lane paths, speed profile and time integration.
#include "host/sim/route.hpp"

#include <algorithm>
#include <cmath>

#include "host/sim/random.hpp"

namespace gridloc::sim {
namespace {

using Eigen::Vector2d;
constexpr double kPi = 3.14159265358979323846;
constexpr double kLateralAccel = 1.8;  // m/s^2
constexpr double kBrake = 1.3;
constexpr double kAccel = 1.0;

double Cross(const Vector2d& a, const Vector2d& b) { return a.x() * b.y() - a.y() * b.x(); }
Vector2d Right(const Vector2d& d) { return Vector2d(d.y(), -d.x()); }

struct LaneSegment {
  Vector2d q0, q1;
  int road;
};

}  // namespace

void Path::Start(double x, double y, double heading) {
  pieces_.clear();
  sx_ = x;
  sy_ = y;
  sh_ = heading;
}

void Path::End(double* x, double* y, double* heading) const {
  if (pieces_.empty()) {
    *x = sx_;
    *y = sy_;
    *heading = sh_;
    return;
  }
  At(length(), x, y, heading);
}

void Path::AddLine(double length, int road) {
  if (length <= 0.0) return;
  PathPiece p;
  End(&p.x0, &p.y0, &p.heading0);
  p.s0 = this->length();
  p.length = length;
  p.road = road;
  pieces_.push_back(p);
}

void Path::AddArc(double curvature, double length, int road) {
  if (length <= 0.0) return;
  PathPiece p;
  End(&p.x0, &p.y0, &p.heading0);
  p.s0 = this->length();
  p.length = length;
  p.curvature = curvature;
  p.road = road;
  pieces_.push_back(p);
}

void Path::At(double s, double* x, double* y, double* heading, double* curvature, int* road) const {
  if (pieces_.empty()) {
    *x = sx_;
    *y = sy_;
    *heading = sh_;
    if (curvature) *curvature = 0.0;
    if (road) *road = -1;
    return;
  }
  s = std::clamp(s, 0.0, length());
  // The last piece starting at or before s.
  auto it = std::upper_bound(pieces_.begin(), pieces_.end(), s,
                             [](double v, const PathPiece& p) { return v < p.s0; });
  const PathPiece& p = it == pieces_.begin() ? pieces_.front() : *(it - 1);
  const double u = std::min(s - p.s0, p.length);
  if (p.curvature == 0.0) {
    *x = p.x0 + u * std::cos(p.heading0);
    *y = p.y0 + u * std::sin(p.heading0);
    *heading = p.heading0;
  } else {
    const double k = p.curvature, h = p.heading0 + k * u;
    *x = p.x0 + (std::sin(h) - std::sin(p.heading0)) / k;
    *y = p.y0 - (std::cos(h) - std::cos(p.heading0)) / k;
    *heading = h;
  }
  if (curvature) *curvature = p.curvature;
  if (road) *road = p.road;
}

Path PlanRoute(const City& city, uint64_t seed, double length) {
  Rng rng(seed, kStreamRoute);
  // Start on an urban street with buildings on both sides, preferring the district's middle.
  std::vector<int> starts;
  for (size_t e = 0; e < city.roads.size(); ++e) {
    const Road& r = city.roads[e];
    const Vector2d mid = 0.5 * (city.nodes[r.a] + city.nodes[r.b]);
    if (r.cls == RoadClass::kStreet && r.left == Landuse::kUrban && r.right == Landuse::kUrban &&
        r.Length() > 90.0 && r.buildings >= 4 &&
        std::fabs(mid.x()) < 0.3 * (city.x_max - city.x_min) &&
        std::fabs(mid.y()) < 0.3 * (city.y_max - city.y_min))
      starts.push_back(static_cast<int>(e));
  }
  if (starts.empty())
    for (size_t e = 0; e < city.roads.size(); ++e) starts.push_back(static_cast<int>(e));
  int road = starts[rng.Int(static_cast<int>(starts.size()))];
  int from = rng.Chance(0.5) ? city.roads[road].a : city.roads[road].b;

  // Random walk without U-turns, preferring straight on and streets driven least.
  std::vector<int> visits(city.roads.size(), 0);
  std::vector<std::pair<int, int>> legs;  // (road, node it starts from)
  double total = 0.0;
  while (total < length + 150.0) {
    legs.push_back({road, from});
    ++visits[road];
    const Road& r = city.roads[road];
    total += r.Length();
    const int at = from == r.a ? r.b : r.a;
    const Vector2d d_in = -r.OutDir(at);
    std::vector<int> options;
    std::vector<double> weights;
    for (int f : city.node_roads[at]) {
      if (f == road && city.node_roads[at].size() > 1) continue;
      const Road& rf = city.roads[f];
      const Vector2d d_out = rf.OutDir(at);
      const double turn = std::atan2(Cross(d_in, d_out), d_in.dot(d_out));
      double w = std::fabs(turn) < kPi / 6.0 ? 2.5 : 1.0;
      if (rf.left != Landuse::kUrban && rf.right != Landuse::kUrban) w *= 1.5;
      w /= (1.0 + 3.0 * visits[f]) * (1.0 + 3.0 * visits[f]);
      options.push_back(f);
      weights.push_back(w);
    }
    double sum = 0.0;
    for (double w : weights) sum += w;
    double pick = rng.Uniform() * sum;
    size_t k = 0;
    while (k + 1 < options.size() && pick >= weights[k]) pick -= weights[k++];
    road = options[k];
    from = at;
  }

  // The right lane's line: every centreline segment offset to the right in travel direction.
  std::vector<LaneSegment> lane;
  for (const auto& [e, start] : legs) {
    const Road& r = city.roads[e];
    std::vector<Vector2d> pts = r.line;
    if (start != r.a) std::reverse(pts.begin(), pts.end());
    const double off = (r.lanes - 0.5) * r.lane_width;
    for (size_t k = 0; k + 1 < pts.size(); ++k) {
      const Vector2d d = (pts[k + 1] - pts[k]).normalized();
      lane.push_back({pts[k] + off * Right(d), pts[k + 1] + off * Right(d), e});
    }
  }
  // Corners where consecutive lane lines meet.
  std::vector<Vector2d> poly{lane.front().q0};
  std::vector<int> poly_road{lane.front().road};
  for (size_t k = 0; k + 1 < lane.size(); ++k) {
    const LaneSegment& a = lane[k];
    const LaneSegment& b = lane[k + 1];
    const Vector2d da = (a.q1 - a.q0).normalized(), db = (b.q1 - b.q0).normalized();
    const double den = Cross(da, db);
    Vector2d corner;
    if (std::fabs(den) < 1e-3) {
      corner = 0.5 * (a.q1 + b.q0);
    } else {
      const double t = Cross(b.q0 - a.q0, db) / den;
      corner = a.q0 + t * da;
    }
    poly.push_back(corner);
    poly_road.push_back(b.road);
  }
  poly.push_back(lane.back().q1);

  // Straight pieces joined by arcs tangent to both lines at each corner.
  Path path;
  const size_t n = poly.size();
  Vector2d d0 = (poly[1] - poly[0]).normalized();
  path.Start(poly[0].x(), poly[0].y(), std::atan2(d0.y(), d0.x()));
  double prev_tangent = 0.0;  // consumed at the start of the current segment
  for (size_t i = 1; i + 1 < n; ++i) {
    const Vector2d din = (poly[i] - poly[i - 1]).normalized();
    const Vector2d dout = (poly[i + 1] - poly[i]).normalized();
    const double len_in = (poly[i] - poly[i - 1]).norm();
    const double len_out = (poly[i + 1] - poly[i]).norm();
    const double turn = std::atan2(Cross(din, dout), din.dot(dout));
    const int road_in = poly_road[i - 1];
    const double a = std::fabs(turn);
    double tangent = 0.0, radius = 0.0;
    if (a > 1e-6) {
      radius = a > kPi / 6.0 ? (turn < 0.0 ? 9.0 : 14.0) : 100.0;
      tangent = radius * std::tan(0.5 * a);
      const double room_in = (i == 1 ? 0.9 : 0.5) * len_in;
      const double room_out = (i + 2 == n ? 0.9 : 0.5) * len_out;
      tangent = std::min({tangent, room_in, room_out});
      radius = tangent / std::tan(0.5 * a);
    }
    path.AddLine(len_in - prev_tangent - tangent, road_in);
    if (tangent > 0.0) path.AddArc((turn > 0.0 ? 1.0 : -1.0) / radius, radius * a, poly_road[i]);
    prev_tangent = tangent;
  }
  path.AddLine((poly[n - 1] - poly[n - 2]).norm() - prev_tangent, poly_road[n - 2]);
  return path;
}

double Trajectory::SAt(double t) const {
  if (s.empty()) return 0.0;
  const double f = t / kDt;
  if (f <= 0.0) return s.front();
  const size_t k = static_cast<size_t>(f);
  if (k + 1 >= s.size()) return s.back();
  const double w = f - k;
  return s[k] + w * (s[k + 1] - s[k]);
}

Trajectory Drive(const Path& path, double s_start, double s_end, double t_max, double cruise) {
  s_end = std::min(s_end, path.length());
  const double ds = 0.1;
  const int m = std::max(2, static_cast<int>(std::ceil((s_end - s_start) / ds)) + 1);
  std::vector<double> v(m);
  for (int i = 0; i < m; ++i) {
    double x, y, h, k;
    path.At(s_start + i * ds, &x, &y, &h, &k);
    v[i] = k == 0.0 ? cruise : std::min(cruise, std::sqrt(kLateralAccel / std::fabs(k)));
  }
  for (int i = m - 2; i >= 0; --i)
    v[i] = std::min(v[i], std::sqrt(v[i + 1] * v[i + 1] + 2.0 * kBrake * ds));
  for (int i = 1; i < m; ++i)
    v[i] = std::min(v[i], std::sqrt(v[i - 1] * v[i - 1] + 2.0 * kAccel * ds));
  const auto speed = [&](double s) {
    const double f = std::clamp((s - s_start) / ds, 0.0, m - 1.0);
    const int i = std::min(static_cast<int>(f), m - 2);
    const double w = f - i;
    return v[i] + w * (v[i + 1] - v[i]);
  };
  Trajectory tr;
  double s = s_start;
  tr.s.push_back(s);
  const int sub = 10;
  const double h = Trajectory::kDt / sub;
  while (tr.duration() + 0.5 * Trajectory::kDt < t_max) {
    double next = s;
    for (int k = 0; k < sub; ++k) {  // midpoint rule on ds/dt = v(s)
      const double mid = next + 0.5 * h * speed(next);
      next += h * speed(mid);
    }
    if (next > s_end) break;  // the path ends: stop at the last full sample
    s = next;
    tr.s.push_back(s);
  }
  return tr;
}

}  // namespace gridloc::sim
