// Best-first branch and bound over a window of candidate poses (Hess et al. 2016, §V; Guo §IV-A),
// shared by the pose initializer (host/pose_init.cpp) and the tracker's full-window search
// (Engine::SearchCandidates, host/scan_match.cpp).
//
// The window is every heading a of a table times every cell offset (ox, oy) in [-wc, wc]^2. A
// node at level h covers the 2^h x 2^h block of offsets starting at (ox, oy) at one heading; its
// integer score against level h of the likelihood pyramid (the max of L over the block) bounds
// the score of every candidate in it. A node's bound is the value of that score over its block,
// by default the score itself; with a motion prior, the score times the prior's largest value
// over the block, so it bounds the posterior of every candidate in it. The whole top level is
// scored in one list; then nodes are expanded best bound first, a batch at a time (one list per
// level and batch), and a node whose bound is below the best leaf found so far is pruned. The
// result is the exhaustive argmax of the (weighted) score over the window, ties to the lowest
// (heading, y, x).
#pragma once

#include <cstdint>
#include <functional>
#include <unordered_map>
#include <vector>

#include "gridloc/likelihood.hpp"
#include "host/backend.hpp"

namespace gridloc::internal {

// A search node; at level 0 a candidate, `raw` its exact integer score and `bound` its value.
struct BnbNode {
  double bound = 0.0;  // the value of raw over the node's block
  int64_t raw = 0;     // integer score against the node's level
  int level = -1, a = 0, ox = 0, oy = 0;
};

class BranchAndBound {
 public:
  // The value of a raw score over the block [ox, x1] x [oy, y1] of offsets (clipped to the
  // window) at heading a: non-decreasing in raw, and for one raw never below the value over a
  // block inside it (a leaf: x1 = ox, y1 = oy). Null: the raw score itself.
  using Value = std::function<double(int64_t raw, int a, int ox, int oy, int x1, int y1)>;
  // Whether every candidate of the node lies in an excluded neighbourhood.
  using Excluded = std::function<bool(const BnbNode&)>;

  // The backend holds the prepared points (BeginCandidateSearch with `pyramid`); the search
  // runs from level `top` of the pyramid. `num_angles` headings, wrapping when full_circle.
  BranchAndBound(Backend& backend, const LikelihoodPyramid& pyramid, int window_cells,
                 int num_angles, bool full_circle, int top, int64_t max_nodes, Value value);

  // Scores the whole top level once (kept for later searches).
  void ScoreTop();

  // The best leaf whose value is >= floor and that `excluded` (when set) does not exclude; with
  // local_max only leaves that no neighbour one step away in heading or offset (within the
  // window) exceeds. False when there is none or the node budget ran out (exceeded()).
  bool Run(double floor, const Excluded& excluded, bool local_max, int batch, BnbNode* best);

  // Exact scores of the level-0 candidates (a, ox, oy) listed (3 ints each, inside the window);
  // only those not scored before are scored (and count as nodes).
  std::vector<int64_t> ScoreLeaves(const std::vector<int>& candidates);

  // A leaf's value from its raw score.
  double LeafValue(int64_t raw, int a, int ox, int oy) const;

  int64_t nodes_scored() const { return nodes_scored_; }
  int64_t leaves_scored() const { return leaves_scored_; }
  bool exceeded() const { return exceeded_; }

 private:
  bool LocalMax(const BnbNode& n);
  int64_t LeafKey(int a, int ox, int oy) const;
  void Remember(const BnbNode& leaf);
  double Bound(const BnbNode& n) const;  // the value of n.raw over n's block

  Backend& backend_;
  const LikelihoodPyramid& pyramid_;
  const int wc_, num_angles_;
  const bool full_circle_;
  const int top_;
  const int64_t max_nodes_;
  const Value value_;
  bool exceeded_ = false;
  std::vector<BnbNode> top_nodes_;
  std::vector<int32_t> list_;
  std::vector<int64_t> scores_;
  std::unordered_map<int64_t, int64_t> leaf_raw_;  // raw scores of the leaves scored so far
  int64_t nodes_scored_ = 0, leaves_scored_ = 0;
};

}  // namespace gridloc::internal
