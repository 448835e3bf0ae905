// Branch-and-bound pose initialization (include/gridloc/pose_init.hpp): point merging, the
// heading table, best-first expansion in batches over the likelihood pyramid, and the search for
// the best distinct second mode.
#include "gridloc/pose_init.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <queue>
#include <sstream>
#include <tuple>
#include <vector>

#include "gridloc/error.hpp"
#include "host/backend.hpp"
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

// A search node: the block [ox, ox + 2^level) x [oy, oy + 2^level) of cell offsets (clipped to
// the window) at heading a, and the bound of its score (exact at level 0).
struct Node {
  int64_t bound;
  int level, a, ox, oy;
};

class Search {
 public:
  Search(internal::Backend& backend, const LikelihoodPyramid& pyramid, int window_cells,
         const std::vector<double>& headings, bool full_circle, int top, int64_t max_nodes)
      : max_nodes_(max_nodes),
        backend_(backend),
        pyramid_(pyramid),
        wc_(window_cells),
        headings_(headings),
        full_circle_(full_circle),
        top_(top) {}

  // Scores the whole top level once (kept for the second search).
  void ScoreTop() {
    const int step = 1 << top_;
    top_nodes_.clear();
    list_.clear();
    const int pad = pyramid_.levels[top_].pad;
    for (int a = 0; a < static_cast<int>(headings_.size()); ++a)
      for (int oy = -wc_; oy <= wc_; oy += step)
        for (int ox = -wc_; ox <= wc_; ox += step) {
          top_nodes_.push_back({0, top_, a, ox, oy});
          list_.insert(list_.end(), {a, ox + pad, oy + pad, 0});
        }
    backend_.ScoreCandidateList(top_, list_, &scores_);
    for (size_t i = 0; i < top_nodes_.size(); ++i) top_nodes_[i].bound = scores_[i];
    nodes_scored_ += static_cast<int64_t>(top_nodes_.size());
    if (top_ == 0) leaves_scored_ += static_cast<int64_t>(top_nodes_.size());
  }

  // Whether no neighbour of leaf n (one step in heading and offsets, headings wrapping on a full
  // circle, offsets within the window) scores higher.
  bool LocalMax(const Node& n) {
    const int na = static_cast<int>(headings_.size());
    std::vector<int32_t> list;
    for (int da = -1; da <= 1; ++da) {
      int a = n.a + da;
      if (full_circle_) a = (a + na) % na;
      if (a < 0 || a >= na) continue;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int x = n.ox + dx, y = n.oy + dy;
          if ((da == 0 && dx == 0 && dy == 0) || std::abs(x) > wc_ || std::abs(y) > wc_) continue;
          list.insert(list.end(), {a, x, y, 0});
        }
    }
    std::vector<int64_t> scores;
    backend_.ScoreCandidateList(0, list, &scores);
    nodes_scored_ += static_cast<int64_t>(scores.size());
    leaves_scored_ += static_cast<int64_t>(scores.size());
    return std::all_of(scores.begin(), scores.end(), [&](int64_t v) { return v <= n.bound; });
  }

  // The best leaf with score >= floor outside the excluded neighbourhood of `excl` (none when
  // excl.level < 0), and with local_max only leaves that are local maxima (a distinct mode, not
  // the slope of the excluded one); false when there is none. Ties: lowest (a, oy, ox).
  bool Run(int64_t floor, const Node& excl, double distinct_cells, double distinct_rad,
           bool local_max, int batch, Node* best) {
    const auto excluded = [&](const Node& n) {
      if (excl.level < 0) return false;
      if (std::fabs(WrapAngle(headings_[n.a] - headings_[excl.a])) > distinct_rad) return false;
      const int size = 1 << n.level;
      const int x1 = std::min(n.ox + size - 1, wc_), y1 = std::min(n.oy + size - 1, wc_);
      for (int cx : {n.ox, x1})
        for (int cy : {n.oy, y1})
          if (std::hypot(cx - excl.ox, cy - excl.oy) > distinct_cells) return false;
      return true;
    };
    const auto key_less = [](const Node& x, const Node& y) {
      return std::make_tuple(x.a, x.oy, x.ox) < std::make_tuple(y.a, y.oy, y.ox);
    };
    // Best bound first; deeper nodes first among equal bounds (they reach leaves sooner).
    const auto worse = [&](const Node& x, const Node& y) {
      if (x.bound != y.bound) return x.bound < y.bound;
      if (x.level != y.level) return x.level > y.level;
      return key_less(y, x);
    };
    std::priority_queue<Node, std::vector<Node>, decltype(worse)> heap(worse);
    bool found = false;
    int64_t best_score = floor;
    const auto offer_leaf = [&](const Node& n) {
      if (n.bound < floor || excluded(n)) return;
      if ((!found || n.bound > best_score || (n.bound == best_score && key_less(n, *best))) &&
          (!local_max || LocalMax(n))) {
        *best = n;
        best_score = n.bound;
        found = true;
      }
    };
    for (const Node& n : top_nodes_) {
      if (n.bound < floor || excluded(n)) continue;
      if (n.level == 0)
        offer_leaf(n);
      else
        heap.push(n);
    }
    std::vector<Node> children[13];
    std::vector<Node> expand;
    while (!heap.empty() && heap.top().bound >= best_score) {
      if (nodes_scored_ >= max_nodes_) {
        exceeded_ = true;
        return false;
      }
      expand.clear();
      while (!heap.empty() && heap.top().bound >= best_score &&
             static_cast<int>(expand.size()) < batch) {
        expand.push_back(heap.top());
        heap.pop();
      }
      for (auto& c : children) c.clear();
      for (const Node& n : expand) {
        const int h = n.level - 1, half = 1 << h;
        for (int dy = 0; dy <= half; dy += half)
          for (int dx = 0; dx <= half; dx += half) {
            const Node c{0, h, n.a, n.ox + dx, n.oy + dy};
            if (c.ox > wc_ || c.oy > wc_ || excluded(c)) continue;
            children[h].push_back(c);
          }
      }
      for (int h = 0; h < top_; ++h) {
        std::vector<Node>& level = children[h];
        if (level.empty()) continue;
        const int pad = pyramid_.levels[h].pad;
        list_.clear();
        for (const Node& c : level) list_.insert(list_.end(), {c.a, c.ox + pad, c.oy + pad, 0});
        backend_.ScoreCandidateList(h, list_, &scores_);
        nodes_scored_ += static_cast<int64_t>(level.size());
        if (h == 0) leaves_scored_ += static_cast<int64_t>(level.size());
        for (size_t i = 0; i < level.size(); ++i) {
          Node c = level[i];
          c.bound = scores_[i];
          if (h == 0)
            offer_leaf(c);
          else if (c.bound >= best_score)
            heap.push(c);
        }
      }
    }
    return found;
  }

  int64_t nodes_scored() const { return nodes_scored_; }
  bool exceeded() const { return exceeded_; }
  int64_t leaves_scored() const { return leaves_scored_; }

 private:
  const int64_t max_nodes_;
  bool exceeded_ = false;
  internal::Backend& backend_;
  const LikelihoodPyramid& pyramid_;
  const int wc_;
  const std::vector<double>& headings_;
  const bool full_circle_;
  const int top_;
  std::vector<Node> top_nodes_;
  std::vector<int32_t> list_;
  std::vector<int64_t> scores_;
  int64_t nodes_scored_ = 0, leaves_scored_ = 0;
};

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
  Search search(backend, pyramid, wc, headings, options.angular_window_rad >= M_PI, options.depth,
                options.max_nodes);
  search.ScoreTop();

  r.num_angles = static_cast<int>(headings.size());
  r.points = in.params.num_points;
  r.exhaustive = static_cast<int64_t>(headings.size()) * (2 * wc + 1) * (2 * wc + 1);
  const auto pose_of = [&](const Node& n) {
    return Pose2{center.x + n.ox * g.resolution, center.y + n.oy * g.resolution,
                 WrapAngle(headings[n.a])};
  };
  const int64_t floor = static_cast<int64_t>(std::ceil(options.min_score * norm));
  const Node none{0, -1, 0, 0, 0};
  const double distinct_cells = options.distinct_m / g.resolution;
  Node best = none;
  r.found =
      search.Run(floor, none, distinct_cells, options.distinct_rad, false, options.batch, &best);
  std::ostringstream why;
  why.precision(3);
  if (search.exceeded()) {
    r.found = false;
    why << "search budget of " << options.max_nodes << " nodes exceeded";
  } else if (!r.found) {
    why << "no pose scores " << options.min_score << " or more";
  } else {
    r.pose = pose_of(best);
    r.score = static_cast<double>(best.bound) / norm;
    // The best distinct mode (a local maximum outside the best's neighbourhood) that scores at
    // least max_peak_ratio of the best; below that the ratio reads 0.
    const int64_t floor2 =
        std::max(floor, static_cast<int64_t>(std::ceil(options.max_peak_ratio * best.bound)));
    Node second = none;
    r.second_found = search.Run(floor2, best, distinct_cells, options.distinct_rad, true,
                                options.batch, &second);
    if (r.second_found) {
      r.second_pose = pose_of(second);
      r.second_score = static_cast<double>(second.bound) / norm;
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
