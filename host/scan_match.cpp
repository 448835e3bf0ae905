// Host side of candidate scoring (Guo §IV-B eqs. 9-10): kernel inputs, then the motion prior,
// argmax, surface statistics, quadratic refinement and Laplace covariance from the scores.
#include "host/scan_match.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>

#include "gridloc/error.hpp"
#include "host/branch_bound.hpp"

namespace gridloc::internal {
namespace {

int AngularHalf(const SearchParameters& s) {
  return static_cast<int>(std::floor(s.angular_window_rad / s.angular_step_rad + 1e-9));
}

}  // namespace

WeightedCloud MergePoints(const WeightedCloud& cloud, double cell_m, double max_range_m,
                          const std::string& what) {
  // Each cell's sums in the scan's order, found through an open-addressing table of cell
  // indices (a tree map of the cells took a tenth of an ml run), then the cells sorted by key.
  struct Cell {
    int64_t ix, iy;
    double sx, sy, sw;
  };
  WeightedCloud out;
  out.stamp = cloud.stamp;
  const double r2 = max_range_m * max_range_m;
  size_t capacity = 16;
  while (capacity < 2 * cloud.points.size()) capacity *= 2;
  std::vector<int32_t> slots(capacity, -1);
  std::vector<Cell> cells;
  int64_t index = 0;
  for (const WeightedPoint& p : cloud.points) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z) || !std::isfinite(p.w))
      throw Error(ErrorCode::kInvalidInput, what + ": non-finite weighted point");
    if (!(p.w > 0.0f) || static_cast<double>(p.x) * p.x + static_cast<double>(p.y) * p.y > r2)
      continue;
    const int64_t ix = cell_m > 0.0 ? static_cast<int64_t>(std::floor(p.x / cell_m)) : index++;
    const int64_t iy = cell_m > 0.0 ? static_cast<int64_t>(std::floor(p.y / cell_m)) : 0;
    const uint64_t h = (static_cast<uint64_t>(ix) * 0x9E3779B97F4A7C15ULL) ^
                       (static_cast<uint64_t>(iy) * 0xC2B2AE3D27D4EB4FULL);
    size_t slot = static_cast<size_t>(h ^ (h >> 29)) & (capacity - 1);
    while (slots[slot] >= 0 && (cells[slots[slot]].ix != ix || cells[slots[slot]].iy != iy))
      slot = (slot + 1) & (capacity - 1);
    if (slots[slot] < 0) {
      slots[slot] = static_cast<int32_t>(cells.size());
      cells.push_back({ix, iy, 0.0, 0.0, 0.0});
    }
    Cell& c = cells[slots[slot]];
    c.sx += static_cast<double>(p.w) * p.x;
    c.sy += static_cast<double>(p.w) * p.y;
    c.sw += p.w;
  }
  std::sort(cells.begin(), cells.end(),
            [](const Cell& a, const Cell& b) { return a.ix != b.ix ? a.ix < b.ix : a.iy < b.iy; });
  out.points.reserve(cells.size());
  for (const Cell& c : cells)
    out.points.push_back({static_cast<float>(c.sx / c.sw), static_cast<float>(c.sy / c.sw), 0.0f,
                          static_cast<float>(c.sw)});
  return out;
}

PreparedMatch PrepareHeadings(const WeightedCloud& cloud, const GridGeometry& g, double x, double y,
                              const std::vector<double>& headings) {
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
  if (static_cast<int64_t>(field.value.size()) != field.geometry.cells())
    throw Error(ErrorCode::kInvalidArgument, "score candidates: empty likelihood field");
  return PrepareMatch(cloud, field.geometry, prediction, search);
}

PreparedMatch PrepareMatch(const WeightedCloud& cloud, const GridGeometry& g,
                           const Pose2& prediction, const SearchParameters& search) {
  if (!std::isfinite(prediction.yaw))
    throw Error(ErrorCode::kInvalidArgument, "score candidates: non-finite prediction");
  if (search.linear_step_cells <= 0 || search.linear_window_cells < 0 ||
      search.linear_window_cells > 100000)
    throw Error(ErrorCode::kInvalidArgument,
                "score candidates: linear step must be > 0 and the window in [0, 100000] cells");
  if (!(search.angular_step_rad > 0.0) || !std::isfinite(search.angular_step_rad) ||
      !(search.angular_window_rad >= 0.0) || !std::isfinite(search.angular_window_rad) ||
      search.angular_window_rad / search.angular_step_rad > 100000.0)
    throw Error(
        ErrorCode::kInvalidArgument,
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

namespace {

// The window's index space, k = (jx, jy, a), and the posterior (Guo eq. 9) of a raw score there.
struct WindowSpace {
  int n[3];     // nx, ny, num_angles
  int half[3];  // half_x, half_y, (num_angles - 1) / 2, in steps
  int step;     // linear step in cells
  double res, astep, norm, ixy, ith;

  WindowSpace(const PreparedMatch& in, double resolution, const SearchParameters& search,
              const MotionPrior& prior)
      : n{in.params.nx, in.params.ny, in.params.num_angles},
        half{in.params.half_x, in.params.half_y, (in.params.num_angles - 1) / 2},
        step(in.params.step),
        res(resolution),
        astep(search.angular_step_rad),
        norm(static_cast<double>(in.weight_sum_q) *
             static_cast<double>(LikelihoodField::kLikelihoodMax)),
        ixy(std::isinf(prior.sigma_xy) ? 0.0 : 1.0 / (prior.sigma_xy * prior.sigma_xy)),
        ith(std::isinf(prior.sigma_yaw) ? 0.0 : 1.0 / (prior.sigma_yaw * prior.sigma_yaw)) {}

  // The measurement times the Gaussian prior of the offset (sx, sy steps, sa heading steps).
  double Posterior(int64_t raw, int sx, int sy, int sa) const {
    const double dx = static_cast<double>(sx * step) * res;
    const double dy = static_cast<double>(sy * step) * res;
    const double dth = static_cast<double>(sa) * astep;
    const double lp = -0.5 * ((dx * dx + dy * dy) * ixy + dth * dth * ith);
    return static_cast<double>(raw) / norm * std::exp(lp);
  }
  double PosteriorAt(int64_t raw, const int* k) const {
    return Posterior(raw, k[0] - half[0], k[1] - half[1], k[2] - half[2]);
  }
  int64_t Index(const int* k) const {
    return (static_cast<int64_t>(k[2]) * n[1] + k[1]) * n[0] + k[0];
  }
  void Coords(int64_t c, int* k) const {
    const int64_t per_angle = static_cast<int64_t>(n[0]) * n[1];
    k[2] = static_cast<int>(c / per_angle);
    const int64_t rr = c - k[2] * per_angle;
    k[1] = static_cast<int>(rr / n[0]);
    k[0] = static_cast<int>(rr - static_cast<int64_t>(k[1]) * n[0]);
  }
  // The stencil centre of the best kb: moved inside the window at its border.
  void StencilCentre(const int* kb, int* kc) const {
    for (int ax = 0; ax < 3; ++ax) kc[ax] = n[ax] < 3 ? kb[ax] : std::clamp(kb[ax], 1, n[ax] - 2);
  }
};

// The pose, sub-step refinement and Laplace covariance at the best kb from the raw scores of
// the 3 x 3 x 3 stencil around StencilCentre(kb) (raw(k) is asked only for those).
template <typename Raw>
void FinishAtBest(const WindowSpace& w, const PreparedMatch& in, const Pose2& prediction,
                  const int* kb, const Raw& raw, ScanMatchResult* r) {
  const double h[3] = {w.step * w.res, w.step * w.res, w.astep};
  r->best_pose = {prediction.x + static_cast<double>((kb[0] - w.half[0]) * w.step) * w.res,
                  prediction.y + static_cast<double>((kb[1] - w.half[1]) * w.step) * w.res,
                  prediction.yaw + static_cast<double>(kb[2] - w.half[2]) * w.astep};
  const auto logpost = [&](const int* k) {
    return std::log(std::max(w.PosteriorAt(raw(k), k), 1e-300));
  };
  // Sub-step refinement: parabola through log(score) at the best and its neighbours per axis.
  double delta[3] = {0.0, 0.0, 0.0};
  for (int ax = 0; ax < 3; ++ax) {
    if (kb[ax] < 1 || kb[ax] > w.n[ax] - 2) continue;
    int lo[3] = {kb[0], kb[1], kb[2]}, hi[3] = {kb[0], kb[1], kb[2]};
    lo[ax] -= 1;
    hi[ax] += 1;
    const double fm = logpost(lo), f0 = logpost(kb), fp = logpost(hi);
    const double den = fm - 2.0 * f0 + fp;
    if (den < 0.0) delta[ax] = std::clamp(0.5 * (fm - fp) / den, -0.5, 0.5);
  }
  r->refined_pose = {r->best_pose.x + delta[0] * h[0], r->best_pose.y + delta[1] * h[1],
                     r->best_pose.yaw + delta[2] * h[2]};

  // Laplace approximation: Sigma = (-Hessian of the log posterior)^-1 at the best, by central
  // differences (the stencil moved inside the window at its border), in (m, m, rad). The eq. (10)
  // score is a normalized sum, not a likelihood: read as the mean of per-point log-likelihoods,
  // the log-likelihood of the scan is n_eff * log(score), with n_eff the effective number of
  // independent points (PreparedMatch::effective_points). The prior adds its own information.
  int kc[3];
  w.StencilCentre(kb, kc);
  const auto logmeas = [&](const int* k) {
    return std::log(std::max(static_cast<double>(raw(k)) / w.norm, 1e-300));
  };
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();  // -Hessian of log(measurement)
  const double f0 = logmeas(kc);
  for (int i = 0; i < 3; ++i) {
    if (w.n[i] < 3) continue;
    int lo[3] = {kc[0], kc[1], kc[2]}, hi[3] = {kc[0], kc[1], kc[2]};
    lo[i] -= 1;
    hi[i] += 1;
    A(i, i) = -(logmeas(lo) - 2.0 * f0 + logmeas(hi)) / (h[i] * h[i]);
    for (int j = i + 1; j < 3; ++j) {
      if (w.n[j] < 3) continue;
      int pp[3] = {kc[0], kc[1], kc[2]}, pm[3] = {kc[0], kc[1], kc[2]};
      int mp[3] = {kc[0], kc[1], kc[2]}, mm[3] = {kc[0], kc[1], kc[2]};
      pp[i] += 1, pp[j] += 1, pm[i] += 1, pm[j] -= 1, mp[i] -= 1, mp[j] += 1, mm[i] -= 1,
          mm[j] -= 1;
      A(i, j) = A(j, i) =
          -(logmeas(pp) - logmeas(pm) - logmeas(mp) + logmeas(mm)) / (4.0 * h[i] * h[j]);
    }
  }
  r->effective_points = in.effective_points;
  A *= std::max(in.effective_points, 1.0);
  A += Eigen::Vector3d(w.ixy, w.ixy, w.ith).asDiagonal();
  // In units of the window half-extent, curvatures are floored at 1: no variance beyond it.
  Eigen::Vector3d half;
  half << std::max(w.half[0], 1) * h[0], std::max(w.half[1], 1) * h[1],
      std::max(w.half[2], 1) * h[2];
  const Eigen::Matrix3d D = half.asDiagonal();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(D * A * D);
  const Eigen::Vector3d lam = eig.eigenvalues().cwiseMax(1.0);
  const Eigen::Matrix3d scaled_cov =
      eig.eigenvectors() * lam.cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
  r->covariance = D * scaled_cov * D;
}

void StartResult(const PreparedMatch& in, ScanMatchResult* r) {
  const GlScoreParams& p = in.params;
  r->candidates = p.num_candidates;
  r->num_angles = p.num_angles;
  r->nx = p.nx;
  r->ny = p.ny;
  r->points = p.num_points;
}

}  // namespace

ScanMatchResult SummarizeMatch(const PreparedMatch& in, const std::vector<int64_t>& scores,
                               const LikelihoodField& field, const Pose2& prediction,
                               const SearchParameters& search, const MotionPrior& prior) {
  const WindowSpace w(in, field.geometry.resolution, search, prior);
  const int64_t num = in.params.num_candidates;
  ScanMatchResult r;
  StartResult(in, &r);
  r.nodes_scored = num;
  // Guo eq. (9): measurement score times the Gaussian motion prior (applied here, on the host).
  std::vector<double> post(scores.size());
  double sum = 0.0;
  for (int64_t c = 0; c < num; ++c) {
    int k[3];
    w.Coords(c, k);
    post[c] = w.PosteriorAt(scores[c], k);
    sum += post[c];
    if (r.best_index < 0 || post[c] > post[r.best_index]) r.best_index = c;  // ties: lowest
  }
  const int64_t b = r.best_index;
  r.best_score = r.max_score = post[b];
  r.best_raw = scores[b];
  r.best_measurement = static_cast<double>(scores[b]) / w.norm;
  r.mean_score = sum / static_cast<double>(num);
  int kb[3];
  w.Coords(b, kb);

  // Second-best distinct peak: the highest local maximum (3x3x3, non-strict) at least 3 steps
  // from the best along some axis.
  r.second_peak = 0.0;
  for (int64_t c = 0; c < num; ++c) {
    int k[3];
    w.Coords(c, k);
    if (std::max({std::abs(k[0] - kb[0]), std::abs(k[1] - kb[1]), std::abs(k[2] - kb[2])}) < 3)
      continue;
    if (post[c] <= r.second_peak) continue;
    bool peak = true;
    for (int d2 = -1; d2 <= 1 && peak; ++d2)
      for (int d1 = -1; d1 <= 1 && peak; ++d1)
        for (int d0 = -1; d0 <= 1 && peak; ++d0) {
          const int q[3] = {k[0] + d0, k[1] + d1, k[2] + d2};
          if (q[0] < 0 || q[1] < 0 || q[2] < 0 || q[0] >= w.n[0] || q[1] >= w.n[1] ||
              q[2] >= w.n[2])
            continue;
          peak = post[w.Index(q)] <= post[c];
        }
    if (peak) {
      r.second_peak = post[c];
      r.second_index = c;
    }
  }
  r.peak_ratio = r.max_score > 0.0 ? r.second_peak / r.max_score : 0.0;
  FinishAtBest(
      w, in, prediction, kb, [&](const int* k) { return scores[w.Index(k)]; }, &r);
  return r;
}

ScanMatchResult SearchMatch(Backend& backend, const PreparedMatch& in,
                            const LikelihoodPyramid& pyramid, const Pose2& prediction,
                            const SearchParameters& search, const MotionPrior& prior,
                            const WindowSearchOptions& options) {
  if (search.linear_step_cells != 1)
    throw Error(ErrorCode::kInvalidArgument,
                "search candidates: branch and bound needs a linear step of 1 cell");
  if (pyramid.depth() < 1 || options.batch < 1 || options.max_nodes < 1 ||
      !(options.second_floor >= 0.0 && options.second_floor <= 1.0))
    throw Error(ErrorCode::kInvalidArgument,
                "search candidates: need a pyramid of depth >= 1, batch and max_nodes >= 1, "
                "second_floor in [0, 1]");
  const WindowSpace w(in, pyramid.geometry.resolution, search, prior);
  const int wc = w.half[0], ha = w.half[2];
  ScanMatchResult r;
  StartResult(in, &r);
  // A node's value: its bound times the prior's largest value over its block, the offset of
  // the block nearest to the prediction (a leaf: exactly SummarizeMatch's posterior).
  const auto value = [&](int64_t raw, int a, int ox, int oy, int x1, int y1) {
    return w.Posterior(raw, std::clamp(0, ox, x1), std::clamp(0, oy, y1), a - ha);
  };
  backend.BeginCandidateSearch(in, pyramid);
  BranchAndBound bnb(backend, pyramid, wc, w.n[2], false, pyramid.depth(), options.max_nodes,
                     value);
  bnb.ScoreTop();
  BnbNode best;
  const bool found = bnb.Run(0.0, nullptr, false, options.batch, &best);
  const auto done = [&] {
    r.nodes_scored = bnb.nodes_scored();
    r.budget_exceeded = bnb.exceeded();
    return r;
  };
  if (!found) return done();
  const int kb[3] = {best.ox + wc, best.oy + wc, best.a};
  r.best_index = w.Index(kb);
  r.best_score = r.max_score = best.bound;
  r.best_raw = best.raw;
  r.best_measurement = static_cast<double>(best.raw) / w.norm;

  // The second distinct peak: the best local maximum at least 3 steps from the best along some
  // axis (nodes wholly nearer on every axis are excluded), down to second_floor of the best.
  const auto near_best = [&](const BnbNode& n) {
    const int size = 1 << n.level;
    return std::abs(n.a - best.a) < 3 && n.ox > best.ox - 3 && n.ox + size - 1 < best.ox + 3 &&
           n.oy > best.oy - 3 && n.oy + size - 1 < best.oy + 3;
  };
  BnbNode second;
  if (bnb.Run(options.second_floor * best.bound, near_best, true, options.batch, &second)) {
    r.second_peak = second.bound;
    const int ks[3] = {second.ox + wc, second.oy + wc, second.a};
    r.second_index = w.Index(ks);
  }
  if (bnb.exceeded()) {
    r.best_index = -1;
    return done();
  }
  r.peak_ratio = r.max_score > 0.0 ? r.second_peak / r.max_score : 0.0;

  // The stencil of the refinement and the covariance, scored exactly.
  int kc[3];
  w.StencilCentre(kb, kc);
  std::vector<int> list, slot(27, -1);
  for (int d2 = -1; d2 <= 1; ++d2)
    for (int d1 = -1; d1 <= 1; ++d1)
      for (int d0 = -1; d0 <= 1; ++d0) {
        const int q[3] = {kc[0] + d0, kc[1] + d1, kc[2] + d2};
        if (q[0] < 0 || q[1] < 0 || q[2] < 0 || q[0] >= w.n[0] || q[1] >= w.n[1] || q[2] >= w.n[2])
          continue;
        slot[(d2 + 1) * 9 + (d1 + 1) * 3 + d0 + 1] = static_cast<int>(list.size() / 3);
        list.insert(list.end(), {q[2], q[0] - wc, q[1] - wc});
      }
  const std::vector<int64_t> stencil = bnb.ScoreLeaves(list);
  const auto raw = [&](const int* k) {
    return stencil[slot[(k[2] - kc[2] + 1) * 9 + (k[1] - kc[1] + 1) * 3 + k[0] - kc[0] + 1]];
  };
  FinishAtBest(w, in, prediction, kb, raw, &r);
  return done();
}

}  // namespace gridloc::internal
