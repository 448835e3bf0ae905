// Host work around the weighting kernels: validation, row assignment, parameters, compaction.
#include "host/scan_prep.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <sstream>

#include "gridloc/error.hpp"

namespace gridloc::internal {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

// Table ring numbers sorted by ascending elevation; rank_of[ring] = row.
std::vector<int> RowOfTableRing(const BeamTable& beams) {
  std::vector<int> order(beams.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return beams.elevation_deg[a] < beams.elevation_deg[b]; });
  std::vector<int> rank_of(beams.size());
  for (int r = 0; r < beams.size(); ++r) rank_of[order[r]] = r;
  return rank_of;
}

// Elevation of a point in degrees (gl_fast_atan2: ~1e-5 rad, far below any beam spacing).
float ElevationDeg(const PointXYZI& p) {
  return gl_fast_atan2(p.z, std::sqrt(p.x * p.x + p.y * p.y)) * static_cast<float>(1.0 / kDeg);
}

void Validate(const Scan& scan, const WeightingOptions& o) {
  auto bad = [](const std::string& what) { throw Error(ErrorCode::kInvalidArgument, what); };
  if (o.beams.size() == 0) bad("weighting: the beam table '" + o.beams.name + "' is empty");
  for (float e : o.beams.elevation_deg)
    if (!std::isfinite(e) || e <= -90.0f || e >= 90.0f)
      bad("weighting: beam table '" + o.beams.name + "' has an elevation outside (-90, 90) deg");
  if (!o.ring_compression && !o.vertical_surfaces && !o.all_points_vertical)
    bad("weighting: no extractor enabled");
  if (!(o.mount_height > 0.0f)) bad("weighting: mount_height must be > 0");
  if (!(o.alpha < o.beta) || !std::isfinite(o.alpha) || !std::isfinite(o.beta))
    bad("weighting: need finite alpha < beta (Guo eq. 3)");
  if (!std::isfinite(o.min_feature_height)) bad("weighting: min_feature_height must be finite");
  if (!(o.slope_tolerance >= 0.0f) || o.slope_tolerance > 0.2f)
    bad("weighting: slope_tolerance must be in [0, 0.2]");
  if (!(o.min_range >= 0.0f) || !(o.max_range > o.min_range) || o.max_range > 10000.0f)
    bad("weighting: need 0 <= min_range < max_range <= 10000");
  if (o.azimuth_bins < 8 || o.azimuth_bins > (1 << 16))
    bad("weighting: azimuth_bins must be in [8, 65536]");
  if (!(o.max_normal_angle_deg > 0.0f) || o.max_normal_angle_deg > 90.0f)
    bad("weighting: max_normal_angle_deg must be in (0, 90]");
  if (!(o.neighbor_abs >= 0.0f) || !(o.neighbor_rel >= 0.0f))
    bad("weighting: negative neighbour limit");
  if (!(o.vertical_weight > 0.0f)) bad("weighting: vertical_weight must be > 0");
  for (int b : o.ring_beams)
    if (b < 0 || b >= o.beams.size())
      bad("weighting: ring_beams names beam " + std::to_string(b) + " outside the " +
          std::to_string(o.beams.size()) + "-beam table");
  if (scan.points.empty())
    throw Error(ErrorCode::kInvalidInput, "weighting: the scan has no points");
  if (scan.points.size() >= static_cast<size_t>(INT32_MAX))
    throw Error(ErrorCode::kInvalidInput, "weighting: the scan has too many points");
  if (!scan.ring.empty() && scan.ring.size() != scan.points.size())
    throw Error(ErrorCode::kInvalidInput, "weighting: ring field has " +
                                              std::to_string(scan.ring.size()) + " entries for " +
                                              std::to_string(scan.points.size()) + " points");
}

}  // namespace

std::vector<int32_t> RingsFromAzimuthWrap(const Scan& scan, int* num_rings) {
  const int64_t n = static_cast<int64_t>(scan.points.size());
  std::vector<float> yaw(n);
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < n; ++i) {
    const auto& p = scan.points[i];
    yaw[i] = std::isfinite(p.x) && std::isfinite(p.y) ? gl_fast_atan2(p.y, p.x) : NAN;
  }
  std::vector<int32_t> ring(n, 0);
  int current = 0;
  bool crossed_rear = false;
  float prev = 0.0f;
  bool have_prev = false;
  const float pi = static_cast<float>(kPi);
  for (int64_t i = 0; i < n; ++i) {
    if (std::isnan(yaw[i])) {
      ring[i] = -1;
      continue;
    }
    if (have_prev) {
      const float d = yaw[i] - prev;
      if (d < -pi) {
        crossed_rear = true;
      } else if (crossed_rear && prev < 0.0f && yaw[i] >= 0.0f && d < 0.5f * pi) {
        ++current;
        crossed_rear = false;
      }
    }
    ring[i] = current;
    prev = yaw[i];
    have_prev = true;
  }
  *num_rings = have_prev ? current + 1 : 0;
  return ring;
}

std::vector<int32_t> AssignRows(const Scan& scan, const WeightingOptions& o, RingSource* used) {
  const BeamTable& beams = o.beams;
  const std::vector<int> row_of = RowOfTableRing(beams);
  RingSource source = o.ring_source;
  std::vector<int32_t> rows(scan.points.size(), -1);

  if (source == RingSource::kRingField || (source == RingSource::kAuto && !scan.ring.empty())) {
    if (scan.ring.empty())
      throw Error(ErrorCode::kInvalidInput,
                  "weighting: ring_source=ring_field but the scan has no ring field");
    for (size_t i = 0; i < rows.size(); ++i) {
      if (scan.ring[i] >= beams.size())
        throw Error(ErrorCode::kInvalidInput, "weighting: point " + std::to_string(i) +
                                                  " has ring " + std::to_string(scan.ring[i]) +
                                                  " outside the " + std::to_string(beams.size()) +
                                                  "-beam table '" + beams.name + "'");
      rows[i] = row_of[scan.ring[i]];
    }
    *used = RingSource::kRingField;
    return rows;
  }

  if (source == RingSource::kAzimuthWrap || source == RingSource::kAuto) {
    int n = 0;
    std::vector<int32_t> ring = RingsFromAzimuthWrap(scan, &n);
    if (n == beams.size()) {
      // Rank the derived rings by their median elevation: row = rank. The rings are contiguous
      // runs of the point order, so each ring's elevations are one slice of `elev`.
      std::vector<float> elev(ring.size());
#pragma omp parallel for schedule(static)
      for (int64_t i = 0; i < static_cast<int64_t>(ring.size()); ++i)
        elev[i] = ring[i] >= 0 ? ElevationDeg(scan.points[i]) : NAN;
      std::vector<float> median(n, 0.0f);
      size_t begin = 0;
      for (int r = 0; r < n; ++r) {
        size_t end = begin;
        while (end < ring.size() && (ring[end] < 0 || ring[end] == r)) ++end;
        std::vector<float> v;
        v.reserve(end - begin);
        for (size_t i = begin; i < end; ++i)
          if (ring[i] == r) v.push_back(elev[i]);
        if (!v.empty()) {
          std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
          median[r] = v[v.size() / 2];
        }
        begin = end;
      }
      std::vector<int> order(n);
      std::iota(order.begin(), order.end(), 0);
      std::stable_sort(order.begin(), order.end(),
                       [&](int a, int b) { return median[a] < median[b]; });
      std::vector<int> rank(n);
      for (int r = 0; r < n; ++r) rank[order[r]] = r;
      for (size_t i = 0; i < rows.size(); ++i) rows[i] = ring[i] >= 0 ? rank[ring[i]] : -1;
      *used = RingSource::kAzimuthWrap;
      return rows;
    }
    if (source == RingSource::kAzimuthWrap)
      throw Error(ErrorCode::kInvalidInput,
                  "weighting: the azimuth wrap of the point order gives " + std::to_string(n) +
                      " rings, the beam table '" + beams.name + "' has " +
                      std::to_string(beams.size()));
  }

  // Nearest elevation in the table (sorted: row = rank), within 1 degree.
  std::vector<float> sorted(beams.elevation_deg);
  std::sort(sorted.begin(), sorted.end());
  const int nb = beams.size();
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < static_cast<int64_t>(rows.size()); ++i) {
    const auto& p = scan.points[i];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) continue;
    const float e = ElevationDeg(p);
    const int hi =
        static_cast<int>(std::lower_bound(sorted.begin(), sorted.end(), e) - sorted.begin());
    int best = -1;
    float best_d = 1.0f;
    for (int r = std::max(0, hi - 1); r <= std::min(nb - 1, hi); ++r) {
      const float d = std::fabs(sorted[r] - e);
      if (d <= best_d) {
        best_d = d;
        best = r;
      }
    }
    rows[i] = best;
  }
  *used = RingSource::kElevation;
  return rows;
}

PreparedScan PrepareScan(const Scan& scan, const WeightingOptions& o) {
  Validate(scan, o);
  PreparedScan in;
  in.stamp = scan.stamp;
  const int64_t n = static_cast<int64_t>(scan.points.size());
  in.stats.input_points = n;

  // Non-finite points: an error unless the caller asked to skip them.
  int64_t invalid = 0;
  int64_t first_invalid = -1;
  for (int64_t i = 0; i < n; ++i) {
    const auto& p = scan.points[i];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
      if (first_invalid < 0) first_invalid = i;
      ++invalid;
    }
  }
  if (invalid > 0 && !o.skip_invalid_points) {
    std::ostringstream msg;
    msg << "weighting: the scan has " << invalid << " non-finite point(s), the first at index "
        << first_invalid << " (set skip_invalid_points to drop them)";
    throw Error(ErrorCode::kInvalidInput, msg.str());
  }
  in.stats.invalid_points = invalid;

  in.rows = AssignRows(scan, o, &in.stats.ring_source);
  const int num_rows = o.beams.size();
  in.stats.rows = num_rows;
  in.stats.azimuth_bins = o.azimuth_bins;

  GlWeightParams& p = in.params;
  p.num_points = static_cast<gl_int>(n);
  p.num_rows = num_rows;
  p.azimuth_bins = o.azimuth_bins;
  p.extractors = (o.ring_compression ? GL_EXTRACT_RING : 0) |
                 (o.vertical_surfaces ? GL_EXTRACT_VERTICAL : 0) |
                 (o.all_points_vertical ? GL_EXTRACT_ALL : 0);
  p.mount_height = o.mount_height;
  p.alpha = o.alpha;
  p.min_range2 = o.min_range * o.min_range;
  p.max_range2 = o.max_range * o.max_range;
  p.neighbor_abs = o.neighbor_abs;
  p.neighbor_rel = o.neighbor_rel;
  p.max_normal_z = static_cast<float>(std::sin(o.max_normal_angle_deg * kDeg));
  p.vertical_weight = o.vertical_weight;
  p.range_quant = std::min(1.0e4f, 4.0e9f / p.max_range2);
  p.min_height = o.min_feature_height;
  p.min_tangent_z = static_cast<float>(std::cos(o.max_normal_angle_deg * kDeg));

  in.points.resize(4 * n);
  int64_t unassigned = 0, out_of_range = 0, eligible = 0;
#pragma omp parallel for schedule(static) reduction(+ : unassigned, out_of_range, eligible)
  for (int64_t i = 0; i < n; ++i) {
    const auto& q = scan.points[i];
    const bool finite = std::isfinite(q.x) && std::isfinite(q.y) && std::isfinite(q.z);
    float* d = &in.points[4 * i];
    d[0] = finite ? q.x : 0.0f;
    d[1] = finite ? q.y : 0.0f;
    d[2] = finite ? q.z : 0.0f;
    d[3] = std::isfinite(q.intensity) ? q.intensity : 0.0f;
    if (!finite) {
      in.rows[i] = -1;
    } else if (in.rows[i] < 0) {
      ++unassigned;
    } else {
      // The same predicate as gl_scatter_key, so the host's accounting matches the kernel's.
      const float r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
      if (!(r2 >= p.min_range2) || !(r2 <= p.max_range2) || (d[0] == 0.0f && d[1] == 0.0f))
        ++out_of_range;
      else
        ++eligible;
    }
  }
  in.stats.unassigned = unassigned;
  in.stats.out_of_range = out_of_range;
  in.eligible = eligible;

  in.border_xy.resize(2 * (o.azimuth_bins + 1));
  for (int b = 0; b <= o.azimuth_bins; ++b) {
    const double a = -kPi + 2.0 * kPi * b / o.azimuth_bins;
    in.border_xy[2 * b] = static_cast<float>(std::cos(a));
    in.border_xy[2 * b + 1] = static_cast<float>(std::sin(a));
  }

  // Guo eqs. (1)-(2): dr_plane of rows compared with the row above (both beams pointing down),
  // and each row's upper bound: beta less the ratio change that a ground slope (or vehicle
  // pitch) of slope_tolerance causes, about slope_tolerance * (cot th_i + cot th_{i+1}).
  std::vector<float> elev(num_rows);
  std::vector<int> ring_of_row(num_rows);
  {
    const std::vector<int> row_of = RowOfTableRing(o.beams);
    for (int r = 0; r < num_rows; ++r) {
      ring_of_row[row_of[r]] = r;
      elev[row_of[r]] = o.beams.elevation_deg[r];
    }
  }
  in.row_params.assign(2 * num_rows, 0.0f);
  for (int row = 0; row + 1 < num_rows; ++row) {
    const bool used = o.ring_beams.empty() || std::find(o.ring_beams.begin(), o.ring_beams.end(),
                                                        ring_of_row[row]) != o.ring_beams.end();
    if (!used || !(elev[row] < 0.0f) || !(elev[row + 1] < 0.0f)) continue;
    const double cot_inner = 1.0 / std::tan(-elev[row] * kDeg);
    const double cot_outer = 1.0 / std::tan(-elev[row + 1] * kDeg);
    in.row_params[2 * row] = static_cast<float>(o.mount_height * (cot_outer - cot_inner));
    in.row_params[2 * row + 1] =
        static_cast<float>(o.beta - o.slope_tolerance * (cot_outer + cot_inner));
  }
  return in;
}

WeightedCloud CompactWeights(const PreparedScan& in, const DenseWeights& dense) {
  WeightedCloud cloud;
  cloud.stamp = in.stamp;
  cloud.stats = in.stats;
  const size_t cells = dense.flags.size();
  for (size_t c = 0; c < cells; ++c) {
    const uint8_t f = dense.flags[c];
    if (!(f & GL_CELL_OCCUPIED)) continue;
    ++cloud.stats.cells_occupied;
    if (f & GL_CELL_RING) ++cloud.stats.ring_features;
    if (f & GL_CELL_VERTICAL) ++cloud.stats.vertical_features;
    const float* q = &dense.xyzw[4 * c];
    if (q[3] > 0.0f) cloud.points.push_back({q[0], q[1], q[2], q[3]});
  }
  cloud.stats.weighted_points = static_cast<int64_t>(cloud.points.size());
  cloud.stats.collisions = in.eligible - cloud.stats.cells_occupied;
  return cloud;
}

}  // namespace gridloc::internal
