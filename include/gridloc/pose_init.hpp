// Global pose initialization by branch and bound (Guo §IV-A; Hess et al. 2016, "Real-time loop
// closure in 2D LIDAR SLAM", §V): from a GPS fix with metres of error and an unknown heading,
// find the pose that maximizes the eq. (10) score over a large window exactly.
//
// The search space is every heading of a table (all 360 degrees, or a window around a coarse
// heading) times every cell offset within +-linear_window_m of the fix. A node at level h of the
// likelihood pyramid covers a 2^h x 2^h block of offsets at one heading; its score against the
// level-h precomputation grid (the max of L over the block, at full resolution) bounds the score
// of every candidate in the block exactly. The whole coarsest level is scored in one launch;
// then the nodes are expanded best bound first, a batch at a time (one launch per level and
// batch), and a node whose bound is below the best leaf found so far is pruned. The result is the
// exhaustive search's argmax (ties: lowest heading, then y, then x offset), at a small fraction
// of its cost.
//
// Acceptance (Guo: "a clearly best match"): a second search excludes the neighbourhood of the
// best (within distinct_m and distinct_rad) and finds the best distinct mode, a local maximum
// (no neighbour one step away in heading or offset scores higher: not the slope of the best's
// peak); the pose is
// accepted when its measurement reaches min_score and the second mode's score is at most
// max_peak_ratio of the best. A straight corridor of identical facades, or a scene that is
// symmetric under a half turn, therefore reports ambiguity instead of picking one of its modes.
#pragma once

#include <cmath>
#include <cstdint>
#include <string>

#include "gridloc/dataset.hpp"
#include "gridloc/engine.hpp"
#include "gridloc/likelihood.hpp"
#include "gridloc/motion_model.hpp"

namespace gridloc {

struct PoseInitOptions {
  // The window: offsets up to linear_window_m from the centre in x and y; headings within
  // angular_window_rad of the centre's yaw (>= pi: all headings).
  double linear_window_m = 30.0;
  double angular_window_rad = M_PI;
  // Heading step; 0 picks the step that moves the farthest point used by about one cell,
  // acos(1 - r^2 / (2 R^2)) (Olson 2009; Cartographer).
  double angular_step_rad = 0.0;
  // The search runs on the field coarsened by this factor (max over factor x factor cells, so
  // still an upper bound of the fine score): factor^3 fewer candidates (cells in x, y, and the
  // heading step). The pose is then good to a coarse cell; refine it with ScoreCandidates.
  int coarsen = 2;
  int depth = 5;  // pyramid levels above the coarse field: coarsest node 2^depth cells wide
  // Points used: within max_range_m of the sensor, merged per point_cell_m cell of the sensor
  // frame (weighted centroid, summed weight) so dense walls cost no more than they are worth.
  double max_range_m = 50.0;
  double point_cell_m = 0.2;
  // Acceptance.
  int min_points = 200;         // merged points: fewer is too little evidence (no search)
  double min_score = 0.5;       // measurement (eq. 10, in [0, 1]) of the best
  double max_peak_ratio = 0.8;  // best distinct second mode over the best
  double distinct_m = 1.5;      // modes closer than this in position ...
  double distinct_rad = 10.0 * M_PI / 180.0;  // ... and in heading are one mode
  // Nodes expanded per launch.
  int batch = 512;
  // A bounded worst case: a search that has scored this many nodes stops and refuses (weak
  // bounds everywhere mean a poor, ambiguous scan; a later frame retries).
  int64_t max_nodes = 1500000;
};

struct PoseInitResult {
  bool found = false;            // a candidate reached min_score
  bool budget_exceeded = false;  // max_nodes reached: refused without an answer
  bool accepted = false;         // found, and the second mode is clearly lower
  std::string reason;            // why not accepted; empty when accepted
  Pose2 pose;                    // the best candidate (map frame)
  double score = 0.0;            // its measurement, in [0, 1]
  bool second_found = false;     // a distinct mode reached max(min_score, max_peak_ratio best)
  Pose2 second_pose;
  double second_score = 0.0;
  double peak_ratio = 0.0;  // second_score / score (0 when no second mode reached the floor)
  int num_angles = 0;
  int64_t points = 0;                        // merged points scored
  int64_t nodes_scored = 0;                  // all levels, both searches
  int64_t leaves_scored = 0;                 // level 0
  int64_t exhaustive = 0;                    // candidates an exhaustive search would score
  double pyramid_ms = 0.0, search_ms = 0.0;  // coarse field + pyramid; the searches
};

// Searches around `center` (the GPS fix; its yaw is the heading window's centre) for the pose of
// `cloud` (sensor frame) in `field`, on the engine's backend. The field must cover the window
// plus the points' range. Throws Error(kInvalidArgument) for bad options, an empty field or a
// non-finite centre, Error(kInvalidInput) for a cloud without positive-weight points within
// max_range_m.
PoseInitResult InitializePose(const Engine& engine, const WeightedCloud& cloud,
                              const LikelihoodField& field, const Pose2& center,
                              const PoseInitOptions& options = {});

}  // namespace gridloc
