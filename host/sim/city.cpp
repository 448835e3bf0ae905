// Procedural city district: street graph on jittered irregular lines with removed edges, a
// diagonal avenue, bent streets, a park and a field band with an arterial; then sidewalks,
// buildings (collision-checked against streets and each other), trees, poles, signs, parked cars.
#include "host/sim/city.hpp"

#include <algorithm>
#include <cmath>

#include "host/sim/random.hpp"

namespace gridloc::sim {
namespace {

using Eigen::Vector2d;
constexpr double kPi = 3.14159265358979323846;

double Cross(const Vector2d& a, const Vector2d& b) { return a.x() * b.y() - a.y() * b.x(); }
Vector2d Left(const Vector2d& d) { return Vector2d(-d.y(), d.x()); }

// An oriented rectangle for placement checks.
struct Obb {
  double cx, cy, c, s, hx, hy;
  bool building;
};

Obb MakeObb(const Vector2d& centre, double yaw, double length, double width, bool building) {
  return {centre.x(),   centre.y(),  std::cos(yaw), std::sin(yaw),
          0.5 * length, 0.5 * width, building};
}

// Separating-axis overlap of two rectangles, each grown by `margin` (negative: may touch).
bool Overlap(const Obb& a, const Obb& b, double margin) {
  const double tx = b.cx - a.cx, ty = b.cy - a.cy;
  const double axes[4][2] = {{a.c, a.s}, {-a.s, a.c}, {b.c, b.s}, {-b.s, b.c}};
  for (const auto& ax : axes) {
    const double ra =
        a.hx * std::fabs(a.c * ax[0] + a.s * ax[1]) + a.hy * std::fabs(-a.s * ax[0] + a.c * ax[1]);
    const double rb =
        b.hx * std::fabs(b.c * ax[0] + b.s * ax[1]) + b.hy * std::fabs(-b.s * ax[0] + b.c * ax[1]);
    if (std::fabs(tx * ax[0] + ty * ax[1]) > ra + rb + 2.0 * margin) return false;
  }
  return true;
}

// Rectangles in a coarse uniform grid for overlap queries.
class PlacementIndex {
 public:
  PlacementIndex(double x0, double y0, double x1, double y1, double cell)
      : x0_(x0), y0_(y0), cell_(cell) {
    nx_ = static_cast<int>(std::ceil((x1 - x0) / cell)) + 1;
    ny_ = static_cast<int>(std::ceil((y1 - y0) / cell)) + 1;
    cells_.resize(static_cast<size_t>(nx_) * ny_);
  }
  void Add(const Obb& o) {
    const int id = static_cast<int>(items_.size());
    items_.push_back(o);
    stamp_.push_back(0);
    ForCells(o, 0.0, [&](std::vector<int>& c) { c.push_back(id); });
  }
  // Whether `o` overlaps any stored rectangle: corridors with `road_margin`, buildings with
  // `building_margin`.
  bool Collides(const Obb& o, double road_margin, double building_margin) {
    ++query_;
    bool hit = false;
    ForCells(o, std::max(road_margin, building_margin), [&](std::vector<int>& c) {
      for (int id : c) {
        if (hit || stamp_[id] == query_) continue;
        stamp_[id] = query_;
        const Obb& q = items_[id];
        if (Overlap(o, q, q.building ? building_margin : road_margin)) hit = true;
      }
    });
    return hit;
  }

 private:
  template <typename F>
  void ForCells(const Obb& o, double grow, F&& fn) {
    const double ex = std::fabs(o.c) * o.hx + std::fabs(o.s) * o.hy + grow;
    const double ey = std::fabs(o.s) * o.hx + std::fabs(o.c) * o.hy + grow;
    const int i0 = std::clamp(static_cast<int>(std::floor((o.cx - ex - x0_) / cell_)), 0, nx_ - 1);
    const int i1 = std::clamp(static_cast<int>(std::floor((o.cx + ex - x0_) / cell_)), 0, nx_ - 1);
    const int j0 = std::clamp(static_cast<int>(std::floor((o.cy - ey - y0_) / cell_)), 0, ny_ - 1);
    const int j1 = std::clamp(static_cast<int>(std::floor((o.cy + ey - y0_) / cell_)), 0, ny_ - 1);
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) fn(cells_[static_cast<size_t>(j) * nx_ + i]);
  }
  double x0_, y0_, cell_;
  int nx_, ny_;
  std::vector<std::vector<int>> cells_;
  std::vector<Obb> items_;
  std::vector<uint32_t> stamp_;
  uint32_t query_ = 0;
};

// Positions of `count` lines: spacings in [lo, hi] (the first one `first` when > 0) scaled to
// span `total` from `start`.
std::vector<double> Lines(Rng& rng, double start, double total, double first, double lo,
                          double hi) {
  std::vector<double> sp;
  double sum = 0.0;
  if (first > 0.0) {
    sp.push_back(first);
    sum = first;
  }
  while (sum < total) {
    sp.push_back(rng.Uniform(lo, hi));
    sum += sp.back();
  }
  // Drop the last spacing when that fits better, then scale the free ones to the total.
  if (sp.size() > 2 && sum - total > 0.5 * sp.back()) {
    sum -= sp.back();
    sp.pop_back();
  }
  const double fixed = first > 0.0 ? first : 0.0;
  const double scale = (total - fixed) / (sum - fixed);
  std::vector<double> xs{start};
  for (size_t k = 0; k < sp.size(); ++k)
    xs.push_back(xs.back() + (first > 0.0 && k == 0 ? sp[k] : sp[k] * scale));
  xs.back() = start + total;
  return xs;
}

bool InsidePolygon(const std::vector<Vector2d>& poly, const Vector2d& p) {
  bool in = false;
  for (size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
    const Vector2d& a = poly[i];
    const Vector2d& b = poly[j];
    if ((a.y() > p.y()) != (b.y() > p.y()) &&
        p.x() < (b.x() - a.x()) * (p.y() - a.y()) / (b.y() - a.y()) + a.x())
      in = !in;
  }
  return in;
}

struct Candidate {
  int a, b;
  RoadClass cls;
  Landuse left, right;
  bool alive = true;
  bool border = false;
};

}  // namespace

Vector2d Road::OutDir(int n) const {
  const size_t m = line.size();
  const Vector2d d = n == a ? line[1] - line[0] : line[m - 2] - line[m - 1];
  return d.normalized();
}

double Road::Length() const {
  double len = 0.0;
  for (size_t k = 0; k + 1 < line.size(); ++k) len += (line[k + 1] - line[k]).norm();
  return len;
}

void Road::Segment(int k, Vector2d* p0, Vector2d* dir, double* length) const {
  const Vector2d d = line[k + 1] - line[k];
  *p0 = line[k];
  *length = d.norm();
  *dir = d / *length;
}

void AppendCarPrims(const ParkedCar& car, ObjectKind kind, std::vector<Prim>* out) {
  if (car.style >= 2) {  // van or truck: one box
    out->push_back(Prim::Box(car.x, car.y, car.yaw, car.length, car.width, 0.28, car.height, kind,
                             car.reflectivity));
    return;
  }
  const double body_top = 0.22 + 0.55 * (car.height - 0.22);
  out->push_back(Prim::Box(car.x, car.y, car.yaw, car.length, car.width, 0.22, body_top, kind,
                           car.reflectivity));
  // Cabin: shorter, narrower, a little behind the centre.
  const double back = -0.06 * car.length;
  out->push_back(Prim::Box(car.x + back * std::cos(car.yaw), car.y + back * std::sin(car.yaw),
                           car.yaw, 0.52 * car.length, car.width - 0.16, body_top, car.height, kind,
                           car.reflectivity * 0.6f));
}

ParkedCar PlaceCar(const City& city, int road, int segment, int side, double u, double length,
                   double width, double height, int style, float reflectivity) {
  const Road& r = city.roads[road];
  Vector2d p0, dir;
  double len;
  r.Segment(segment, &p0, &dir, &len);
  const double lateral = r.half_width - 0.5 * r.parking_width;
  const Vector2d c = p0 + u * dir + side * lateral * Left(dir);
  ParkedCar car;
  car.x = c.x();
  car.y = c.y();
  // Right-hand traffic: cars face the direction of travel on their side.
  car.yaw = std::atan2(dir.y(), dir.x()) + (side > 0 ? kPi : 0.0);
  if (car.yaw > kPi) car.yaw -= 2.0 * kPi;
  car.length = length;
  car.width = width;
  car.height = height;
  car.style = style;
  car.reflectivity = reflectivity;
  car.road = road;
  car.segment = segment;
  car.side = side;
  car.u = u;
  return car;
}

namespace {

// A random car model: length, width, height, style.
void DrawCar(Rng& rng, double* length, double* width, double* height, int* style) {
  const double pick = rng.Uniform();
  if (pick < 0.15) {
    *style = 2;
    *length = rng.Uniform(4.8, 5.4);
    *width = rng.Uniform(1.9, 2.05);
    *height = rng.Uniform(1.8, 2.2);
  } else if (pick < 0.35) {
    *style = 1;
    *length = rng.Uniform(3.6, 4.0);
    *width = rng.Uniform(1.65, 1.75);
    *height = rng.Uniform(1.45, 1.55);
  } else {
    *style = 0;
    *length = rng.Uniform(4.2, 4.9);
    *width = rng.Uniform(1.75, 1.9);
    *height = rng.Uniform(1.40, 1.60);
  }
}

}  // namespace

City BuildCity(uint64_t seed, double width, double height) {
  Rng rng(seed, kStreamCity);
  City city;
  city.x_min = -0.5 * width;
  city.x_max = 0.5 * width;
  city.y_min = -0.5 * height;
  city.y_max = 0.5 * height;

  // --- The street graph --------------------------------------------------------------------
  // Irregular lines; the southern row of blocks is a deeper field band.
  const std::vector<double> xs = Lines(rng, city.x_min, width, 0.0, 80.0, 160.0);
  const std::vector<double> ys =
      Lines(rng, city.y_min, height, rng.Uniform(200.0, 280.0), 80.0, 150.0);
  const int ni = static_cast<int>(xs.size()), nj = static_cast<int>(ys.size());
  const auto node = [ni](int i, int j) { return j * ni + i; };
  for (int j = 0; j < nj; ++j) {
    for (int i = 0; i < ni; ++i) {
      const double jx = rng.Uniform(-6.0, 6.0);
      const double jy = j == 0 ? rng.Uniform(-10.0, 10.0) : rng.Uniform(-6.0, 6.0);
      city.nodes.emplace_back(xs[i] + jx, ys[j] + jy);
    }
  }

  // Land use of the blocks (cell (i, j) has node (i, j) as its south-west corner).
  std::vector<Landuse> land(static_cast<size_t>(ni - 1) * (nj - 1), Landuse::kUrban);
  for (int i = 0; i + 1 < ni; ++i) land[i] = Landuse::kField;
  int ip = -1, jp = -1;
  if (ni >= 5 && nj >= 6) {
    ip = 1 + rng.Int(ni - 4);
    jp = 2 + rng.Int(nj - 5);
    for (int dj = 0; dj < 2; ++dj)
      for (int di = 0; di < 2; ++di) land[(jp + dj) * (ni - 1) + ip + di] = Landuse::kPark;
  }
  const auto land_at = [&](int i, int j) {
    if (j < 0) return Landuse::kField;                             // beyond the southern arterial
    if (j == 0 && (i < 0 || i >= ni - 1)) return Landuse::kField;  // the band goes on
    if (i < 0 || i >= ni - 1 || j >= nj - 1) return Landuse::kUrban;
    return land[j * (ni - 1) + i];
  };

  std::vector<Candidate> cand;
  std::vector<int> h_edge(static_cast<size_t>(ni) * nj, -1), v_edge(h_edge.size(), -1);
  for (int j = 0; j < nj; ++j) {
    for (int i = 0; i + 1 < ni; ++i) {
      h_edge[node(i, j)] = static_cast<int>(cand.size());
      cand.push_back({node(i, j), node(i + 1, j),
                      j == 0 ? RoadClass::kArterial : RoadClass::kStreet, land_at(i, j),
                      land_at(i, j - 1), true, j == 0 || j == nj - 1});
    }
  }
  for (int j = 0; j + 1 < nj; ++j) {
    for (int i = 0; i < ni; ++i) {
      v_edge[node(i, j)] = static_cast<int>(cand.size());
      cand.push_back({node(i, j), node(i, j + 1), RoadClass::kStreet, land_at(i - 1, j),
                      land_at(i, j), true, i == 0 || i == ni - 1});
    }
  }
  // The park's inner node goes with its four streets.
  if (ip >= 0) {
    cand[h_edge[node(ip, jp + 1)]].alive = false;
    cand[h_edge[node(ip + 1, jp + 1)]].alive = false;
    cand[v_edge[node(ip + 1, jp)]].alive = false;
    cand[v_edge[node(ip + 1, jp + 1)]].alive = false;
  }
  // Few streets cross the field band: long stretches of the arterial without intersections.
  const int keep = 1 + rng.Int(2);
  for (int i = 1; i + 1 < ni; ++i)
    if (i % 3 != keep) cand[v_edge[node(i, 0)]].alive = false;

  const auto degree = [&](int n) {
    int d = 0;
    for (const Candidate& c : cand) d += c.alive && (c.a == n || c.b == n);
    return d;
  };
  const auto connected = [&]() {
    std::vector<std::vector<int>> adj(city.nodes.size());
    for (const Candidate& c : cand) {
      if (!c.alive) continue;
      adj[c.a].push_back(c.b);
      adj[c.b].push_back(c.a);
    }
    std::vector<char> seen(city.nodes.size(), 0);
    std::vector<int> stack{node(0, nj - 1)};
    seen[stack[0]] = 1;
    while (!stack.empty()) {
      const int n = stack.back();
      stack.pop_back();
      for (int m : adj[n])
        if (!seen[m]) seen[m] = 1, stack.push_back(m);
    }
    for (size_t n = 0; n < adj.size(); ++n)
      if (!adj[n].empty() && !seen[n]) return false;
    return true;
  };

  // A diagonal avenue: the longest chain of block diagonals through urban blocks from the
  // field band's northern street, its nodes pulled towards one straight line.
  int best_i0 = -1, best_k = 0;
  for (int i0 = 0; i0 + 1 < ni; ++i0) {
    int k = 0;
    while (i0 + k + 1 < ni && 1 + k + 1 < nj && land_at(i0 + k, 1 + k) == Landuse::kUrban && k < 6)
      ++k;
    if (k > best_k || (k == best_k && k > 0 && rng.Chance(0.5))) {
      best_k = k;
      best_i0 = i0;
    }
  }
  std::vector<int> diagonal_nodes;
  if (best_k >= 2) {
    for (int k = 0; k <= best_k; ++k) diagonal_nodes.push_back(node(best_i0 + k, 1 + k));
    const Vector2d p0 = city.nodes[diagonal_nodes.front()];
    const Vector2d d = (city.nodes[diagonal_nodes.back()] - p0).normalized();
    for (size_t k = 1; k + 1 < diagonal_nodes.size(); ++k) {
      Vector2d& p = city.nodes[diagonal_nodes[k]];
      const Vector2d target = p0 + d * d.dot(p - p0);
      Vector2d move = 0.6 * (target - p);
      if (move.norm() > 20.0) move *= 20.0 / move.norm();
      p += move;
    }
    for (size_t k = 0; k + 1 < diagonal_nodes.size(); ++k)
      cand.push_back({diagonal_nodes[k], diagonal_nodes[k + 1], RoadClass::kAvenue, Landuse::kUrban,
                      Landuse::kUrban, true, false});
  }

  // Merge some blocks: drop interior streets between 4-way crossings, keeping it connected.
  for (size_t e = 0; e < cand.size(); ++e) {
    Candidate& c = cand[e];
    if (!c.alive || c.border || c.cls != RoadClass::kStreet || c.left != Landuse::kUrban ||
        c.right != Landuse::kUrban || !rng.Chance(0.08))
      continue;
    if (degree(c.a) < 4 || degree(c.b) < 4) continue;
    c.alive = false;
    if (!connected()) c.alive = true;
  }

  // Roads with their cross-sections; some streets bend, the arterial meanders gently.
  for (const Candidate& c : cand) {
    if (!c.alive) continue;
    Road r;
    r.a = c.a;
    r.b = c.b;
    r.cls = c.cls;
    r.left = c.left;
    r.right = c.right;
    const Vector2d pa = city.nodes[c.a], pb = city.nodes[c.b];
    r.line = {pa, pb};
    const Vector2d dir = (pb - pa).normalized();
    if (c.cls == RoadClass::kStreet && !c.border && c.left == Landuse::kUrban &&
        c.right == Landuse::kUrban && rng.Chance(0.2)) {
      const double off = rng.Uniform(4.0, 9.0) * (rng.Chance(0.5) ? 1.0 : -1.0);
      r.line.insert(r.line.begin() + 1, 0.5 * (pa + pb) + off * Left(dir));
    } else if (c.cls == RoadClass::kArterial && rng.Chance(0.7)) {
      r.line.insert(r.line.begin() + 1, 0.5 * (pa + pb) + rng.Uniform(-12.0, 12.0) * Left(dir));
    }
    switch (c.cls) {
      case RoadClass::kStreet:
        r.lanes = 1;
        r.lane_width = 3.2;
        r.parking_width = 2.2;
        r.sidewalk_width = rng.Uniform(2.5, 4.0);
        r.curb_height = rng.Uniform(0.10, 0.20);
        break;
      case RoadClass::kAvenue:
        r.lanes = 2;
        r.lane_width = 3.25;
        r.parking_width = 2.2;
        r.sidewalk_width = rng.Uniform(3.5, 5.0);
        r.curb_height = rng.Uniform(0.12, 0.18);
        break;
      case RoadClass::kArterial:
        r.lanes = 2;
        r.lane_width = 3.5;
        r.parking_width = 0.6;  // a shoulder, no parking
        r.sidewalk_width = rng.Uniform(1.5, 2.5);
        r.curb_height = rng.Uniform(0.10, 0.15);
        break;
    }
    r.half_width = r.lanes * r.lane_width + r.parking_width;
    const auto parking = [&](Landuse l) {
      if (r.cls == RoadClass::kArterial || l == Landuse::kField) return false;
      return rng.Chance(l == Landuse::kPark ? 0.5 : 0.9);
    };
    r.parking_left = parking(r.left);
    r.parking_right = parking(r.right);
    city.roads.push_back(std::move(r));
  }
  city.node_roads.assign(city.nodes.size(), {});
  for (size_t e = 0; e < city.roads.size(); ++e) {
    city.node_roads[city.roads[e].a].push_back(static_cast<int>(e));
    city.node_roads[city.roads[e].b].push_back(static_cast<int>(e));
  }

  // Free length at each end and side so that sidewalks stop at the crossing streets' curbs:
  // (half width of f + outer width of e * |cos|) / |sin| for a street f joining at angle theta
  // on that side. A side without crossing streets runs on over the node (closing the bend).
  for (Road& r : city.roads) {
    const double outer = r.half_width + r.sidewalk_width;
    for (int end = 0; end < 2; ++end) {
      const int n = end == 0 ? r.a : r.b;
      const Vector2d de = r.OutDir(n);
      double clear[2] = {0.0, 0.0}, ext = 0.0, other_outer = 0.0;
      bool continues = false;
      Vector2d dc(0.0, 0.0);  // where the continuation goes
      for (int f : city.node_roads[n]) {
        const Road& rf = city.roads[f];
        if (&rf == &r) continue;
        const Vector2d df = rf.OutDir(n);
        const double cos_t = de.dot(df), cross = Cross(de, df);
        other_outer = std::max(other_outer, rf.half_width + rf.sidewalk_width);
        if (cos_t < -0.866) {  // a continuation
          ext =
              std::max(ext, outer * std::tan(0.5 * std::acos(std::clamp(-cos_t, -1.0, 1.0))) + 0.2);
          continues = true;
          dc = df;
          continue;
        }
        const double c =
            (rf.half_width + outer * std::fabs(cos_t)) / std::max(std::fabs(cross), 0.3);
        // Left of the road (seen from a to b) is left of de at end a, right of it at end b.
        const bool left = (end == 0) == (cross > 0.0);
        clear[left ? 0 : 1] = std::max(clear[left ? 0 : 1], c);
      }
      Vector2d p0, dir;
      double len;
      r.Segment(end == 0 ? 0 : r.segments() - 1, &p0, &dir, &len);
      // The outer side of a corner (no street there, none going on): fill the corner.
      if (!continues) ext = other_outer;
      for (int si = 0; si < 2; ++si) {
        // Only the outer side of a bend needs closing; the inner sidewalks overlap anyway.
        const bool inner = continues && (si == 0 ? 1.0 : -1.0) * Left(dir).dot(dc) > 0.0;
        const double inner_clear = std::max(ext - 0.2, 0.0) * r.half_width / outer;
        r.clear[end][si] = clear[si] > 0.0 ? std::min(clear[si], 0.4 * len)
                           : inner         ? inner_clear
                                           : -ext;
      }
    }
    r.clear_a = std::max({r.clear[0][0], r.clear[0][1], 0.0});
    r.clear_b = std::max({r.clear[1][0], r.clear[1][1], 0.0});
  }

  PlacementIndex index(city.x_min - 200.0, city.y_min - 200.0, city.x_max + 200.0,
                       city.y_max + 200.0, 20.0);
  int n_sidewalks = 0;
  for (size_t e = 0; e < city.roads.size(); ++e) {
    const Road& r = city.roads[e];
    const double outer = r.half_width + r.sidewalk_width;
    for (int k = 0; k < r.segments(); ++k) {
      Vector2d p0, dir;
      double len;
      r.Segment(k, &p0, &dir, &len);
      const double yaw = std::atan2(dir.y(), dir.x());
      // Bends inside the road: extend both segments over the bend.
      double bend0 = 0.0, bend1 = 0.0;
      if (k > 0) {
        const Vector2d prev = (r.line[k] - r.line[k - 1]).normalized();
        bend0 = outer * std::tan(0.5 * std::acos(std::clamp(prev.dot(dir), -1.0, 1.0))) + 0.2;
      }
      if (k + 1 < r.segments()) {
        const Vector2d next = (r.line[k + 2] - r.line[k + 1]).normalized();
        bend1 = outer * std::tan(0.5 * std::acos(std::clamp(next.dot(dir), -1.0, 1.0))) + 0.2;
      }
      // The corridor (road and sidewalks) that buildings keep clear of, through the crossings.
      const double c0 = k == 0 ? -1.0 : -bend0,
                   c1 = k + 1 == r.segments() ? len + 1.0 : len + bend1;
      index.Add(MakeObb(p0 + 0.5 * (c0 + c1) * dir, yaw, c1 - c0, 2.0 * outer, false));
      for (int side : {1, -1}) {
        // Over an inner bend the neighbouring sidewalks overlap: no extension there.
        const Vector2d n = side * Left(dir);
        const bool inner0 = k > 0 && n.dot(r.line[k - 1] - r.line[k]) > 0.0;
        const bool inner1 = k + 1 < r.segments() && n.dot(r.line[k + 2] - r.line[k + 1]) > 0.0;
        // Inner side: stop where the curb lines meet (hw tan(bend / 2) before the vertex).
        const double in0 = (bend0 - 0.2) * r.half_width / outer;
        const double in1 = (bend1 - 0.2) * r.half_width / outer;
        const double u0 = k == 0 ? r.StartU(k, side) : inner0 ? in0 : -bend0;
        const double u1 = k + 1 == r.segments() ? r.EndU(k, side, len)
                          : inner1              ? len - in1
                                                : len + bend1;
        if (u1 - u0 < 1.0) continue;
        const Vector2d c =
            p0 + 0.5 * (u0 + u1) * dir + side * (r.half_width + 0.5 * r.sidewalk_width) * Left(dir);
        city.prims.push_back(Prim::Box(c.x(), c.y(), yaw, u1 - u0, r.sidewalk_width, 0.0,
                                       r.curb_height, ObjectKind::kSidewalk, 0.25f));
        ++n_sidewalks;
      }
    }
  }

  // --- Buildings along the urban sides of the streets --------------------------------------
  for (size_t e = 0; e < city.roads.size(); ++e) {
    Road& r = city.roads[e];
    const double outer = r.half_width + r.sidewalk_width;
    for (int side : {1, -1}) {
      if ((side > 0 ? r.left : r.right) != Landuse::kUrban) continue;
      const double pick = rng.Uniform();
      const double base_setback = pick < 0.6   ? rng.Uniform(0.0, 1.5)
                                  : pick < 0.9 ? rng.Uniform(1.5, 4.0)
                                               : rng.Uniform(4.0, 8.0);
      const double mean_height = rng.Uniform(9.0, 22.0);
      for (int k = 0; k < r.segments(); ++k) {
        Vector2d p0, dir;
        double len;
        r.Segment(k, &p0, &dir, &len);
        const double yaw = std::atan2(dir.y(), dir.x());
        double u = std::max(r.StartU(k, side), 0.0) + rng.Uniform(0.0, 4.0);
        const double u_end = std::min(r.EndU(k, side, len), len);
        while (u < u_end - 6.0) {
          double blen = rng.Chance(0.1) ? rng.Uniform(35.0, 60.0) : rng.Uniform(8.0, 30.0);
          blen = std::min(blen, u_end - u);
          if (blen < 6.0) break;
          double setback = base_setback + (rng.Chance(0.35) ? rng.Uniform(-1.5, 3.0) : 0.0);
          setback = std::max(setback, 0.0);
          double depth = rng.Uniform(10.0, 22.0);
          const double bh = std::clamp(mean_height + rng.Uniform(-5.0, 6.0), 4.0, 45.0);
          bool placed = false;
          for (int attempt = 0; attempt < 2 && !placed; ++attempt) {
            const double lat = outer + setback + 0.5 * depth;
            const Vector2d c = p0 + (u + 0.5 * blen) * dir + side * lat * Left(dir);
            const Obb box = MakeObb(c, yaw, blen, depth, true);
            if (!index.Collides(box, 0.3, -0.02)) {
              index.Add(box);
              Building b;
              b.cx = c.x();
              b.cy = c.y();
              b.yaw = yaw;
              b.length = blen;
              b.depth = depth;
              b.height = bh;
              b.road = static_cast<int>(e);
              b.side = side;
              city.buildings.push_back(b);
              ++r.buildings;
              city.prims.push_back(Prim::Box(c.x(), c.y(), yaw, blen, depth, 0.0, bh,
                                             ObjectKind::kBuilding,
                                             static_cast<float>(rng.Uniform(0.2, 0.6))));
              placed = true;
            } else {
              depth *= 0.6;
            }
          }
          if (!placed) {
            u += 2.0;
            continue;
          }
          u += blen + (rng.Chance(0.3) ? rng.Uniform(3.0, 15.0) : rng.Uniform(0.0, 0.4));
        }
      }
    }
  }

  // --- Street furniture: trees, lamps, power poles, signs -----------------------------------
  int n_trees = 0, n_poles = 0, n_signs = 0, n_park_trees = 0, n_bushes = 0;
  const auto add_tree = [&](const Vector2d& p, double scale, ObjectKind crown_kind) {
    const double trunk_r = rng.Uniform(0.12, 0.3) * scale;
    const double trunk_h = rng.Uniform(2.2, 3.5) * (0.8 + 0.2 * scale);
    const double crown_r = rng.Uniform(1.5, 3.2) * scale;
    city.prims.push_back(
        Prim::Cylinder(p.x(), p.y(), trunk_r, 0.0, trunk_h, ObjectKind::kTrunk, 0.3f));
    city.prims.push_back(
        Prim::Sphere(p.x(), p.y(), trunk_h + 0.75 * crown_r, crown_r, crown_kind, 0.18f));
  };
  for (size_t e = 0; e < city.roads.size(); ++e) {
    const Road& r = city.roads[e];
    const bool open = r.left == Landuse::kField && r.right == Landuse::kField;
    for (int side : {1, -1}) {
      const Landuse l = side > 0 ? r.left : r.right;
      const bool lined = l == Landuse::kPark || rng.Chance(l == Landuse::kUrban ? 0.45 : 0.1);
      for (int k = 0; k < r.segments(); ++k) {
        Vector2d p0, dir;
        double len;
        r.Segment(k, &p0, &dir, &len);
        const double ua = std::max(r.StartU(k, side), 0.0) + 2.0;
        const double ub = std::min(r.EndU(k, side, len), len) - 2.0;
        if (lined) {
          const double lat = r.half_width + std::min(1.0, 0.5 * r.sidewalk_width);
          for (double u = ua + rng.Uniform(0.0, 6.0); u < ub; u += rng.Uniform(8.0, 14.0)) {
            if (rng.Chance(0.15)) continue;  // a missing tree
            add_tree(p0 + u * dir + side * lat * Left(dir), 1.0, ObjectKind::kCrown);
            ++n_trees;
          }
        }
        if (open) {
          // Power poles on one side of roads between fields, set back on the verge.
          if (side > 0) continue;
          const double lat = r.half_width + r.sidewalk_width + 3.0;
          for (double u = ua + rng.Uniform(0.0, 20.0); u < ub; u += rng.Uniform(45.0, 60.0)) {
            const Vector2d p = p0 + u * dir + side * lat * Left(dir);
            city.prims.push_back(Prim::Cylinder(p.x(), p.y(), 0.14, 0.0, rng.Uniform(8.0, 10.0),
                                                ObjectKind::kPole, 0.35f));
            ++n_poles;
          }
        } else if ((side > 0) == ((e % 2) == 0)) {
          // Street lamps with an arm over the road, on one side.
          const double lat = r.half_width + 0.4;
          for (double u = ua + rng.Uniform(0.0, 10.0); u < ub; u += rng.Uniform(25.0, 35.0)) {
            const Vector2d p = p0 + u * dir + side * lat * Left(dir);
            const double ph = rng.Uniform(6.0, 9.0);
            city.prims.push_back(Prim::Cylinder(p.x(), p.y(), rng.Uniform(0.07, 0.12), 0.0, ph,
                                                ObjectKind::kPole, 0.5f));
            const Vector2d arm = p - side * 0.8 * Left(dir);
            city.prims.push_back(Prim::Box(arm.x(), arm.y(), std::atan2(dir.x(), -dir.y()), 1.6,
                                           0.14, ph - 0.16, ph, ObjectKind::kPole, 0.5f));
            ++n_poles;
          }
        }
      }
    }
    // Signs before crossings, on the right of the traffic approaching the node.
    for (int end = 0; end < 2; ++end) {
      const int n = end == 0 ? r.a : r.b;
      if (city.node_roads[n].size() < 3 || !rng.Chance(0.5)) continue;
      const int k = end == 0 ? 0 : r.segments() - 1;
      Vector2d p0, dir;
      double len;
      r.Segment(k, &p0, &dir, &len);
      const int side = end == 0 ? 1 : -1;
      const double u = end == 0 ? r.clear_a + 1.0 : len - r.clear_b - 1.0;
      const Vector2d p = p0 + u * dir + side * (r.half_width + 0.5) * Left(dir);
      const double yaw = std::atan2(dir.y(), dir.x());
      city.prims.push_back(Prim::Cylinder(p.x(), p.y(), 0.04, 0.0, 2.7, ObjectKind::kSign, 0.5f));
      const Vector2d plate = p - (end == 0 ? -0.05 : 0.05) * dir;
      city.prims.push_back(
          Prim::Box(plate.x(), plate.y(), yaw, 0.04, 0.65, 2.05, 2.7, ObjectKind::kSign, 0.9f));
      ++n_signs;
    }
  }

  // The park: trees and bushes on a jittered lattice, clear of the streets.
  if (ip >= 0) {
    const std::vector<Vector2d> poly = {
        city.nodes[node(ip, jp)],         city.nodes[node(ip + 1, jp)],
        city.nodes[node(ip + 2, jp)],     city.nodes[node(ip + 2, jp + 1)],
        city.nodes[node(ip + 2, jp + 2)], city.nodes[node(ip + 1, jp + 2)],
        city.nodes[node(ip, jp + 2)],     city.nodes[node(ip, jp + 1)]};
    double bx0 = 1e300, by0 = 1e300, bx1 = -1e300, by1 = -1e300;
    for (const Vector2d& p : poly) {
      bx0 = std::min(bx0, p.x());
      by0 = std::min(by0, p.y());
      bx1 = std::max(bx1, p.x());
      by1 = std::max(by1, p.y());
    }
    for (double y = by0; y < by1; y += 9.0) {
      for (double x = bx0; x < bx1; x += 9.0) {
        const Vector2d p(x + rng.Uniform(-3.0, 3.0), y + rng.Uniform(-3.0, 3.0));
        const double pick = rng.Uniform();
        if (pick > 0.7 || !InsidePolygon(poly, p)) continue;
        if (index.Collides(MakeObb(p, 0.0, 0.2, 0.2, false), 3.0, 0.5)) continue;
        if (pick < 0.55) {
          add_tree(p, rng.Uniform(1.0, 1.4), ObjectKind::kCrown);
          ++n_park_trees;
        } else {
          const double br = rng.Uniform(0.6, 1.4);
          city.prims.push_back(
              Prim::Sphere(p.x(), p.y(), rng.Uniform(0.1, 0.5) * br, br, ObjectKind::kBush, 0.2f));
          ++n_bushes;
        }
      }
    }
  }
  // Lone trees in the fields.
  for (int i = 0; i + 1 < ni; ++i) {
    const std::vector<Vector2d> poly = {city.nodes[node(i, 0)], city.nodes[node(i + 1, 0)],
                                        city.nodes[node(i + 1, 1)], city.nodes[node(i, 1)]};
    for (double y = ys[0]; y < ys[1]; y += 30.0) {
      for (double x = xs[i]; x < xs[i + 1]; x += 30.0) {
        if (!rng.Chance(0.04)) continue;
        const Vector2d p(x + rng.Uniform(0.0, 30.0), y + rng.Uniform(0.0, 30.0));
        if (!InsidePolygon(poly, p) || index.Collides(MakeObb(p, 0.0, 0.2, 0.2, false), 4.0, 1.0))
          continue;
        add_tree(p, 1.3, ObjectKind::kCrown);
        ++n_park_trees;
      }
    }
  }

  // --- Parked cars in the parking lanes -----------------------------------------------------
  Rng prng(seed, kStreamParked);
  for (size_t e = 0; e < city.roads.size(); ++e) {
    const Road& r = city.roads[e];
    for (int side : {1, -1}) {
      if (!(side > 0 ? r.parking_left : r.parking_right)) continue;
      for (int k = 0; k < r.segments(); ++k) {
        Vector2d p0, dir;
        double len;
        r.Segment(k, &p0, &dir, &len);
        double u = std::max(r.StartU(k, side), 0.0) + 5.0;
        const double u_end = std::min(r.EndU(k, side, len), len) - 5.0;
        while (u < u_end) {
          if (prng.Chance(0.22)) {  // no parking here (a driveway, a bus stop, free kerb)
            const double stretch = std::min(prng.Uniform(5.0, 20.0), u_end - u);
            if (stretch > 5.0)
              city.free_spots.push_back({static_cast<int>(e), k, side, u, u + stretch});
            u += stretch + 0.5;
            continue;
          }
          double cl, cw, ch;
          int style;
          DrawCar(prng, &cl, &cw, &ch, &style);
          if (u + cl > u_end) {
            if (u_end - u > 5.0)
              city.free_spots.push_back({static_cast<int>(e), k, side, u, u_end});
            break;
          }
          ParkedCar car = PlaceCar(city, static_cast<int>(e), k, side, u + 0.5 * cl, cl, cw, ch,
                                   style, static_cast<float>(prng.Uniform(0.1, 0.8)));
          car.id = static_cast<int>(city.parked.size());
          car.yaw = std::remainder(car.yaw + prng.Uniform(-0.025, 0.025), 2.0 * kPi);
          city.parked.push_back(car);
          u += cl + prng.Uniform(0.6, 2.5);
        }
      }
    }
  }

  int intersections = 0;
  for (const auto& nr : city.node_roads) intersections += nr.size() >= 3;
  city.counts["buildings"] = static_cast<int>(city.buildings.size());
  city.counts["trees"] = n_trees;
  city.counts["park_trees"] = n_park_trees;
  city.counts["bushes"] = n_bushes;
  city.counts["poles"] = n_poles;
  city.counts["signs"] = n_signs;
  city.counts["sidewalks"] = n_sidewalks;
  city.counts["parked_cars"] = static_cast<int>(city.parked.size());
  city.counts["primitives"] = static_cast<int>(city.prims.size());
  city.counts["intersections"] = intersections;
  city.counts["roads"] = static_cast<int>(city.roads.size());
  city.counts["diagonal_segments"] = diagonal_nodes.empty() ? 0 : best_k;
  return city;
}

std::vector<ParkedCar> ChangeParkedCars(const City& city, double share, uint64_t seed,
                                        ParkedChanges* changes) {
  Rng rng(seed, kStreamChanges);
  const int n = static_cast<int>(city.parked.size());
  const int total = static_cast<int>(std::lround(share * n));
  int n_remove = total / 3, n_move = total / 3;
  int n_add = total - n_remove - n_move;
  // Which cars change: the first n_remove + n_move of a seeded shuffle.
  std::vector<int> order(n);
  for (int i = 0; i < n; ++i) order[i] = i;
  for (int i = n - 1; i > 0; --i) std::swap(order[i], order[rng.Int(i + 1)]);
  const int touched = std::min(n, n_remove + n_move);
  std::vector<char> gone(n, 0);
  std::vector<FreeSpot> spots = city.free_spots;
  std::vector<FreeSpot> vacated;
  for (int k = 0; k < touched; ++k) {
    const ParkedCar& car = city.parked[order[k]];
    gone[car.id] = 1;
    vacated.push_back({car.road, car.segment, car.side, car.u - 0.5 * car.length - 0.6,
                       car.u + 0.5 * car.length + 0.6});
  }
  // Takes a place for a car of `length` in a free spot (preferring `road` when >= 0), splitting
  // the spot. False when none is long enough.
  const auto take = [&](double length, int road, FreeSpot* where, double* u) {
    const double need = length + 1.2;
    std::vector<int> fits;
    for (size_t s = 0; s < spots.size(); ++s)
      if (spots[s].u1 - spots[s].u0 >= need && (road < 0 || spots[s].road == road))
        fits.push_back(static_cast<int>(s));
    if (fits.empty()) return false;
    const int s = fits[rng.Int(static_cast<int>(fits.size()))];
    const FreeSpot spot = spots[s];
    *u = spot.u0 + 0.6 + 0.5 * length + rng.Uniform() * (spot.u1 - spot.u0 - need);
    *where = spot;
    spots[s] = {spot.road, spot.segment, spot.side, spot.u0, *u - 0.5 * length - 0.6};
    spots.push_back({spot.road, spot.segment, spot.side, *u + 0.5 * length + 0.6, spot.u1});
    return true;
  };

  std::vector<ParkedCar> out;
  for (const ParkedCar& car : city.parked)
    if (!gone[car.id]) out.push_back(car);
  int moved = 0, removed = 0, added = 0;
  for (int k = 0; k < touched; ++k) {
    const ParkedCar& car = city.parked[order[k]];
    if (k < n_remove) {
      ++removed;
      continue;
    }
    FreeSpot where;
    double u;
    if (take(car.length, car.road, &where, &u) || take(car.length, -1, &where, &u)) {
      ParkedCar m = PlaceCar(city, where.road, where.segment, where.side, u, car.length, car.width,
                             car.height, car.style, car.reflectivity);
      m.id = car.id;
      out.push_back(m);
      ++moved;
    } else {
      ++removed;
    }
  }
  // Someone else parks in the places the removed and moved cars left.
  spots.insert(spots.end(), vacated.begin(), vacated.end());
  int next_id = n;
  for (int k = 0; k < n_add; ++k) {
    double cl, cw, ch;
    int style;
    DrawCar(rng, &cl, &cw, &ch, &style);
    FreeSpot where;
    double u;
    if (!take(cl, -1, &where, &u)) break;
    ParkedCar a = PlaceCar(city, where.road, where.segment, where.side, u, cl, cw, ch, style,
                           static_cast<float>(rng.Uniform(0.1, 0.8)));
    a.id = next_id++;
    out.push_back(a);
    ++added;
  }
  if (changes != nullptr) *changes = {removed, moved, added};
  return out;
}

}  // namespace gridloc::sim
