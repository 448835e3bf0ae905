// Branch-and-bound pose initialization (include/gridloc/pose_init.hpp): point merging, the
// heading table, best-first expansion in batches over the likelihood pyramid, and the search for
// the best distinct second mode.
#include "gridloc/pose_init.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>
#include <vector>

#include "gridloc/error.hpp"
#include "host/backend.hpp"
#include "host/branch_bound.hpp"
#include "host/scan_match.hpp"
#include "host/stopwatch.hpp"

namespace gridloc {
namespace {

using internal::Clock;
using internal::MsSince;

void Require(bool ok, const std::string& message) {
  if (!ok) throw Error(ErrorCode::kInvalidArgument, "pose initialization: " + message);
}

void CheckOptions(const PoseInitOptions& o) {
  Require(o.linear_window_m >= 0.0 && o.linear_window_m <= 1000.0,
          "linear_window_m must be in [0, 1000]");
  Require(o.angular_window_rad >= 0.0 && std::isfinite(o.angular_window_rad),
          "angular_window_rad must be >= 0");
  Require(o.angular_step_rad >= 0.0 && std::isfinite(o.angular_step_rad),
          "angular_step_rad must be >= 0 (0: from the range)");
  Require(o.depth >= 0 && o.depth <= 12, "depth must be in [0, 12]");
  Require(o.coarsen >= 1 && o.coarsen <= 64, "coarsen must be in [1, 64]");
  Require(o.max_range_m > 0.0 && std::isfinite(o.max_range_m), "max_range_m must be > 0");
  Require(o.point_cell_m >= 0.0 && std::isfinite(o.point_cell_m), "point_cell_m must be >= 0");
  Require(o.min_score > 0.0 && o.min_score <= 1.0, "min_score must be in (0, 1]");
  Require(o.max_peak_ratio > 0.0 && o.max_peak_ratio <= 1.0, "max_peak_ratio must be in (0, 1]");
  Require(o.distinct_m >= 0.0 && o.distinct_rad >= 0.0, "distinct_m and distinct_rad must be >= 0");
  Require(o.batch >= 1, "batch must be >= 1");
  Require(o.min_points >= 1, "min_points must be >= 1");
  Require(o.max_nodes >= 1, "max_nodes must be >= 1");
}

}  // namespace

PoseInitResult InitializePose(const Engine& engine, const WeightedCloud& cloud,
                              const LikelihoodField& field, const Pose2& center,
                              const PoseInitOptions& options) {
  CheckOptions(options);
  Require(std::isfinite(center.x) && std::isfinite(center.y) && std::isfinite(center.yaw),
          "non-finite centre");
  Require(field.geometry.cells() > 0 &&
              static_cast<int64_t>(field.value.size()) == field.geometry.cells(),
          "empty likelihood field");
  const WeightedCloud merged = internal::MergePoints(cloud, options.point_cell_m,
                                                     options.max_range_m, "pose initialization");
  if (merged.points.empty())
    throw Error(ErrorCode::kInvalidInput,
                "pose initialization: no weighted point within max_range_m of the sensor");
  PoseInitResult r;
  r.points = static_cast<int64_t>(merged.points.size());
  if (r.points < options.min_points) {
    r.reason = "too little structure: " + std::to_string(r.points) + " merged points < " +
               std::to_string(options.min_points);
    return r;
  }
  Clock::time_point t0 = Clock::now();
  const LikelihoodPyramid pyramid = MakeLikelihoodPyramid(
      options.coarsen > 1 ? CoarsenField(field, options.coarsen) : field, options.depth);
  r.pyramid_ms = MsSince(t0);
  t0 = Clock::now();
  const GridGeometry& g = pyramid.geometry;

  // Heading table.
  double range = g.resolution;
  for (const WeightedPoint& p : merged.points)
    range = std::max(range, std::hypot(double{p.x}, double{p.y}));
  const double step = options.angular_step_rad > 0.0
                          ? options.angular_step_rad
                          : std::acos(1.0 - g.resolution * g.resolution / (2.0 * range * range));
  std::vector<double> headings;
  if (options.angular_window_rad >= M_PI) {
    const int n = static_cast<int>(std::ceil(2.0 * M_PI / step - 1e-9));
    for (int a = 0; a < n; ++a) headings.push_back(center.yaw - M_PI + a * (2.0 * M_PI / n));
  } else {
    const int half = static_cast<int>(std::ceil(options.angular_window_rad / step - 1e-9));
    for (int a = -half; a <= half; ++a) headings.push_back(center.yaw + a * step);
  }
  const internal::PreparedMatch in =
      internal::PrepareHeadings(merged, g, center.x, center.y, headings);
  const double norm =
      static_cast<double>(in.weight_sum_q) * static_cast<double>(LikelihoodField::kLikelihoodMax);
  const int wc = static_cast<int>(std::ceil(options.linear_window_m / g.resolution - 1e-9));

  internal::Backend& backend = engine.backend(Stage::kCandidateSearch);
  backend.BeginCandidateSearch(in, pyramid);
  internal::BranchAndBound search(backend, pyramid, wc, static_cast<int>(headings.size()),
                                  options.angular_window_rad >= M_PI, options.depth,
                                  options.max_nodes, nullptr);
  search.ScoreTop();

  r.num_angles = static_cast<int>(headings.size());
  r.points = in.params.num_points;
  r.exhaustive = static_cast<int64_t>(headings.size()) * (2 * wc + 1) * (2 * wc + 1);
  using internal::BnbNode;
  const auto pose_of = [&](const BnbNode& n) {
    return Pose2{center.x + n.ox * g.resolution, center.y + n.oy * g.resolution,
                 WrapAngle(headings[n.a])};
  };
  const double floor = std::ceil(options.min_score * norm);
  const double distinct_cells = options.distinct_m / g.resolution;
  BnbNode best;
  r.found = search.Run(floor, nullptr, false, options.batch, &best);
  std::ostringstream why;
  why.precision(3);
  if (search.exceeded()) {
    r.found = false;
    why << "search budget of " << options.max_nodes << " nodes exceeded";
  } else if (!r.found) {
    why << "no pose scores " << options.min_score << " or more";
  } else {
    r.pose = pose_of(best);
    r.score = static_cast<double>(best.raw) / norm;
    // The best distinct mode (a local maximum outside the best's neighbourhood: within
    // distinct_m at every corner of a node and distinct_rad in heading) that scores at least
    // max_peak_ratio of the best; below that the ratio reads 0.
    const auto excluded = [&](const BnbNode& n) {
      if (std::fabs(WrapAngle(headings[n.a] - headings[best.a])) > options.distinct_rad)
        return false;
      const int size = 1 << n.level;
      const int x1 = std::min(n.ox + size - 1, wc), y1 = std::min(n.oy + size - 1, wc);
      for (int cx : {n.ox, x1})
        for (int cy : {n.oy, y1})
          if (std::hypot(cx - best.ox, cy - best.oy) > distinct_cells) return false;
      return true;
    };
    const double floor2 = std::max(floor, std::ceil(options.max_peak_ratio * best.raw));
    BnbNode second;
    r.second_found = search.Run(floor2, excluded, true, options.batch, &second);
    if (r.second_found) {
      r.second_pose = pose_of(second);
      r.second_score = static_cast<double>(second.raw) / norm;
      r.peak_ratio = r.second_score / r.score;
    }
    if (search.exceeded())
      why << "search budget of " << options.max_nodes << " nodes exceeded (second mode)";
    else if (r.peak_ratio > options.max_peak_ratio)
      why << "ambiguous: a distinct mode "
          << std::hypot(r.second_pose.x - r.pose.x, r.second_pose.y - r.pose.y) << " m away scores "
          << r.peak_ratio << " of the best (> " << options.max_peak_ratio << ")";
  }
  r.reason = why.str();
  r.budget_exceeded = search.exceeded();
  r.accepted = r.found && r.reason.empty();
  r.nodes_scored = search.nodes_scored();
  r.leaves_scored = search.leaves_scored();
  r.search_ms = MsSince(t0);
  return r;
}

}  // namespace gridloc
