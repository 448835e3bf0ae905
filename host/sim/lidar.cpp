// Multi-beam LiDAR sweeps: OpenMP over firing azimuths, one column cast per azimuth, counter-based
// noise per ray, then a serial compaction in ring order.
#include "host/sim/lidar.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>

#include "gridloc/error.hpp"
#include "host/sim/random.hpp"

namespace gridloc::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;

bool SameTable(const BeamTable& a, const BeamTable& b) {
  return a.elevation_deg == b.elevation_deg;
}

}  // namespace

LidarSpec MakeLidarSpec(const BeamTable& table, int azimuth_steps, double max_range,
                        double range_noise, double dropout) {
  LidarSpec s;
  s.table = table;
  if (SameTable(table, BeamTable::Vlp16())) {
    s.key = "vlp16";
    s.azimuth_steps = 1800;  // 0.2 deg at 10 Hz
    s.min_range = 0.5;
    s.max_range = 100.0;
  } else if (SameTable(table, BeamTable::Hdl64e())) {
    s.key = "hdl64e";
    s.azimuth_steps = 2000;  // 0.18 deg at 10 Hz
    s.min_range = 0.9;
    s.max_range = 120.0;
  } else if (SameTable(table, BeamTable::Planar())) {
    s.key = "planar";
    s.azimuth_steps = 1440;  // 0.25 deg
    s.min_range = 0.1;
    s.max_range = 80.0;
  } else {
    throw Error(ErrorCode::kInvalidArgument,
                "simulate: beam table '" + table.name +
                    "' is not one of BeamTable::Vlp16(), Hdl64e(), Planar()");
  }
  if (azimuth_steps > 0) s.azimuth_steps = azimuth_steps;
  if (max_range > 0.0) s.max_range = max_range;
  s.range_noise = range_noise;
  s.dropout = dropout;
  return s;
}

SweepSimulator::SweepSimulator(const LidarSpec& spec) : spec_(spec) {
  const int n = spec_.table.size();
  geom_.beams = n;
  geom_.tan_el.resize(n);
  geom_.cos_el.resize(n);
  geom_.sin_el.resize(n);
  geom_.rho_max.resize(n);
  for (int b = 0; b < n; ++b) {
    const double el = spec_.table.elevation_deg[b] * kPi / 180.0;
    geom_.tan_el[b] = std::tan(el);
    geom_.cos_el[b] = std::cos(el);
    geom_.sin_el[b] = std::sin(el);
    // Slightly beyond the maximum range so that noise can still push a return inside it.
    geom_.rho_max[b] = (spec_.max_range + 4.0 * spec_.range_noise) * geom_.cos_el[b];
  }
  const size_t slots = static_cast<size_t>(n) * spec_.azimuth_steps;
  slots_.assign(slots * 4, 0.0f);
  valid_.assign(slots, 0);
}

void SweepSimulator::Run(const World& world, const DynamicSet* dynamic, double x, double y,
                         double z, double yaw, uint64_t key, int threads, Sweep* out) {
  const int beams = geom_.beams;
  const int steps = spec_.azimuth_steps;
  const double phase = ToUniform(Hash(key, 0xfeedULL)) * 2.0 * kPi / steps;
  const LidarSpec& L = spec_;
  const int team = threads > 0 ? threads : omp_get_max_threads();

#pragma omp parallel num_threads(team)
  {
    ColumnHits hits;
    hits.Resize(beams);
#pragma omp for schedule(static)
    for (int a = 0; a < steps; ++a) {
      const double az = phase + 2.0 * kPi * a / steps;  // sensor frame, 0 = forward, CCW
      const double ca = std::cos(az), sa = std::sin(az);
      const double dx = std::cos(az + yaw), dy = std::sin(az + yaw);
      world.CastColumn(x, y, z, dx, dy, geom_, dynamic, &hits);
      for (int b = 0; b < beams; ++b) {
        const size_t slot = static_cast<size_t>(b) * steps + a;
        valid_[slot] = 0;
        const int32_t id = hits.prim[b];
        if (id == kHitNone) continue;
        const double r = hits.rho[b] / geom_.cos_el[b];
        const uint64_t h = Hash(key, static_cast<uint64_t>(b), static_cast<uint64_t>(a));
        const double rn = r + L.range_noise * ToNormal(h);
        if (rn < L.min_range || rn > L.max_range) continue;
        const double q = r / L.max_range;
        if (ToUniform(Mix64(h ^ 0x1234ULL)) < L.dropout + 0.15 * q * q * q * q) continue;
        // Intensity: the surface's reflectivity, weaker at grazing incidence.
        const double wdx = geom_.cos_el[b] * dx, wdy = geom_.cos_el[b] * dy, wdz = geom_.sin_el[b];
        double refl = 0.12, n[3] = {0.0, 0.0, 1.0};
        if (id != kHitGround) {
          const Prim& p =
              id >= kDynamicBase ? dynamic->prims()[id - kDynamicBase] : world.prims()[id];
          refl = p.reflectivity;
          FaceNormal(p, hits.face[b], x + r * wdx, y + r * wdy, z + r * wdz, n);
        }
        const double cos_inc = std::fabs(n[0] * wdx + n[1] * wdy + n[2] * wdz);
        const double inten = refl * (0.35 + 0.65 * cos_inc) + 0.02 * ToNormal(Mix64(h ^ 0x5678ULL));
        float* o = &slots_[slot * 4];
        o[0] = static_cast<float>(rn * geom_.cos_el[b] * ca);
        o[1] = static_cast<float>(rn * geom_.cos_el[b] * sa);
        o[2] = static_cast<float>(rn * geom_.sin_el[b]);
        o[3] = static_cast<float>(std::clamp(inten, 0.0, 1.0));
        valid_[slot] = 1;
      }
    }
  }
  out->xyzi.clear();
  out->ring.clear();
  const size_t slots = valid_.size();
  for (size_t i = 0; i < slots; ++i) {
    if (!valid_[i]) continue;
    out->xyzi.insert(out->xyzi.end(), &slots_[i * 4], &slots_[i * 4] + 4);
    out->ring.push_back(static_cast<uint8_t>(i / steps));
  }
}

}  // namespace gridloc::sim
