// Host side of candidate scoring (Guo §IV-B eqs. 9-10): kernel inputs, then the motion prior,
// argmax, surface statistics, quadratic refinement and Laplace covariance from the scores.
#include "host/scan_match.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>

#include "gridloc/error.hpp"

namespace gridloc::internal {
namespace {

int AngularHalf(const SearchParameters& s) {
  return static_cast<int>(std::floor(s.angular_window_rad / s.angular_step_rad + 1e-9));
}

}  // namespace

WeightedCloud MergePoints(const WeightedCloud& cloud, double cell_m, double max_range_m,
                          const std::string& what) {
  WeightedCloud out;
  out.stamp = cloud.stamp;
  const double r2 = max_range_m * max_range_m;
  std::map<std::pair<int64_t, int64_t>, std::array<double, 3>> cells;
  int64_t index = 0;
  for (const WeightedPoint& p : cloud.points) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z) || !std::isfinite(p.w))
      throw Error(ErrorCode::kInvalidInput, what + ": non-finite weighted point");
    if (!(p.w > 0.0f) || static_cast<double>(p.x) * p.x + static_cast<double>(p.y) * p.y > r2)
      continue;
    const auto key = cell_m > 0.0
                         ? std::make_pair(static_cast<int64_t>(std::floor(p.x / cell_m)),
                                          static_cast<int64_t>(std::floor(p.y / cell_m)))
                         : std::make_pair(index++, int64_t{0});
    auto& c = cells[key];
    c[0] += static_cast<double>(p.w) * p.x;
    c[1] += static_cast<double>(p.w) * p.y;
    c[2] += p.w;
  }
  out.points.reserve(cells.size());
  for (const auto& [key, c] : cells)
    out.points.push_back({static_cast<float>(c[0] / c[2]), static_cast<float>(c[1] / c[2]), 0.0f,
                          static_cast<float>(c[2])});
  return out;
}

PreparedMatch PrepareHeadings(const WeightedCloud& cloud, const GridGeometry& g, double x,
                              double y, const std::vector<double>& headings) {
  if (g.cells() == 0 || !(g.resolution > 0.0))
    throw Error(ErrorCode::kInvalidArgument, "score candidates: empty likelihood field");
  if (!std::isfinite(x) || !std::isfinite(y))
    throw Error(ErrorCode::kInvalidArgument, "score candidates: non-finite prediction");
  for (double th : headings)
    if (!std::isfinite(th))
      throw Error(ErrorCode::kInvalidArgument, "score candidates: non-finite heading");
  PreparedMatch m;
  float wmax = 0.0f;
  for (size_t i = 0; i < cloud.points.size(); ++i) {
    const WeightedPoint& q = cloud.points[i];
    if (!std::isfinite(q.x) || !std::isfinite(q.y) || !std::isfinite(q.z) || !std::isfinite(q.w))
      throw Error(ErrorCode::kInvalidInput,
                  "score candidates: non-finite weighted point " + std::to_string(i));
    if (q.w > 0.0f) wmax = std::max(wmax, q.w);
  }
  for (const WeightedPoint& q : cloud.points) {
    if (!(q.w > 0.0f)) continue;
    m.points4.insert(m.points4.end(), {q.x, q.y, q.z, q.w});
    const int32_t wq = std::max<int32_t>(
        1, static_cast<int32_t>(std::lround(static_cast<double>(q.w) / wmax * kScoreWeightMax)));
    m.wq.push_back(wq);
    m.weight_sum_q += wq;
  }
  if (m.wq.empty())
    throw Error(ErrorCode::kInvalidInput, "score candidates: no point with positive weight");
  GlScoreParams& p = m.params;
  p.num_points = static_cast<int32_t>(m.wq.size());
  p.num_angles = static_cast<int32_t>(headings.size());
  if (2 * static_cast<int64_t>(p.num_angles) * p.num_points > INT32_MAX)
    throw Error(ErrorCode::kInvalidArgument, "score candidates: too many headings x points");
  p.step = 1;
  p.nx = p.ny = 1;
  p.num_candidates = p.num_angles;
  p.width = g.width;
  p.height = g.height;
  p.inv_resolution = static_cast<float>(1.0 / g.resolution);
  p.px0 = static_cast<float>((x - g.origin_x) / g.resolution);
  p.py0 = static_cast<float>((y - g.origin_y) / g.resolution);
  m.trig.resize(2 * headings.size());
  for (size_t a = 0; a < headings.size(); ++a) {
    m.trig[2 * a] = static_cast<float>(std::cos(headings[a]));
    m.trig[2 * a + 1] = static_cast<float>(std::sin(headings[a]));
  }
  // Kish's effective sample size of the weights binned at two field cells in the sensor frame:
  // points on the same bit of wall are not independent observations.
  {
    const double bin = 2.0 * g.resolution;
    std::vector<std::pair<int64_t, double>> bins;
    bins.reserve(m.wq.size());
    for (size_t i = 0; i < m.wq.size(); ++i) {
      const int64_t bx = static_cast<int64_t>(std::floor(m.points4[4 * i] / bin));
      const int64_t by = static_cast<int64_t>(std::floor(m.points4[4 * i + 1] / bin));
      bins.emplace_back((bx << 32) ^ (by & 0xffffffffLL), m.wq[i]);
    }
    std::sort(bins.begin(), bins.end());
    double sum = 0.0, sum2 = 0.0, acc = 0.0;
    for (size_t i = 0; i < bins.size(); ++i) {
      acc += bins[i].second;
      if (i + 1 == bins.size() || bins[i + 1].first != bins[i].first) {
        sum += acc;
        sum2 += acc * acc;
        acc = 0.0;
      }
    }
    m.effective_points = sum2 > 0.0 ? sum * sum / sum2 : 0.0;
  }
  return m;
}

PreparedMatch PrepareMatch(const WeightedCloud& cloud, const LikelihoodField& field,
                           const Pose2& prediction, const SearchParameters& search) {
  const GridGeometry& g = field.geometry;
  if (static_cast<int64_t>(field.value.size()) != g.cells())
    throw Error(ErrorCode::kInvalidArgument, "score candidates: empty likelihood field");
  if (!std::isfinite(prediction.yaw))
    throw Error(ErrorCode::kInvalidArgument, "score candidates: non-finite prediction");
  if (search.linear_step_cells <= 0 || search.linear_window_cells < 0 ||
      search.linear_window_cells > 100000)
    throw Error(ErrorCode::kInvalidArgument,
                "score candidates: linear step must be > 0 and the window in [0, 100000] cells");
  if (!(search.angular_step_rad > 0.0) || !std::isfinite(search.angular_step_rad) ||
      !(search.angular_window_rad >= 0.0) || !std::isfinite(search.angular_window_rad) ||
      search.angular_window_rad / search.angular_step_rad > 100000.0)
    throw Error(ErrorCode::kInvalidArgument,
                "score candidates: angular step must be > 0 and the window >= 0 (at most 1e5 steps)");
  const int half_a = AngularHalf(search);
  std::vector<double> headings(2 * half_a + 1);
  for (int a = 0; a <= 2 * half_a; ++a)
    headings[a] = prediction.yaw + (a - half_a) * search.angular_step_rad;
  PreparedMatch m = PrepareHeadings(cloud, g, prediction.x, prediction.y, headings);
  GlScoreParams& p = m.params;
  p.step = search.linear_step_cells;
  p.half_x = p.half_y = search.linear_window_cells / search.linear_step_cells;
  p.nx = p.ny = 2 * p.half_x + 1;
  const int64_t candidates = static_cast<int64_t>(p.num_angles) * p.nx * p.ny;
  if (candidates > (int64_t{1} << 28))
    throw Error(ErrorCode::kInvalidArgument, "score candidates: the window is too large");
  p.num_candidates = static_cast<int32_t>(candidates);
  return m;
}

void CandidateOffset(const GlScoreParams& p, double resolution, double angular_step, int64_t c,
                     double* dx, double* dy, double* dyaw) {
  const int64_t per_angle = static_cast<int64_t>(p.nx) * p.ny;
  const int64_t a = c / per_angle, r = c - a * per_angle;
  const int64_t jy = r / p.nx, jx = r - jy * p.nx;
  *dx = static_cast<double>((jx - p.half_x) * p.step) * resolution;
  *dy = static_cast<double>((jy - p.half_y) * p.step) * resolution;
  *dyaw = static_cast<double>(a - (p.num_angles - 1) / 2) * angular_step;
}

ScanMatchResult SummarizeMatch(const PreparedMatch& in, const std::vector<int64_t>& scores,
                               const LikelihoodField& field, const Pose2& prediction,
                               const SearchParameters& search, const MotionPrior& prior) {
  const GlScoreParams& p = in.params;
  const double res = field.geometry.resolution;
  const double astep = search.angular_step_rad;
  ScanMatchResult r;
  r.candidates = p.num_candidates;
  r.num_angles = p.num_angles;
  r.nx = p.nx;
  r.ny = p.ny;
  r.points = p.num_points;
  const double norm =
      static_cast<double>(in.weight_sum_q) * static_cast<double>(LikelihoodField::kLikelihoodMax);
  // Guo eq. (9): measurement score times the Gaussian motion prior (applied here, on the host).
  const double ixy = std::isinf(prior.sigma_xy) ? 0.0 : 1.0 / (prior.sigma_xy * prior.sigma_xy);
  const double ith = std::isinf(prior.sigma_yaw) ? 0.0 : 1.0 / (prior.sigma_yaw * prior.sigma_yaw);
  std::vector<double> post(scores.size());
  double sum = 0.0;
  for (int64_t c = 0; c < p.num_candidates; ++c) {
    double dx, dy, dth;
    CandidateOffset(p, res, astep, c, &dx, &dy, &dth);
    const double lp = -0.5 * ((dx * dx + dy * dy) * ixy + dth * dth * ith);
    post[c] = static_cast<double>(scores[c]) / norm * std::exp(lp);
    sum += post[c];
    if (r.best_index < 0 || post[c] > post[r.best_index]) r.best_index = c;  // ties: lowest
  }
  const int64_t b = r.best_index;
  r.best_score = r.max_score = post[b];
  r.best_raw = scores[b];
  r.best_measurement = static_cast<double>(scores[b]) / norm;
  r.mean_score = sum / static_cast<double>(p.num_candidates);
  double dx, dy, dth;
  CandidateOffset(p, res, astep, b, &dx, &dy, &dth);
  r.best_pose = {prediction.x + dx, prediction.y + dy, prediction.yaw + dth};

  // Index coordinates (jx, jy, a) of a candidate, and the surface at clamped coordinates.
  const int n[3] = {p.nx, p.ny, p.num_angles};
  const auto coords = [&](int64_t c, int* k) {
    const int64_t per_angle = static_cast<int64_t>(p.nx) * p.ny;
    k[2] = static_cast<int>(c / per_angle);
    const int64_t rr = c - k[2] * per_angle;
    k[1] = static_cast<int>(rr / p.nx);
    k[0] = static_cast<int>(rr - static_cast<int64_t>(k[1]) * p.nx);
  };
  const auto at = [&](const int* k) {
    return post[(static_cast<int64_t>(k[2]) * p.ny + k[1]) * p.nx + k[0]];
  };
  const auto logat = [&](const int* k) { return std::log(std::max(at(k), 1e-300)); };
  int kb[3];
  coords(b, kb);

  // Second-best distinct peak: the highest local maximum (3x3x3, non-strict) at least 3 steps
  // from the best along some axis.
  r.second_peak = 0.0;
  for (int64_t c = 0; c < p.num_candidates; ++c) {
    int k[3];
    coords(c, k);
    if (std::max({std::abs(k[0] - kb[0]), std::abs(k[1] - kb[1]), std::abs(k[2] - kb[2])}) < 3)
      continue;
    if (post[c] <= r.second_peak) continue;
    bool peak = true;
    for (int d2 = -1; d2 <= 1 && peak; ++d2)
      for (int d1 = -1; d1 <= 1 && peak; ++d1)
        for (int d0 = -1; d0 <= 1 && peak; ++d0) {
          const int q[3] = {k[0] + d0, k[1] + d1, k[2] + d2};
          if (q[0] < 0 || q[1] < 0 || q[2] < 0 || q[0] >= n[0] || q[1] >= n[1] || q[2] >= n[2])
            continue;
          peak = at(q) <= post[c];
        }
    if (peak) {
      r.second_peak = post[c];
      r.second_index = c;
    }
  }
  r.peak_ratio = r.max_score > 0.0 ? r.second_peak / r.max_score : 0.0;

  // Sub-step refinement: parabola through log(score) at the best and its neighbours per axis.
  const double h[3] = {p.step * res, p.step * res, astep};
  double delta[3] = {0.0, 0.0, 0.0};
  for (int ax = 0; ax < 3; ++ax) {
    if (kb[ax] < 1 || kb[ax] > n[ax] - 2) continue;
    int lo[3] = {kb[0], kb[1], kb[2]}, hi[3] = {kb[0], kb[1], kb[2]};
    lo[ax] -= 1;
    hi[ax] += 1;
    const double fm = logat(lo), f0 = logat(kb), fp = logat(hi);
    const double den = fm - 2.0 * f0 + fp;
    if (den < 0.0) delta[ax] = std::clamp(0.5 * (fm - fp) / den, -0.5, 0.5);
  }
  r.refined_pose = {r.best_pose.x + delta[0] * h[0], r.best_pose.y + delta[1] * h[1],
                    r.best_pose.yaw + delta[2] * h[2]};

  // Laplace approximation: Sigma = (-Hessian of the log posterior)^-1 at the best, by central
  // differences (the stencil moved inside the window at its border), in (m, m, rad). The eq. (10)
  // score is a normalized sum, not a likelihood: read as the mean of per-point log-likelihoods,
  // the log-likelihood of the scan is n_eff * log(score), with n_eff the effective number of
  // independent points (PreparedMatch::effective_points). The prior adds its own information.
  int kc[3];
  for (int ax = 0; ax < 3; ++ax) kc[ax] = n[ax] < 3 ? kb[ax] : std::clamp(kb[ax], 1, n[ax] - 2);
  const auto logmeas = [&](const int* k) {
    const int64_t c = (static_cast<int64_t>(k[2]) * p.ny + k[1]) * p.nx + k[0];
    return std::log(std::max(static_cast<double>(scores[c]) / norm, 1e-300));
  };
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();  // -Hessian of log(measurement)
  const double f0 = logmeas(kc);
  for (int i = 0; i < 3; ++i) {
    if (n[i] < 3) continue;
    int lo[3] = {kc[0], kc[1], kc[2]}, hi[3] = {kc[0], kc[1], kc[2]};
    lo[i] -= 1;
    hi[i] += 1;
    A(i, i) = -(logmeas(lo) - 2.0 * f0 + logmeas(hi)) / (h[i] * h[i]);
    for (int j = i + 1; j < 3; ++j) {
      if (n[j] < 3) continue;
      int pp[3] = {kc[0], kc[1], kc[2]}, pm[3] = {kc[0], kc[1], kc[2]};
      int mp[3] = {kc[0], kc[1], kc[2]}, mm[3] = {kc[0], kc[1], kc[2]};
      pp[i] += 1, pp[j] += 1, pm[i] += 1, pm[j] -= 1, mp[i] -= 1, mp[j] += 1, mm[i] -= 1,
          mm[j] -= 1;
      A(i, j) = A(j, i) =
          -(logmeas(pp) - logmeas(pm) - logmeas(mp) + logmeas(mm)) / (4.0 * h[i] * h[j]);
    }
  }
  r.effective_points = in.effective_points;
  A *= std::max(in.effective_points, 1.0);
  A += Eigen::Vector3d(ixy, ixy, ith).asDiagonal();
  // In units of the window half-extent, curvatures are floored at 1: no variance beyond it.
  Eigen::Vector3d half;
  half << std::max(p.half_x, 1) * h[0], std::max(p.half_y, 1) * h[1],
      std::max((p.num_angles - 1) / 2, 1) * h[2];
  const Eigen::Matrix3d D = half.asDiagonal();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(D * A * D);
  const Eigen::Vector3d lam = eig.eigenvalues().cwiseMax(1.0);
  const Eigen::Matrix3d scaled_cov =
      eig.eigenvectors() * lam.cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
  r.covariance = D * scaled_cov * D;
  return r;
}

}  // namespace gridloc::internal
