// Ray casting of the simulator's world: primitive intersection, the 2D grid index and the
// column caster (one 2D grid march per firing azimuth, shared by all beams).
#include "host/sim/world.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace gridloc::sim {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = 3.14159265358979323846;

// Interval [rin, rout] of horizontal distance along the 2D ray o + rho d (|d| = 1) inside the
// footprint of a box or cylinder, and the face entered at rin. False when the line misses.
inline bool FootprintInterval(const Prim& p, double ox, double oy, double dx, double dy,
                              double* rin, double* rout, uint8_t* face) {
  const double rx = ox - p.cx, ry = oy - p.cy;
  if (p.kind == PrimKind::kCylinder) {
    const double b = rx * dx + ry * dy;
    const double c = rx * rx + ry * ry - p.hx * p.hx;
    const double disc = b * b - c;
    if (disc < 0.0) return false;
    const double q = std::sqrt(disc);
    *rin = -b - q;
    *rout = -b + q;
    *face = kFaceCurved;
    return true;
  }
  const double lx = rx * p.c + ry * p.s, ly = -rx * p.s + ry * p.c;
  const double ldx = dx * p.c + dy * p.s, ldy = -dx * p.s + dy * p.c;
  double t0 = -kInf, t1 = kInf;
  uint8_t f = kFaceMinusX;
  if (std::fabs(ldx) < 1e-12) {
    if (std::fabs(lx) > p.hx) return false;
  } else {
    const double inv = 1.0 / ldx;
    double a = (-p.hx - lx) * inv, b = (p.hx - lx) * inv;
    if (a > b) std::swap(a, b);
    t0 = a;
    t1 = b;
    f = ldx > 0.0 ? kFaceMinusX : kFacePlusX;
  }
  if (std::fabs(ldy) < 1e-12) {
    if (std::fabs(ly) > p.hy) return false;
  } else {
    const double inv = 1.0 / ldy;
    double a = (-p.hy - ly) * inv, b = (p.hy - ly) * inv;
    if (a > b) std::swap(a, b);
    if (a > t0) {
      t0 = a;
      f = ldy > 0.0 ? kFaceMinusY : kFacePlusY;
    }
    t1 = std::min(t1, b);
  }
  if (t0 > t1) return false;
  *rin = t0;
  *rout = t1;
  *face = f;
  return true;
}

// Tests `p` against every beam of the column; updates closer hits. `limit` is the largest
// current rho over the beams (nothing farther can matter).
inline void TestPrim(const Prim& p, int32_t id, double ox, double oy, double oz, double dx,
                     double dy, double limit, const BeamGeometry& g, ColumnHits* h) {
  const int n = g.beams;
  double* rho = h->rho.data();
  if (p.kind == PrimKind::kSphere) {
    const double wx = ox - p.cx, wy = oy - p.cy;
    const double r = p.hx;
    const double along = -(wx * dx + wy * dy);  // closest approach of the 2D line
    const double perp = wx * dy - wy * dx;
    if (std::fabs(perp) > r || along + r < 0.0 || along - r > limit) return;
    const double cz = 0.5 * (p.z0 + p.z1);
    const double wz = oz - cz;
    const double c = wx * wx + wy * wy + wz * wz - r * r;
    if (c <= 0.0) return;  // the sensor inside: never for a sensible scene
    const double bxy = wx * dx + wy * dy;
    for (int b = 0; b < n; ++b) {
      const double t = g.tan_el[b];
      const double a = 1.0 + t * t;
      const double bb = bxy + wz * t;
      const double disc = bb * bb - a * c;
      if (disc < 0.0) continue;
      const double hit = (-bb - std::sqrt(disc)) / a;
      if (hit > 1e-9 && hit < rho[b]) {
        rho[b] = hit;
        h->prim[b] = id;
        h->face[b] = kFaceCurved;
      }
    }
    return;
  }
  double rin, rout;
  uint8_t side;
  if (!FootprintInterval(p, ox, oy, dx, dy, &rin, &rout, &side)) return;
  if (rout <= 1e-9 || rin > limit) return;
  const double ra = std::max(rin, 0.0);
  const bool outside = rin > 1e-9;
  for (int b = 0; b < n; ++b) {
    const double t = g.tan_el[b];
    const double za = oz + ra * t;
    double hit;
    uint8_t face;
    if (outside && za >= p.z0 && za <= p.z1) {
      hit = rin;
      face = side;
    } else if (za > p.z1 && t < 0.0) {
      hit = (p.z1 - oz) / t;
      face = kFaceTop;
    } else if (za < p.z0 && t > 0.0) {
      hit = (p.z0 - oz) / t;
      face = kFaceBottom;
    } else {
      continue;
    }
    if (hit <= rout && hit > 1e-9 && hit < rho[b]) {
      rho[b] = hit;
      h->prim[b] = id;
      h->face[b] = face;
    }
  }
}

inline double MaxRho(const ColumnHits& h, int n) {
  double m = 0.0;
  for (int b = 0; b < n; ++b) m = std::max(m, h.rho[b]);
  return m;
}

inline int Bucket(double angle, int buckets) {
  int k = static_cast<int>(std::floor((angle + kPi) / (2.0 * kPi) * buckets));
  k %= buckets;
  return k < 0 ? k + buckets : k;
}

}  // namespace

Prim Prim::Box(double cx, double cy, double yaw, double length, double width, double z0, double z1,
               ObjectKind object, float reflectivity) {
  Prim p;
  p.kind = PrimKind::kBox;
  p.object = object;
  p.reflectivity = reflectivity;
  p.cx = cx;
  p.cy = cy;
  p.c = std::cos(yaw);
  p.s = std::sin(yaw);
  p.hx = 0.5 * length;
  p.hy = 0.5 * width;
  p.z0 = z0;
  p.z1 = z1;
  return p;
}

Prim Prim::Cylinder(double cx, double cy, double radius, double z0, double z1, ObjectKind object,
                    float reflectivity) {
  Prim p;
  p.kind = PrimKind::kCylinder;
  p.object = object;
  p.reflectivity = reflectivity;
  p.cx = cx;
  p.cy = cy;
  p.hx = p.hy = radius;
  p.z0 = z0;
  p.z1 = z1;
  return p;
}

Prim Prim::Sphere(double cx, double cy, double cz, double radius, ObjectKind object,
                  float reflectivity) {
  Prim p;
  p.kind = PrimKind::kSphere;
  p.object = object;
  p.reflectivity = reflectivity;
  p.cx = cx;
  p.cy = cy;
  p.hx = p.hy = radius;
  p.z0 = cz - radius;
  p.z1 = cz + radius;
  return p;
}

void Prim::Bounds(double* x0, double* y0, double* x1, double* y1) const {
  double ex = hx, ey = hx;
  if (kind == PrimKind::kBox) {
    ex = std::fabs(c) * hx + std::fabs(s) * hy;
    ey = std::fabs(s) * hx + std::fabs(c) * hy;
  }
  *x0 = cx - ex;
  *x1 = cx + ex;
  *y0 = cy - ey;
  *y1 = cy + ey;
}

void ColumnHits::Resize(int beams) {
  rho.assign(beams, 0.0);
  prim.assign(beams, kHitNone);
  face.assign(beams, kFaceTop);
}

void FaceNormal(const Prim& p, uint8_t face, double x, double y, double z, double n[3]) {
  n[0] = n[1] = n[2] = 0.0;
  switch (face) {
    case kFacePlusX:
    case kFaceMinusX: {
      const double sgn = face == kFacePlusX ? 1.0 : -1.0;
      n[0] = sgn * p.c;
      n[1] = sgn * p.s;
      return;
    }
    case kFacePlusY:
    case kFaceMinusY: {
      const double sgn = face == kFacePlusY ? 1.0 : -1.0;
      n[0] = -sgn * p.s;
      n[1] = sgn * p.c;
      return;
    }
    case kFaceTop:
      n[2] = 1.0;
      return;
    case kFaceBottom:
      n[2] = -1.0;
      return;
    default: {
      const double ex = x - p.cx, ey = y - p.cy;
      const double ez = p.kind == PrimKind::kSphere ? z - 0.5 * (p.z0 + p.z1) : 0.0;
      const double len = std::sqrt(ex * ex + ey * ey + ez * ez);
      if (len > 0.0) {
        n[0] = ex / len;
        n[1] = ey / len;
        n[2] = ez / len;
      } else {
        n[2] = 1.0;
      }
    }
  }
}

void DynamicSet::Build(std::vector<Prim> prims, double ox, double oy, double clearance) {
  prims_.clear();
  for (Prim& p : prims) {
    // Drop what would overlap the sensor's vehicle.
    const double rx = ox - p.cx, ry = oy - p.cy;
    bool overlaps;
    if (p.kind == PrimKind::kBox) {
      const double lx = rx * p.c + ry * p.s, ly = -rx * p.s + ry * p.c;
      overlaps = std::fabs(lx) < p.hx + clearance && std::fabs(ly) < p.hy + clearance;
    } else {
      overlaps = rx * rx + ry * ry < (p.hx + clearance) * (p.hx + clearance);
    }
    if (!overlaps) prims_.push_back(p);
  }
  // Azimuth span of each footprint as seen from the sensor.
  std::vector<int> first(prims_.size()), count(prims_.size());
  std::vector<uint32_t> sizes(kBuckets, 0);
  for (size_t i = 0; i < prims_.size(); ++i) {
    const Prim& p = prims_[i];
    const double ex = p.cx - ox, ey = p.cy - oy;
    const double centre = std::atan2(ey, ex);
    const double dist = std::sqrt(ex * ex + ey * ey);
    double lo = 0.0, hi = 0.0;
    if (p.kind == PrimKind::kBox) {
      for (int k = 0; k < 4; ++k) {
        const double u = (k & 1) ? p.hx : -p.hx, v = (k & 2) ? p.hy : -p.hy;
        const double x = ex + u * p.c - v * p.s, y = ey + u * p.s + v * p.c;
        double d = std::atan2(y, x) - centre;
        while (d > kPi) d -= 2.0 * kPi;
        while (d < -kPi) d += 2.0 * kPi;
        lo = std::min(lo, d);
        hi = std::max(hi, d);
      }
    } else {
      const double half = dist > p.hx ? std::asin(p.hx / dist) : kPi;
      lo = -half;
      hi = half;
    }
    const double margin = 2.0 * kPi / kBuckets;
    const int b0 = Bucket(centre + lo - margin, kBuckets);
    int n = static_cast<int>(std::ceil((hi - lo + 2.0 * margin) / (2.0 * kPi) * kBuckets)) + 1;
    n = std::min(n, kBuckets);
    first[i] = b0;
    count[i] = n;
    for (int k = 0; k < n; ++k) ++sizes[(b0 + k) % kBuckets];
  }
  start_.assign(kBuckets + 1, 0);
  for (int k = 0; k < kBuckets; ++k) start_[k + 1] = start_[k] + sizes[k];
  items_.assign(start_[kBuckets], 0);
  std::vector<uint32_t> fill(start_.begin(), start_.end() - 1);
  for (size_t i = 0; i < prims_.size(); ++i)
    for (int k = 0; k < count[i]; ++k)
      items_[fill[(first[i] + k) % kBuckets]++] = static_cast<uint32_t>(i);
}

void DynamicSet::Candidates(double dx, double dy, const uint32_t** begin,
                            const uint32_t** end) const {
  if (items_.empty()) {
    *begin = *end = nullptr;
    return;
  }
  const int k = Bucket(std::atan2(dy, dx), kBuckets);
  *begin = items_.data() + start_[k];
  *end = items_.data() + start_[k + 1];
}

World::World(std::vector<Prim> prims, double cell) : prims_(std::move(prims)), cell_(cell) {
  double bx0 = kInf, by0 = kInf, bx1 = -kInf, by1 = -kInf;
  for (const Prim& p : prims_) {
    double a, b, c, d;
    p.Bounds(&a, &b, &c, &d);
    bx0 = std::min(bx0, a);
    by0 = std::min(by0, b);
    bx1 = std::max(bx1, c);
    by1 = std::max(by1, d);
  }
  if (prims_.empty()) bx0 = by0 = bx1 = by1 = 0.0;
  x0_ = std::floor(bx0 / cell_) * cell_ - cell_;
  y0_ = std::floor(by0 / cell_) * cell_ - cell_;
  nx_ = static_cast<int>(std::ceil((bx1 - x0_) / cell_)) + 1;
  ny_ = static_cast<int>(std::ceil((by1 - y0_) / cell_)) + 1;

  // Two passes over the cells each footprint overlaps: count, then fill (CSR).
  const auto visit = [&](const Prim& p, auto&& fn) {
    double a, b, c, d;
    p.Bounds(&a, &b, &c, &d);
    const int i0 = std::max(0, static_cast<int>(std::floor((a - x0_) / cell_)));
    const int i1 = std::min(nx_ - 1, static_cast<int>(std::floor((c - x0_) / cell_)));
    const int j0 = std::max(0, static_cast<int>(std::floor((b - y0_) / cell_)));
    const int j1 = std::min(ny_ - 1, static_cast<int>(std::floor((d - y0_) / cell_)));
    const double hc = 0.5 * cell_;
    for (int j = j0; j <= j1; ++j) {
      for (int i = i0; i <= i1; ++i) {
        const double qx = x0_ + (i + 0.5) * cell_ - p.cx, qy = y0_ + (j + 0.5) * cell_ - p.cy;
        bool hit;
        if (p.kind == PrimKind::kBox) {
          // Separating axes of the cell square and the oriented box.
          const double lx = qx * p.c + qy * p.s, ly = -qx * p.s + qy * p.c;
          const double rc = hc * (std::fabs(p.c) + std::fabs(p.s));
          hit = std::fabs(lx) <= p.hx + rc && std::fabs(ly) <= p.hy + rc &&
                std::fabs(qx) <= hc + std::fabs(p.c) * p.hx + std::fabs(p.s) * p.hy &&
                std::fabs(qy) <= hc + std::fabs(p.s) * p.hx + std::fabs(p.c) * p.hy;
        } else {
          const double ex = std::max(std::fabs(qx) - hc, 0.0),
                       ey = std::max(std::fabs(qy) - hc, 0.0);
          hit = ex * ex + ey * ey <= p.hx * p.hx;
        }
        if (hit) fn(static_cast<size_t>(j) * nx_ + i);
      }
    }
  };
  const size_t cells = static_cast<size_t>(nx_) * ny_;
  start_.assign(cells + 1, 0);
  for (const Prim& p : prims_) visit(p, [&](size_t c) { ++start_[c + 1]; });
  for (size_t c = 0; c < cells; ++c) start_[c + 1] += start_[c];
  items_.assign(start_[cells], 0);
  std::vector<uint32_t> fill(start_.begin(), start_.end() - 1);
  for (size_t i = 0; i < prims_.size(); ++i)
    visit(prims_[i], [&](size_t c) { items_[fill[c]++] = static_cast<uint32_t>(i); });
}

void World::CastColumn(double ox, double oy, double oz, double dx, double dy, const BeamGeometry& g,
                       const DynamicSet* dynamic, ColumnHits* h) const {
  const int n = g.beams;
  for (int b = 0; b < n; ++b) {
    h->rho[b] = g.rho_max[b];
    h->prim[b] = kHitNone;
    h->face[b] = kFaceTop;
    if (g.tan_el[b] < 0.0) {
      const double rg = oz / -g.tan_el[b];  // the ground plane z = 0
      if (rg < h->rho[b]) {
        h->rho[b] = rg;
        h->prim[b] = kHitGround;
      }
    }
  }
  double limit = MaxRho(*h, n);
  if (dynamic != nullptr) {
    const uint32_t *it, *end;
    dynamic->Candidates(dx, dy, &it, &end);
    for (; it != end; ++it)
      TestPrim(dynamic->prims()[*it], kDynamicBase + static_cast<int32_t>(*it), ox, oy, oz, dx, dy,
               limit, g, h);
    limit = MaxRho(*h, n);
  }
  if (nx_ == 0 || ny_ == 0) return;

  // Enter the grid (the sensor normally is inside it).
  const double gx1 = x0_ + nx_ * cell_, gy1 = y0_ + ny_ * cell_;
  double r_enter = 0.0, r_leave = kInf;
  for (int k = 0; k < 2; ++k) {
    const double o = k == 0 ? ox : oy, d = k == 0 ? dx : dy;
    const double lo = k == 0 ? x0_ : y0_, hi = k == 0 ? gx1 : gy1;
    if (std::fabs(d) < 1e-12) {
      if (o < lo || o > hi) return;
      continue;
    }
    double a = (lo - o) / d, b = (hi - o) / d;
    if (a > b) std::swap(a, b);
    r_enter = std::max(r_enter, a);
    r_leave = std::min(r_leave, b);
  }
  if (r_enter > r_leave || r_enter > limit) return;
  const double px = ox + r_enter * dx, py = oy + r_enter * dy;
  int ix = std::clamp(static_cast<int>(std::floor((px - x0_) / cell_)), 0, nx_ - 1);
  int iy = std::clamp(static_cast<int>(std::floor((py - y0_) / cell_)), 0, ny_ - 1);
  const int step_x = dx > 0.0 ? 1 : -1, step_y = dy > 0.0 ? 1 : -1;
  double t_max_x = kInf, t_max_y = kInf, t_dx = kInf, t_dy = kInf;
  if (std::fabs(dx) >= 1e-12) {
    t_max_x = (x0_ + (ix + (dx > 0.0 ? 1 : 0)) * cell_ - ox) / dx;
    t_dx = cell_ / std::fabs(dx);
  }
  if (std::fabs(dy) >= 1e-12) {
    t_max_y = (y0_ + (iy + (dy > 0.0 ? 1 : 0)) * cell_ - oy) / dy;
    t_dy = cell_ / std::fabs(dy);
  }
  for (;;) {
    const size_t c = static_cast<size_t>(iy) * nx_ + ix;
    const uint32_t b0 = start_[c], b1 = start_[c + 1];
    if (b0 != b1) {
      for (uint32_t k = b0; k < b1; ++k)
        TestPrim(prims_[items_[k]], static_cast<int32_t>(items_[k]), ox, oy, oz, dx, dy, limit, g,
                 h);
      limit = MaxRho(*h, n);
    }
    const double r_exit = std::min(t_max_x, t_max_y);
    if (r_exit >= limit) break;  // every beam has its first surface
    if (t_max_x < t_max_y) {
      ix += step_x;
      if (ix < 0 || ix >= nx_) break;
      t_max_x += t_dx;
    } else {
      iy += step_y;
      if (iy < 0 || iy >= ny_) break;
      t_max_y += t_dy;
    }
  }
}

}  // namespace gridloc::sim
