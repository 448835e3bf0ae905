// Best-first branch and bound over the likelihood pyramid (host/branch_bound.hpp).
#include "host/branch_bound.hpp"

#include <algorithm>
#include <queue>
#include <tuple>

namespace gridloc::internal {

BranchAndBound::BranchAndBound(Backend& backend, const LikelihoodPyramid& pyramid, int window_cells,
                               int num_angles, bool full_circle, int top, int64_t max_nodes,
                               Value value)
    : backend_(backend),
      pyramid_(pyramid),
      wc_(window_cells),
      num_angles_(num_angles),
      full_circle_(full_circle),
      top_(top),
      max_nodes_(max_nodes),
      value_(std::move(value)) {}

double BranchAndBound::Bound(const BnbNode& n) const {
  if (!value_) return static_cast<double>(n.raw);
  const int size = 1 << n.level;
  return value_(n.raw, n.a, n.ox, n.oy, std::min(n.ox + size - 1, wc_),
                std::min(n.oy + size - 1, wc_));
}

double BranchAndBound::LeafValue(int64_t raw, int a, int ox, int oy) const {
  return value_ ? value_(raw, a, ox, oy, ox, oy) : static_cast<double>(raw);
}

void BranchAndBound::ScoreTop() {
  const int step = 1 << top_;
  top_nodes_.clear();
  list_.clear();
  const int pad = pyramid_.levels[top_].pad;
  for (int a = 0; a < num_angles_; ++a)
    for (int oy = -wc_; oy <= wc_; oy += step)
      for (int ox = -wc_; ox <= wc_; ox += step) {
        BnbNode n;
        n.level = top_;
        n.a = a;
        n.ox = ox;
        n.oy = oy;
        top_nodes_.push_back(n);
        list_.insert(list_.end(), {a, ox + pad, oy + pad, 0});
      }
  backend_.ScoreCandidateList(top_, list_, &scores_);
  for (size_t i = 0; i < top_nodes_.size(); ++i) {
    top_nodes_[i].raw = scores_[i];
    top_nodes_[i].bound = Bound(top_nodes_[i]);
  }
  nodes_scored_ += static_cast<int64_t>(top_nodes_.size());
  if (top_ == 0) {
    leaves_scored_ += static_cast<int64_t>(top_nodes_.size());
    for (const BnbNode& n : top_nodes_) Remember(n);
  }
}

std::vector<int64_t> BranchAndBound::ScoreLeaves(const std::vector<int>& candidates) {
  // Leaves scored before are looked up; the others are scored in one list and remembered.
  std::vector<int64_t> scores(candidates.size() / 3, -1);
  std::vector<size_t> unknown;
  list_.clear();
  for (size_t i = 0; i < scores.size(); ++i) {
    const int a = candidates[3 * i], x = candidates[3 * i + 1], y = candidates[3 * i + 2];
    const auto known = leaf_raw_.find(LeafKey(a, x, y));
    if (known != leaf_raw_.end()) {
      scores[i] = known->second;
    } else {
      unknown.push_back(i);
      list_.insert(list_.end(), {a, x, y, 0});
    }
  }
  if (unknown.empty()) return scores;
  std::vector<int64_t> scored;  // not scores_: Run may be walking it (LocalMax from offer_leaf)
  backend_.ScoreCandidateList(0, list_, &scored);
  for (size_t j = 0; j < unknown.size(); ++j) {
    const size_t i = unknown[j];
    scores[i] = scored[j];
    leaf_raw_.emplace(LeafKey(candidates[3 * i], candidates[3 * i + 1], candidates[3 * i + 2]),
                      scored[j]);
  }
  nodes_scored_ += static_cast<int64_t>(unknown.size());
  leaves_scored_ += static_cast<int64_t>(unknown.size());
  return scores;
}

int64_t BranchAndBound::LeafKey(int a, int ox, int oy) const {
  const int64_t side = 2 * static_cast<int64_t>(wc_) + 1;
  return (a * side + oy + wc_) * side + ox + wc_;
}

void BranchAndBound::Remember(const BnbNode& leaf) {
  leaf_raw_.emplace(LeafKey(leaf.a, leaf.ox, leaf.oy), leaf.raw);
}

bool BranchAndBound::LocalMax(const BnbNode& n) {
  // Neighbours already scored decide first; the others are scored in one list.
  std::vector<int> list;
  for (int da = -1; da <= 1; ++da) {
    int a = n.a + da;
    if (full_circle_) a = (a + num_angles_) % num_angles_;
    if (a < 0 || a >= num_angles_) continue;
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const int x = n.ox + dx, y = n.oy + dy;
        if ((da == 0 && dx == 0 && dy == 0) || std::abs(x) > wc_ || std::abs(y) > wc_) continue;
        const auto known = leaf_raw_.find(LeafKey(a, x, y));
        if (known == leaf_raw_.end())
          list.insert(list.end(), {a, x, y});
        else if (LeafValue(known->second, a, x, y) > n.bound)
          return false;
      }
  }
  const std::vector<int64_t> scores = ScoreLeaves(list);
  for (size_t i = 0; i < scores.size(); ++i)
    if (LeafValue(scores[i], list[3 * i], list[3 * i + 1], list[3 * i + 2]) > n.bound) return false;
  return true;
}

bool BranchAndBound::Run(double floor, const Excluded& excluded, bool local_max, int batch,
                         BnbNode* best) {
  const auto is_excluded = [&](const BnbNode& n) { return excluded && excluded(n); };
  const auto key_less = [](const BnbNode& x, const BnbNode& y) {
    return std::make_tuple(x.a, x.oy, x.ox) < std::make_tuple(y.a, y.oy, y.ox);
  };
  // Best bound first; deeper nodes first among equal bounds (they reach leaves sooner).
  const auto worse = [&](const BnbNode& x, const BnbNode& y) {
    if (x.bound != y.bound) return x.bound < y.bound;
    if (x.level != y.level) return x.level > y.level;
    return key_less(y, x);
  };
  std::priority_queue<BnbNode, std::vector<BnbNode>, decltype(worse)> heap(worse);
  bool found = false;
  double best_value = floor;
  const auto offer_leaf = [&](const BnbNode& n) {
    if (n.bound < floor || is_excluded(n)) return;
    if ((!found || n.bound > best_value || (n.bound == best_value && key_less(n, *best))) &&
        (!local_max || LocalMax(n))) {
      *best = n;
      best_value = n.bound;
      found = true;
    }
  };
  for (const BnbNode& n : top_nodes_) {
    if (n.bound < floor || is_excluded(n)) continue;
    if (n.level == 0)
      offer_leaf(n);
    else
      heap.push(n);
  }
  std::vector<BnbNode> children[13];
  std::vector<BnbNode> expand;
  while (!heap.empty() && heap.top().bound >= best_value) {
    if (nodes_scored_ >= max_nodes_) {
      exceeded_ = true;
      return false;
    }
    expand.clear();
    while (!heap.empty() && heap.top().bound >= best_value &&
           static_cast<int>(expand.size()) < batch) {
      expand.push_back(heap.top());
      heap.pop();
    }
    for (auto& c : children) c.clear();
    for (const BnbNode& n : expand) {
      const int h = n.level - 1, half = 1 << h;
      for (int dy = 0; dy <= half; dy += half)
        for (int dx = 0; dx <= half; dx += half) {
          BnbNode c;
          c.level = h;
          c.a = n.a;
          c.ox = n.ox + dx;
          c.oy = n.oy + dy;
          if (c.ox > wc_ || c.oy > wc_ || is_excluded(c)) continue;
          children[h].push_back(c);
        }
    }
    for (int h = 0; h < top_; ++h) {
      std::vector<BnbNode>& level = children[h];
      if (level.empty()) continue;
      const int pad = pyramid_.levels[h].pad;
      list_.clear();
      for (const BnbNode& c : level) list_.insert(list_.end(), {c.a, c.ox + pad, c.oy + pad, 0});
      backend_.ScoreCandidateList(h, list_, &scores_);
      nodes_scored_ += static_cast<int64_t>(level.size());
      if (h == 0) leaves_scored_ += static_cast<int64_t>(level.size());
      for (size_t i = 0; i < level.size(); ++i) {
        BnbNode c = level[i];
        c.raw = scores_[i];
        c.bound = Bound(c);
        if (h == 0) {
          Remember(c);
          offer_leaf(c);
        } else if (c.bound >= best_value)
          heap.push(c);
      }
    }
  }
  return found;
}

}  // namespace gridloc::internal
