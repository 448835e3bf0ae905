// Analytic scene ray casting and a procedural street for generated scans.
#include "gridloc/scene.hpp"

#include <cmath>
#include <limits>
#include <random>

namespace gridloc {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = 3.14159265358979323846;

// Slab test: entry distance of the ray into the box, or +inf.
double HitBox(const SceneBox& b, const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
  double t0 = 0.0, t1 = kInf;
  for (int k = 0; k < 3; ++k) {
    if (std::fabs(d[k]) < 1e-12) {
      if (o[k] < b.min[k] || o[k] > b.max[k]) return kInf;
      continue;
    }
    double a = (b.min[k] - o[k]) / d[k];
    double c = (b.max[k] - o[k]) / d[k];
    if (a > c) std::swap(a, c);
    t0 = std::max(t0, a);
    t1 = std::min(t1, c);
    if (t0 > t1) return kInf;
  }
  return t0 > 1e-9 ? t0 : kInf;
}

// Vertical cylinder with flat caps.
double HitCylinder(const SceneCylinder& c, const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
  double best = kInf;
  const double ox = o.x() - c.cx, oy = o.y() - c.cy;
  const double a = d.x() * d.x() + d.y() * d.y();
  if (a > 1e-12) {
    const double b = 2.0 * (ox * d.x() + oy * d.y());
    const double cc = ox * ox + oy * oy - c.radius * c.radius;
    const double disc = b * b - 4.0 * a * cc;
    if (disc >= 0.0) {
      const double s = std::sqrt(disc);
      for (double t : {(-b - s) / (2.0 * a), (-b + s) / (2.0 * a)}) {
        const double z = o.z() + t * d.z();
        if (t > 1e-9 && z >= c.z0 && z <= c.z1) {
          best = std::min(best, t);
          break;
        }
      }
    }
  }
  if (std::fabs(d.z()) > 1e-12) {
    for (double zc : {c.z0, c.z1}) {
      const double t = (zc - o.z()) / d.z();
      if (t <= 1e-9 || t >= best) continue;
      const double x = ox + t * d.x(), y = oy + t * d.y();
      if (x * x + y * y <= c.radius * c.radius) best = t;
    }
  }
  return best;
}

}  // namespace

double Scene::Raycast(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                      double max_range) const {
  double best = kInf;
  if (dir.z() < -1e-12) {
    const double t = (ground_z - origin.z()) / dir.z();
    if (t > 0.0) best = t;
  }
  for (const auto& b : boxes) best = std::min(best, HitBox(b, origin, dir));
  for (const auto& c : cylinders) best = std::min(best, HitCylinder(c, origin, dir));
  return best <= max_range ? best : kInf;
}

Scene Scene::Street(uint32_t seed, double x0, double x1, double road_half_width,
                    double curb_height) {
  Scene s;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double w = road_half_width;
  const double walk = 3.0;
  // Sidewalks, raised by the curb height.
  s.boxes.push_back({{x0, w, 0.0}, {x1, w + walk, curb_height}});
  s.boxes.push_back({{x0, -w - walk, 0.0}, {x1, -w, curb_height}});
  for (int side : {+1, -1}) {
    // Facades: segments of 8..30 m with gaps, set back 0..4 m from the back of the sidewalk.
    double x = x0;
    while (x < x1) {
      const double len = 8.0 + 22.0 * u(rng);
      const double gap = u(rng) < 0.3 ? 5.0 + 15.0 * u(rng) : 0.0;
      const double setback = 4.0 * u(rng);
      const double height = 6.0 + 14.0 * u(rng);
      const double ya = side * (w + walk + setback), yb = side * (w + walk + setback + 12.0);
      s.boxes.push_back(
          {{x, std::min(ya, yb), 0.0}, {std::min(x + len, x1), std::max(ya, yb), height}});
      x += len + gap;
    }
    // Trees and poles on the sidewalk, parked cars along the curb.
    for (double xt = x0 + 4.0 * u(rng); xt < x1; xt += 8.0 + 10.0 * u(rng)) {
      const double yt = side * (w + 1.0 + 1.0 * u(rng));
      if (u(rng) < 0.6) {
        s.cylinders.push_back({xt, yt, 0.12 + 0.1 * u(rng), 0.0, 2.5 + u(rng)});
        s.cylinders.push_back({xt, yt, 1.5 + 1.0 * u(rng), 3.0 + u(rng), 6.0 + 2.0 * u(rng)});
      } else {
        s.cylinders.push_back({xt, yt, 0.08, 0.0, 5.0 + 3.0 * u(rng)});
      }
    }
    for (double xc = x0 + 6.0 * u(rng); xc + 4.5 < x1; xc += 5.0 + 12.0 * u(rng)) {
      if (u(rng) < 0.5) continue;
      const double y_in = side * (w - 0.3), y_out = side * (w - 0.3 - 1.8);
      s.boxes.push_back({{xc, std::min(y_in, y_out), 0.2}, {xc + 4.5, std::max(y_in, y_out), 1.5}});
    }
  }
  return s;
}

Scan SimulateScan(const Scene& scene, const LidarModel& lidar,
                  const Eigen::Isometry3d& T_world_sensor, uint32_t seed) {
  Scan scan;
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, lidar.range_noise > 0.0 ? lidar.range_noise : 1e-30);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const Eigen::Matrix3d R = T_world_sensor.rotation();
  const Eigen::Vector3d o = T_world_sensor.translation();
  const int beams = lidar.beams.size();
  std::vector<double> ce(beams), se(beams);
  for (int b = 0; b < beams; ++b) {
    ce[b] = std::cos(lidar.beams.elevation_deg[b] * kPi / 180.0);
    se[b] = std::sin(lidar.beams.elevation_deg[b] * kPi / 180.0);
  }
  scan.points.reserve(static_cast<size_t>(lidar.azimuth_steps) * beams);
  for (int a = 0; a < lidar.azimuth_steps; ++a) {
    const double az = 2.0 * kPi * (a + 0.5) / lidar.azimuth_steps - kPi;
    const double ca = std::cos(az), sa = std::sin(az);
    for (int b = 0; b < beams; ++b) {
      const Eigen::Vector3d d_s(ce[b] * ca, ce[b] * sa, se[b]);
      const double r = scene.Raycast(o, R * d_s, lidar.max_range);
      const double n = noise(rng);
      const double drop = u(rng);
      if (!std::isfinite(r) || drop < lidar.dropout) continue;
      const double rn = r + (lidar.range_noise > 0.0 ? n : 0.0);
      if (rn < lidar.min_range || rn > lidar.max_range) continue;
      const Eigen::Vector3d p = d_s * rn;
      scan.points.push_back(
          {static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()), 0.5f});
      scan.ring.push_back(static_cast<uint16_t>(b));
    }
  }
  return scan;
}

}  // namespace gridloc
