// Maximum-likelihood matching of a weighted point cloud against a likelihood field over a window
// of candidate poses (Guo §IV-B eqs. 9-10): search window, motion prior and the result.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <limits>

#include "gridloc/dataset.hpp"

namespace gridloc {

// The candidate window around the prediction (like Cartographer's real-time matcher):
// offsets k * linear_step_cells cells in x and y for |k * step| <= linear_window_cells, and
// headings j * angular_step_rad for |j * step| <= angular_window_rad (+ a 1e-9 margin).
struct SearchParameters {
  int linear_window_cells = 15;        // half-extent, in field cells
  int linear_step_cells = 1;           // > 0
  double angular_window_rad = 0.0524;  // half-extent (3 degrees)
  double angular_step_rad = 0.00436;   // > 0 (0.25 degrees)
};

// Guo eq. (9): the motion model P(x_t | x_t-1, u_t) as a Gaussian of the candidate's offset from
// the prediction, multiplied into the measurement score on the host (both backends return the
// same integer scores, so the product and its argmax are the same too). A sigma of +inf (the
// default) disables that axis; sigmas must be > 0.
struct MotionPrior {
  double sigma_xy = std::numeric_limits<double>::infinity();   // metres
  double sigma_yaw = std::numeric_limits<double>::infinity();  // radians
};

// Engine::SearchCandidates: the window searched exactly by branch and bound over the field's
// max pyramid (Hess et al. 2016) instead of scoring every candidate.
struct WindowSearchOptions {
  // Nodes expanded per launch. Small: each batch past the best leaf is wasted work (on the
  // large simulated run's frames, +-1.5 m x +-3 deg at depth 3: 483 nodes at a batch of 4, 627 at
  // 16, 1 203 at 64, 3 514 at 256).
  int batch = 8;
  // A bounded worst case: a search that has scored this many nodes (all levels) stops without
  // a match (ScanMatchResult::budget_exceeded).
  int64_t max_nodes = 60000;
  // The second distinct peak is sought down to this fraction of the best's posterior; a lower
  // one reads as none (second_peak 0, peak_ratio 0).
  double second_floor = 0.5;
};

struct ScanMatchResult {
  int64_t candidates = 0;        // num_angles * ny * nx, candidate c = (a * ny + jy) * nx + jx
  int64_t nodes_scored = 0;      // scored: every candidate, or the search's nodes at all levels
  bool budget_exceeded = false;  // the search stopped at max_nodes (best_index -1)
  int num_angles = 0, nx = 0, ny = 0;
  int64_t best_index = -1;  // argmax of score (ties: lowest index)
  Pose2 best_pose;          // map frame, metres and radians (T_map_sensor in the plane)
  double best_score = 0.0;  // posterior = measurement score in [0, 1] times the prior in (0, 1]
  double best_measurement = 0.0;  // Guo eq. (10): sum w L / (sum w * L_max), in [0, 1]
  int64_t best_raw = 0;           // the exact integer sum of w_q * L of the best candidate
  // Score surface (posterior) statistics.
  double mean_score = 0.0;    // over every candidate (0 from SearchCandidates: not computed)
  double max_score = 0.0;     // == best_score
  double second_peak = 0.0;   // highest local maximum at least 3 steps (any axis) from the best
  int64_t second_index = -1;  // -1 when the surface has no other peak
  double peak_ratio = 0.0;    // second_peak / max_score (0: unique peak, 1: ambiguous)
  // Sub-cell refinement: a parabola through the best and its two neighbours on each axis
  // (offset clamped to half a step; none on an axis where the best is on the window border).
  Pose2 refined_pose;
  // Laplace approximation: the inverse of the negative Hessian at the peak of
  // effective_points * log(measurement) + log(prior), in (x [m], y [m], yaw [rad]); curvatures
  // are floored so no variance exceeds the window's half-extent squared (a flat direction reads
  // as "anywhere in the window").
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  // Kish's effective number of independent points: the weights summed per 2 x 2 field cells of
  // the sensor frame, (sum w)^2 / sum w^2.
  double effective_points = 0.0;
  int64_t points = 0;  // weighted points scored
};

}  // namespace gridloc
