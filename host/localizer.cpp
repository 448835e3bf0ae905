// The tracking loop: motion-model prediction, cached submap (and likelihood field), the match
// (Guo §IV-B candidate scoring, Rohde §IV FMT matching with integrity checks and Kalman fusion,
// or both), and the tracking / degraded / lost decision.
#include "gridloc/localizer.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <future>
#include <optional>
#include <sstream>
#include <thread>

#include "gridloc/error.hpp"
#include "gridloc/pose_filter.hpp"
#include "host/backend.hpp"
#include "host/scan_match.hpp"
#include "host/stopwatch.hpp"

namespace gridloc {
namespace {

using internal::Clock;
using internal::MsSince;

void Require(bool ok, const std::string& message) {
  if (!ok) throw Error(ErrorCode::kInvalidArgument, "Localizer: " + message);
}

// A match's heading innovation against the gyro's heading beyond 4 sigma starts the heading again.
constexpr double kGyroHeadingGate = 16.0;

// The variance factor of a measurement whose error is a first-order Gauss-Markov process with
// correlation phi to the last one taken: it brings (1 - phi) / (1 + phi) of an independent one's
// information, as N such in a row bring N (1 - phi) / (1 + phi) (an AR(1) sequence's effective
// sample size).
double GaussMarkovInflation(double phi) { return (1.0 + phi) / std::max(1.0 - phi, 1e-12); }

// Square root of the largest eigenvalue of the position block (m).
double PositionSigma(const Eigen::Matrix3d& cov) {
  const double a = cov(0, 0), d = cov(1, 1), b = 0.5 * (cov(0, 1) + cov(1, 0));
  return std::sqrt(std::max(0.5 * (a + d) + std::hypot(0.5 * (a - d), b), 0.0));
}

}  // namespace

const char* LocalizerMethodName(LocalizerMethod method) {
  switch (method) {
    case LocalizerMethod::kMl:
      return "ml";
    case LocalizerMethod::kFmt:
      return "fmt";
    case LocalizerMethod::kFused:
      return "fused";
  }
  return "?";
}

const char* TrackingSearchName(TrackingSearch search) {
  return search == TrackingSearch::kBranchAndBound ? "bnb" : "exhaustive";
}

TrackingSearch ParseTrackingSearch(const std::string& name) {
  for (TrackingSearch t : {TrackingSearch::kExhaustive, TrackingSearch::kBranchAndBound})
    if (name == TrackingSearchName(t)) return t;
  throw Error(ErrorCode::kInvalidArgument,
              "unknown tracking search '" + name + "' (exhaustive | bnb)");
}

const char* BackgroundSubmapsName(BackgroundSubmaps mode) {
  switch (mode) {
    case BackgroundSubmaps::kAuto:
      return "auto";
    case BackgroundSubmaps::kOn:
      return "on";
    case BackgroundSubmaps::kSliced:
      return "sliced";
    case BackgroundSubmaps::kOff:
      return "off";
  }
  return "?";
}

BackgroundSubmaps ParseBackgroundSubmaps(const std::string& name) {
  for (BackgroundSubmaps b : {BackgroundSubmaps::kAuto, BackgroundSubmaps::kOn,
                              BackgroundSubmaps::kSliced, BackgroundSubmaps::kOff})
    if (name == BackgroundSubmapsName(b)) return b;
  throw Error(ErrorCode::kInvalidArgument,
              "unknown submap building '" + name + "' (auto | on | sliced | off)");
}

LocalizerMethod ParseLocalizerMethod(const std::string& name) {
  for (LocalizerMethod m : {LocalizerMethod::kMl, LocalizerMethod::kFmt, LocalizerMethod::kFused})
    if (name == LocalizerMethodName(m)) return m;
  throw Error(ErrorCode::kInvalidArgument,
              "unknown localization method '" + name + "' (ml | fmt | fused)");
}

const char* TrackStatusName(TrackStatus status) {
  switch (status) {
    case TrackStatus::kInitializing:
      return "initializing";
    case TrackStatus::kTracking:
      return "tracking";
    case TrackStatus::kDegraded:
      return "degraded";
    case TrackStatus::kLost:
      return "lost";
  }
  return "?";
}

namespace {

// One submap and what the method matches against.
struct SubmapField {
  double cx = 0.0, cy = 0.0, radius = 0.0;  // the submap's centre and radius (m)
  SubmapValues cells;                       // the submap's values (and weight sums: kFmt, kFused)
  LikelihoodField field;                    // its likelihood field (kMl, kFused)
  LikelihoodPyramid pyramid;                // the field's max pyramid (kMl with kBranchAndBound)
};

// A submap's cells around (cx, cy), gathered into the arrays of `recycled` (a submap no longer in
// use: a rebuild then touches no fresh pages, whose faults were 0.6-1.0 ms of a 1 201^2 field),
// with its field's array sized but not yet built (BuildFieldRows).
SubmapField GatherSubmap(MapManager& maps, LocalizerMethod method, double cx, double cy,
                         double radius, SubmapField recycled) {
  SubmapField f;
  // The field needs the cells' values; FMT their weight sums as well.
  const bool spectral = method != LocalizerMethod::kMl;
  f.cells = maps.SubmapCellValues(cx, cy, radius, spectral, std::move(recycled.cells));
  if (method != LocalizerMethod::kFmt) f.field.value = std::move(recycled.field.value);
  f.cx = cx;
  f.cy = cy;
  f.radius = radius;
  return f;
}

// The rows of a submap's likelihood field (0 for kFmt, which has none).
int FieldRows(LocalizerMethod method, const SubmapField& f) {
  return method == LocalizerMethod::kFmt ? 0 : f.cells.geometry.height;
}

// Rows y0 .. y1 - 1 of the submap's likelihood field, and with the last row its max pyramid
// (pyramid_depth 0: none). No rows: nothing.
void BuildFieldRows(LocalizerMethod method, const LikelihoodOptions& likelihood, int pyramid_depth,
                    int y0, int y1, SubmapField* f) {
  if (method == LocalizerMethod::kFmt || y0 == y1) return;
  MakeLikelihoodFieldRows(f->cells.geometry, f->cells.value, likelihood, y0, y1, &f->field);
  if (y1 == FieldRows(method, *f) && pyramid_depth > 0)
    f->pyramid = MakeLikelihoodPyramid(f->field, pyramid_depth);
}

SubmapField BuildSubmapField(MapManager& maps, LocalizerMethod method,
                             const LikelihoodOptions& likelihood, int pyramid_depth, double cx,
                             double cy, double radius, SubmapField recycled) {
  SubmapField f = GatherSubmap(maps, method, cx, cy, radius, std::move(recycled));
  BuildFieldRows(method, likelihood, pyramid_depth, 0, FieldRows(method, f), &f);
  return f;
}

// kSliced builds the next submap's field in this many slices of rows, one per frame after the
// frame that gathers its cells.
constexpr int kFieldSlices = 4;

}  // namespace

// The submap in use and, with background_submaps, the next one being built ahead of the vehicle
// (the map-prefetch stage of the frame pipeline, DESIGN.md "Scheduler"): on a worker thread
// (kOn), or a slice per frame (kSliced), into the arrays of the one replaced before (`spare`).
struct Localizer::FieldCache {
  bool valid = false;
  SubmapField current;
  SubmapField spare;              // the last one replaced, for the next build ahead
  std::future<SubmapField> next;  // kOn: valid() while a build is pending or unclaimed
  SubmapField sliced;             // kSliced: the next one, its field built up to row sliced_rows
  int sliced_rows = -1;           // (-1: none started)
  ~FieldCache() {
    if (next.valid()) next.wait();  // the worker reads the MapManager: finish before it goes
  }
};

Localizer::Localizer(const Engine& engine, MapManager& maps, const WeightingOptions& weighting,
                     MotionModel motion, const LocalizerOptions& options)
    : engine_(engine),
      maps_(maps),
      weighting_(weighting),
      motion_(std::move(motion)),
      options_(options),
      field_(std::make_unique<FieldCache>()),
      integrity_(options.integrity),
      fault_rng_(options.faults.seed) {
  const LocalizerOptions& o = options_;
  const MotionNoise& noise = motion_.options().noise;
  gyro_cov_ =
      Eigen::Vector2d(0.0, noise.yaw_rate_bias_sigma * noise.yaw_rate_bias_sigma).asDiagonal();
  odometry_scale_var_ = noise.distance_scale_sigma * noise.distance_scale_sigma;
  bnb_tracking_ =
      o.method == LocalizerMethod::kMl && o.tracking_search == TrackingSearch::kBranchAndBound;
  submaps_ = o.background_submaps;
  if (submaps_ == BackgroundSubmaps::kAuto)
    submaps_ = o.method != LocalizerMethod::kMl || std::thread::hardware_concurrency() > 2
                   ? BackgroundSubmaps::kOn
                   : BackgroundSubmaps::kSliced;
  Require(o.sensor_range_m > 0.0 && std::isfinite(o.sensor_range_m), "sensor_range_m must be > 0");
  Require(o.tracking_search == TrackingSearch::kExhaustive ||
              (o.full_window_m > 0.0 && o.full_window_m <= 100.0 && o.full_window_rad > 0.0 &&
               o.full_window_rad < M_PI && o.search_depth >= 1 && o.search_depth <= 12 &&
               o.max_search_nodes >= 1 && o.linear_step_cells == 1),
          "branch-and-bound tracking: need full windows in (0, 100 m] and (0, pi), search_depth "
          "in [1, 12], max_search_nodes >= 1 and a linear step of 1 cell");
  Require(o.match_cell_m >= 0.0 && std::isfinite(o.match_cell_m), "match_cell_m must be >= 0");
  Require(o.recenter_distance_m >= 0.0 && std::isfinite(o.recenter_distance_m),
          "recenter_distance_m must be >= 0");
  Require(o.min_linear_window_m >= 0.0 && o.min_linear_window_m <= o.max_linear_window_m &&
              std::isfinite(o.max_linear_window_m),
          "linear window: need 0 <= min <= max");
  Require(o.min_angular_window_rad >= 0.0 && o.min_angular_window_rad <= o.max_angular_window_rad &&
              o.max_angular_window_rad < M_PI,
          "angular window: need 0 <= min <= max < pi");
  Require(o.linear_step_cells > 0 && o.angular_step_rad > 0.0, "steps must be > 0");
  Require(o.prior_sigma_xy_floor_m > 0.0 && o.prior_sigma_yaw_floor_rad > 0.0,
          "prior sigma floors must be > 0");
  Require(o.lost_after >= 1, "lost_after must be >= 1");
  Require(o.min_position_var >= 0.0 && o.min_yaw_var >= 0.0, "covariance floors must be >= 0");
  Require(o.gps_sigmas > 0.0 && o.init_interval_s >= 0.0 && o.max_gps_age_s >= 0.0 &&
              o.refine_window_m > 0.0 && o.refine_window_rad > 0.0,
          "initialization: gps_sigmas, refine windows must be > 0, intervals >= 0");
  Require(o.min_relocalize_window_m >= 0.0 && o.min_relocalize_window_rad >= 0.0,
          "relocalization windows must be >= 0");
  Require(o.min_fmt_shift_m > 0.0 && o.min_fmt_shift_m <= o.max_fmt_shift_m &&
              std::isfinite(o.max_fmt_shift_m) && o.min_fmt_rotation_rad > 0.0 &&
              o.min_fmt_rotation_rad <= o.max_fmt_rotation_rad && o.max_fmt_rotation_rad < M_PI,
          "FMT windows: need 0 < min <= max");
  Require(o.fmt_rotation_steps >= 1, "fmt_rotation_steps must be >= 1");
  Require(o.fused_window_m > 0.0 && o.fused_window_rad > 0.0, "fused windows must be > 0");
  Require(o.gps_gate > 0.0, "gps_gate must be > 0");
  Require(o.gps_correlation_s > 0.0 && std::isfinite(o.gps_correlation_s),
          "gps_correlation_s must be > 0 and finite");
  Require(o.fmt_match_correlation_m >= 0.0 && std::isfinite(o.fmt_match_correlation_m),
          "fmt_match_correlation_m must be >= 0 and finite");
  Require(o.fmt_match_correlation_s > 0.0 && !std::isnan(o.fmt_match_correlation_s),
          "fmt_match_correlation_s must be > 0 (infinite: correlated along the path only)");
  Require(o.lidar_odometry_sigma_m > 0.0 && o.lidar_odometry_sigma_rad > 0.0,
          "LiDAR odometry sigmas must be > 0");
  Require(o.lidar_odometry_points_sigma_m >= 0.0 &&
              std::isfinite(o.lidar_odometry_points_sigma_m) &&
              o.lidar_odometry_points_sigma_rad >= 0.0 &&
              std::isfinite(o.lidar_odometry_points_sigma_rad),
          "LiDAR odometry points sigmas must be >= 0 and finite");
  Require(o.lidar_odometry_gate > 0.0 && !std::isnan(o.lidar_odometry_gate) &&
              o.lidar_odometry_accel_sigma > 0.0 && std::isfinite(o.lidar_odometry_accel_sigma),
          "lidar_odometry_gate must be > 0 (infinite: no gate) and lidar_odometry_accel_sigma "
          "> 0 and finite");
  Require(o.gyro_bias_walk >= 0.0 && std::isfinite(o.gyro_bias_walk) &&
              o.odometry_scale_walk >= 0.0 && std::isfinite(o.odometry_scale_walk),
          "gyro_bias_walk and odometry_scale_walk must be finite and >= 0");
  Require(o.faults.rate >= 0.0 && o.faults.rate <= 1.0 && o.faults.min_m >= 0.0 &&
              o.faults.min_m <= o.faults.max_m && std::isfinite(o.faults.max_m),
          "faults: need rate in [0, 1] and 0 <= min_m <= max_m");
  Require(
      o.init_confirmations >= 1 && o.confirm_tolerance_m >= 0.0 && o.confirm_tolerance_rad >= 0.0,
      "init_confirmations must be >= 1, confirmation tolerances >= 0");
  // The LiDAR odometry's own options, refused now rather than at its first frame.
  if (o.fuse_lidar_odometry && o.method != LocalizerMethod::kMl)
    LidarOdometry(engine_, weighting_, o.lidar_odometry);
}

Localizer::~Localizer() = default;

void Localizer::Reset(const Pose2& pose, double stamp, double sigma_xy, double sigma_yaw) {
  Require(std::isfinite(pose.x) && std::isfinite(pose.y) && std::isfinite(pose.yaw) &&
              std::isfinite(stamp),
          "non-finite initial pose or stamp");
  Require(sigma_xy > 0.0 && sigma_yaw > 0.0 && std::isfinite(sigma_xy) && std::isfinite(sigma_yaw),
          "initial sigmas must be finite and > 0");
  pose_ = Pose2{pose.x, pose.y, WrapAngle(pose.yaw)};
  covariance_ =
      Eigen::Vector3d(sigma_xy * sigma_xy, sigma_xy * sigma_xy, sigma_yaw * sigma_yaw).asDiagonal();
  stamp_ = stamp;
  SetAnchor();
  frame_ = 0;
  consecutive_degraded_ = 0;
  candidate_count_ = 0;
  status_ = TrackStatus::kTracking;
  initialized_ = true;
  ResetIntegrity();
  field_->valid = false;
  last_gps_update_ = -INFINITY;
  gyro_heading_valid_ = false;
  lidar_speed_stamp_ = -INFINITY;
}

void Localizer::UseGps(std::vector<GpsFix> gps) {
  for (size_t i = 0; i < gps.size(); ++i) {
    const GpsFix& f = gps[i];
    Require(std::isfinite(f.stamp) && std::isfinite(f.x) && std::isfinite(f.y) && f.sigma_m > 0.0 &&
                std::isfinite(f.sigma_m),
            "GPS fix " + std::to_string(i) + " is not finite or has sigma <= 0");
    Require(i == 0 || f.stamp >= gps[i - 1].stamp,
            "GPS stamps go backwards at fix " + std::to_string(i));
  }
  gps_ = std::move(gps);
}

void Localizer::StartFromGps(std::vector<GpsFix> gps) {
  UseGps(std::move(gps));
  stamp_ = -INFINITY;
  frame_ = 0;
  consecutive_degraded_ = 0;
  status_ = TrackStatus::kInitializing;
  last_attempt_ = -INFINITY;
  candidate_count_ = 0;
  initialized_ = true;
  field_->valid = false;
  ResetIntegrity();
  last_gps_update_ = -INFINITY;
  gyro_heading_valid_ = false;
  dead_reckoning_active_ = false;
  lidar_speed_stamp_ = -INFINITY;
}

WeightedCloud Localizer::MatchedPoints(const WeightedCloud& cloud) const {
  return internal::MergePoints(cloud, options_.match_cell_m, options_.sensor_range_m, "Localizer");
}

Eigen::Matrix3d Localizer::Floored(Eigen::Matrix3d c) const {
  c(0, 0) = std::max(c(0, 0), options_.min_position_var);
  c(1, 1) = std::max(c(1, 1), options_.min_position_var);
  c(2, 2) = std::max(c(2, 2), options_.min_yaw_var);
  return c;
}

Eigen::Matrix3d Localizer::MatchCovariance(const ScanMatchResult& m) const {
  return Floored(0.5 * (m.covariance + m.covariance.transpose()));
}

void Localizer::Accept(const ScanMatchResult& m, double stamp) {
  pose_ = Pose2{m.refined_pose.x, m.refined_pose.y, WrapAngle(m.refined_pose.yaw)};
  covariance_ = MatchCovariance(m);
  stamp_ = stamp;
  SetAnchor();
  consecutive_degraded_ = 0;
  status_ = TrackStatus::kTracking;
}

void Localizer::SetAnchor() {
  dead_reckoning_active_ = false;
  anchor_pose_ = pose_;
  anchor_covariance_ = covariance_;
  anchor_stamp_ = stamp_;
}

const GpsFix* Localizer::FixAt(double t) const {
  auto it = std::upper_bound(gps_.begin(), gps_.end(), t,
                             [](double v, const GpsFix& f) { return v < f.stamp; });
  if (it == gps_.begin()) return nullptr;
  return &*(it - 1);
}

// Guo §IV-A: branch and bound over the prior's window; on success the refined pose starts the
// track at this scan (true), otherwise r->reason says why (false).
bool Localizer::Relocalize(const WeightedScan& scan, const SearchPrior& prior, FrameResult* r) {
  last_attempt_ = scan.stamp;
  const int candidates = candidate_count_;
  candidate_count_ = 0;  // restored below when this attempt accepts a pose
  r->init_attempted = true;
  const WeightedCloud& cloud = scan.cloud;
  PoseInitOptions io = options_.init;
  io.linear_window_m = prior.window_m;
  io.angular_window_rad = prior.yaw_window_rad;
  Clock::time_point t = Clock::now();
  const SubmapResult sub =
      maps_.Submap(prior.x, prior.y,
                   io.linear_window_m + std::min(io.max_range_m, options_.sensor_range_m) + 2.0);
  const LikelihoodField field = MakeLikelihoodField(sub.grid, options_.likelihood);
  r->submap_ms = MsSince(t);
  if (sub.degraded_share > options_.max_degraded_share) {
    r->reason = "submap degraded";
    return false;
  }
  t = Clock::now();
  try {
    r->init = InitializePose(engine_, cloud, field, {prior.x, prior.y, prior.yaw}, io);
  } catch (const Error& e) {
    if (e.code() != ErrorCode::kInvalidInput) throw;
    r->score_ms = MsSince(t);
    r->reason = e.what();
    return false;
  }
  r->measurement = r->init.score;
  r->peak_ratio = r->init.peak_ratio;
  if (!r->init.accepted) {
    r->score_ms = MsSince(t);
    r->reason = r->init.reason;
    return false;
  }
  // Refine with the tracking matcher (sub-cell pose and covariance).
  const WeightedCloud matched = MatchedPoints(cloud);
  if (matched.points.empty()) {
    r->reason = "no weighted point within the sensor range";
    return false;
  }
  SearchParameters search;
  search.linear_step_cells = 1;
  search.linear_window_cells = std::max(
      1, static_cast<int>(std::ceil(options_.refine_window_m / field.geometry.resolution)));
  search.angular_step_rad = options_.angular_step_rad;
  search.angular_window_rad =
      std::ceil(options_.refine_window_rad / options_.angular_step_rad - 1e-9) *
      options_.angular_step_rad;
  const ScanMatchResult m = engine_.ScoreCandidates(matched, field, r->init.pose, search);
  r->score_ms = MsSince(t);
  r->candidates = m.candidates;
  r->search_nodes = m.nodes_scored;
  r->points = m.points;
  r->measurement = m.best_measurement;
  r->score = m.best_score;
  if (m.best_measurement < options_.min_measurement) {
    r->reason = "refined measurement below min_measurement";
    return false;
  }
  // Confirmation: the previous attempt's pose, dead-reckoned to this scan, must agree.
  const Pose2 found{m.refined_pose.x, m.refined_pose.y, WrapAngle(m.refined_pose.yaw)};
  bool agrees = false;
  if (candidates > 0) {
    const MotionIncrement inc = motion_.Increment(candidate_stamp_, scan.stamp);
    const Pose2 expected = ComposePose(candidate_, inc);
    const double dpos = std::hypot(found.x - expected.x, found.y - expected.y);
    const double dyaw = std::fabs(WrapAngle(found.yaw - expected.yaw));
    const double tol_m =
        options_.confirm_tolerance_m +
        3.0 * std::sqrt(std::max(inc.covariance.topLeftCorner<2, 2>().trace(), 0.0));
    const double tol_rad =
        options_.confirm_tolerance_rad + 3.0 * std::sqrt(std::max(inc.covariance(2, 2), 0.0));
    agrees = dpos <= tol_m && dyaw <= tol_rad;
    if (!agrees) {
      std::ostringstream why;
      why.precision(3);
      why << "disagrees with the previous attempt by " << dpos << " m, " << dyaw * 180.0 / M_PI
          << " deg; ";
      r->reason = why.str();
    }
  }
  candidate_count_ = agrees ? candidates + 1 : 1;
  candidate_ = found;
  candidate_stamp_ = scan.stamp;
  if (candidate_count_ < options_.init_confirmations) {
    r->reason += "awaiting confirmation (" + std::to_string(candidate_count_) + " of " +
                 std::to_string(options_.init_confirmations) + ")";
    return false;
  }
  candidate_count_ = 0;
  Accept(m, scan.stamp);
  field_->valid = false;
  ResetIntegrity();
  r->status = status_;
  r->pose = pose_;
  r->covariance = covariance_;
  r->prediction = r->init.pose;
  return true;
}

// From the latest GPS fix: all headings, the window widened by the distance driven since the fix.
FrameResult Localizer::Initialize(const WeightedScan& scan, FrameResult r) {
  const Clock::time_point t_frame = Clock::now();
  r.status = TrackStatus::kInitializing;
  const GpsFix* fix = FixAt(scan.stamp);
  const auto finish = [&](const std::string& why) {
    r.reason = why.empty() ? why : "initializing: " + why;
    r.total_ms = MsSince(t_frame);
    return r;
  };
  if (fix == nullptr || scan.stamp - fix->stamp > options_.max_gps_age_s)
    return finish("no GPS fix in the last " + std::to_string(options_.max_gps_age_s) + " s");
  const double driven = std::fabs(motion_.DistanceAt(scan.stamp) - motion_.DistanceAt(fix->stamp));
  const double sigma = fix->sigma_m + driven;
  r.pose = r.prediction = Pose2{fix->x, fix->y, 0.0};
  r.covariance = Eigen::Vector3d(sigma * sigma, sigma * sigma, M_PI * M_PI).asDiagonal();
  if (scan.stamp - last_attempt_ < options_.init_interval_s)
    return finish("next attempt " +
                  std::to_string(options_.init_interval_s - (scan.stamp - last_attempt_)) +
                  " s later");
  const SearchPrior prior{
      fix->x, fix->y,
      std::min(options_.gps_sigmas * fix->sigma_m + driven, options_.init.linear_window_m), 0.0,
      M_PI};
  if (Relocalize(scan, prior, &r)) return finish("");
  return finish(r.reason);
}

bool Localizer::MatchSpectral(const WeightedCloud& cloud, const Pose2& prediction,
                              const Eigen::Matrix3d& predicted_cov, double stamp, FrameResult* r) {
  const SubmapField& fc = field_->current;
  // Rohde §IV-A: FMT of the scan against the submap within 3 sigma of the prediction.
  FmtMatchOptions fo = options_.fmt;
  fo.max_shift_m = std::clamp(3.0 * PositionSigma(predicted_cov), options_.min_fmt_shift_m,
                              options_.max_fmt_shift_m);
  fo.fmt.max_rotation = std::clamp(3.0 * std::sqrt(std::max(predicted_cov(2, 2), 0.0)),
                                   options_.min_fmt_rotation_rad, options_.max_fmt_rotation_rad);
  fo.fmt.rotation_step = fo.fmt.max_rotation / options_.fmt_rotation_steps;
  if (fc.cells.content != GridContent::kAccumulators) fo.map_channel = GridChannel::kValue;
  Clock::time_point t = Clock::now();
  try {
    r->fmt = MatchFmt(engine_, cloud, fc.cells, prediction, fo);
  } catch (const Error& e) {
    if (e.code() != ErrorCode::kInvalidInput) throw;
    r->fmt_ms = MsSince(t);
    r->reason = std::string("FMT: ") + e.what();
    return false;
  }
  r->fmt_ms = MsSince(t);
  const double quality = r->fmt.registration.peak;
  Pose2 z = r->fmt.pose;
  Eigen::Matrix3d R = r->fmt.covariance;
  if (options_.method == LocalizerMethod::kFmt && options_.fmt_match_correlation_m > 0.0 &&
      r->fmt.points > 0) {
    // The structure term, correlated along the path and in time
    // (LocalizerOptions::fmt_match_correlation_m and fmt_match_correlation_s).
    const StructureSigma structure =
        ScanStructureSigma(r->fmt.points, fo.points_sigma_m, fo.points_sigma_rad);
    const double ds = std::fabs(motion_.DistanceAt(stamp) - motion_.DistanceAt(anchor_stamp_));
    const double phi = std::exp(-ds / options_.fmt_match_correlation_m -
                                (stamp - anchor_stamp_) / options_.fmt_match_correlation_s);
    const double extra = GaussMarkovInflation(phi) - 1.0;
    R(0, 0) += structure.m * structure.m * extra;
    R(1, 1) += structure.m * structure.m * extra;
    R(2, 2) += structure.rad * structure.rad * extra;
  }

  if (options_.method == LocalizerMethod::kFused) {
    // ML candidate scoring around the FMT match (Guo eqs. 9-10): the sub-cell pose and the
    // Laplace covariance of the likelihood field's score surface.
    const double res = fc.field.geometry.resolution;
    SearchParameters search;
    search.linear_step_cells = 1;
    search.linear_window_cells =
        std::max(1, static_cast<int>(std::ceil(options_.fused_window_m / res - 1e-9)));
    search.angular_step_rad = options_.angular_step_rad;
    search.angular_window_rad =
        std::ceil(options_.fused_window_rad / options_.angular_step_rad - 1e-9) *
        options_.angular_step_rad;
    t = Clock::now();
    const ScanMatchResult m = engine_.ScoreCandidates(cloud, fc.field, z, search);
    r->score_ms = MsSince(t);
    r->candidates = m.candidates;
    r->search_nodes = m.nodes_scored;
    r->score = m.best_score;
    r->measurement = m.best_measurement;
    r->peak_ratio = m.peak_ratio;
    if (m.best_index < 0 || m.best_measurement < options_.min_measurement) {
      std::ostringstream why;
      why.precision(3);
      why << "low score after FMT: measurement " << m.best_measurement << " < "
          << options_.min_measurement;
      r->reason = why.str();
      return false;
    }
    z = Pose2{m.refined_pose.x, m.refined_pose.y, WrapAngle(m.refined_pose.yaw)};
    R = MatchCovariance(m);
  }

  if (options_.faults.rate > 0.0 &&
      std::uniform_real_distribution<double>(0.0, 1.0)(fault_rng_) < options_.faults.rate) {
    const double d = std::uniform_real_distribution<double>(options_.faults.min_m,
                                                            options_.faults.max_m)(fault_rng_);
    const double a = std::uniform_real_distribution<double>(-M_PI, M_PI)(fault_rng_);
    z.x += d * std::cos(a);
    z.y += d * std::sin(a);
    r->fault_injected = true;
  }

  // Rohde §IV-C: the match increment against the odometry since the last accepted match.
  if (options_.check_integrity) {
    const auto check = [&](IntegrityMonitor* monitor) {
      Pose2 u;
      double su = 0.0, sr = 0.0;
      if (monitor->has_reference()) {
        const MotionIncrement since = CorrectedIncrement(monitor->reference_stamp(), stamp);
        u = Pose2{since.dx, since.dy, since.dyaw};
        su = std::sqrt(std::max(since.covariance(0, 0) + since.covariance(1, 1), 0.0));
        sr = std::sqrt(std::max(since.covariance(2, 2), 0.0));
      }
      return monitor->Check(z, stamp, quality, u, su, sr);
    };
    // Lost: every match since the last accepted one refused against it. That one may have been
    // the wrong one (a few-point match that passed, its heading off), and then every right match
    // after it is refused. A match that agrees with the previous refused one, over the odometry
    // between them, is taken, and the monitor anchored on that one: the two agreeing matches a
    // relocalization asks for too. (Large run, stated noise: without it `fused` stayed lost
    // from frame 13 175 to 13 675 in the fields, every match refused, 3.8 m off at the end.)
    std::optional<IntegrityMonitor> anchored;
    if (status_ == TrackStatus::kLost && refused_match_.valid) {
      anchored = integrity_;
      anchored->Reanchor(refused_match_.pose, refused_match_.stamp);
    }
    r->integrity = check(&integrity_);
    const bool alarm = r->integrity.verdict == IntegrityVerdict::kPositionAlarm ||
                       r->integrity.verdict == IntegrityVerdict::kHeadingAlarm;
    if (alarm && anchored) {
      const IntegrityCheck c = check(&*anchored);
      if (c.accepted()) {
        integrity_ = *anchored;
        r->integrity = c;
        r->integrity.reanchored = true;
      }
    }
    if (!r->integrity.accepted()) {
      if (alarm) refused_match_ = RefusedMatch{true, z, stamp};
      r->reason = "integrity: " + r->integrity.reason;
      return false;
    }
    refused_match_.valid = false;
  }

  // Kalman update of the prediction with the match; the innovations track the gyro bias and the
  // distance scale.
  PoseEstimate e{prediction, predicted_cov};
  KalmanUpdatePose(&e, z, R);
  TrackMotionErrors(z, R, prediction, predicted_cov, stamp);
  pose_ = e.pose;
  covariance_ = Floored(e.covariance);
  stamp_ = stamp;
  SetAnchor();
  consecutive_degraded_ = 0;
  status_ = TrackStatus::kTracking;
  return true;
}

bool Localizer::FuseLidarOdometry(const WeightedCloud& cloud, double t0, double stamp,
                                  MotionIncrement* inc, FrameResult* r) {
  if (options_.method == LocalizerMethod::kMl || !options_.fuse_lidar_odometry) return false;
  // A fresh odometry whenever the previous scan it saw is not this frame's predecessor.
  if (!lidar_odometry_ || lidar_stamp_ != t0)
    lidar_odometry_ = std::make_unique<LidarOdometry>(engine_, weighting_, options_.lidar_odometry);
  lidar_stamp_ = stamp;
  const Pose2 wheel{inc->dx, inc->dy, inc->dyaw};
  const double dt = stamp - t0;
  const bool odometry = inc->missing_odometry_s == 0.0;
  bool fused = false;
  try {
    r->lidar_odometry = lidar_odometry_->Process(cloud, stamp, wheel);
    if (!r->lidar_odometry.first && !r->lidar_odometry.degraded)
      fused = GateAndFuse(odometry, stamp, dt, inc, r);
  } catch (const Error& e) {
    if (e.code() != ErrorCode::kInvalidInput) throw;
    lidar_stamp_ = -INFINITY;  // no image of this scan: start again on the next
  }
  // The speed of the increment used is the gate's reference for the frames without odometry; an
  // extrapolated one is none.
  if ((fused || odometry) && dt > 0.0) {
    lidar_speed_ = inc->dx / dt;
    lidar_speed_stamp_ = stamp;
  }
  return fused;
}

bool Localizer::GateAndFuse(bool odometry, double stamp, double dt, MotionIncrement* inc,
                            FrameResult* r) const {
  // The registration's covariance: the floor and the scan's structure (its weighted points).
  const StructureSigma structure =
      ScanStructureSigma(r->lidar_odometry.points, options_.lidar_odometry_points_sigma_m,
                         options_.lidar_odometry_points_sigma_rad);
  const double sm = std::hypot(options_.lidar_odometry_sigma_m, structure.m);
  const double sr = std::hypot(options_.lidar_odometry_sigma_rad, structure.rad);
  const Eigen::Matrix3d lidar_cov = Eigen::Vector3d(sm * sm, sm * sm, sr * sr).asDiagonal();
  const Pose2 wheel{inc->dx, inc->dy, inc->dyaw};
  Eigen::Matrix3d wheel_cov = 0.5 * (inc->covariance + inc->covariance.transpose());
  wheel_cov += Eigen::Matrix3d::Identity() * 1e-12;  // a standing vehicle's increment is exact
  const Pose2& lidar = r->lidar_odometry.increment;

  // The gate's reference: the wheel increment, or without odometry the last speed over this
  // interval (and the IMU's turn); none before a first speed.
  Pose2 reference = wheel;
  Eigen::Matrix3d reference_cov = wheel_cov;
  bool gated = true;
  if (!odometry) {
    gated = std::isfinite(lidar_speed_stamp_) && dt > 0.0;
    const double step_sigma =
        options_.lidar_odometry_accel_sigma * dt * std::max(stamp - lidar_speed_stamp_, dt);
    reference = Pose2{lidar_speed_ * dt, 0.0, wheel.yaw};
    reference_cov =
        Eigen::Vector3d(step_sigma * step_sigma, step_sigma * step_sigma, wheel_cov(2, 2))
            .asDiagonal();
  }
  if (gated) {
    const Eigen::Vector3d d(lidar.x - reference.x, lidar.y - reference.y,
                            std::remainder(lidar.yaw - reference.yaw, 2.0 * M_PI));
    r->lidar_odometry_gate_m2 = d.dot((reference_cov + lidar_cov).ldlt().solve(d));
    if (!(r->lidar_odometry_gate_m2 <= options_.lidar_odometry_gate)) {
      r->lidar_odometry_refused = true;
      return false;
    }
  }
  Eigen::Matrix3d cov;
  const Pose2 u = FuseIncrements(wheel, wheel_cov, lidar, lidar_cov, &cov);
  inc->dx = u.x;
  inc->dy = u.y;
  inc->dyaw = u.yaw;
  inc->covariance = cov;
  r->lidar_odometry_fused = true;
  return true;
}

void Localizer::ResetIntegrity() {
  integrity_.Reset();
  refused_match_.valid = false;
}

MotionIncrement Localizer::CorrectedIncrement(double t0, double t1) const {
  // Once the matches have taught the bias and the scale, an increment corrected by them is off
  // by their estimates' errors, not by the prior's: on the small simulated run the prior's 2 %
  // scale term alone was 0.015 m of a 0.75 m step, where the wheel odometry's error was 0.002 m.
  MotionNoise noise = motion_.options().noise;
  if (options_.track_motion_errors) {
    noise.yaw_rate_bias_sigma = std::sqrt(std::max(gyro_cov_(1, 1), 0.0));
    noise.distance_scale_sigma = std::sqrt(std::max(odometry_scale_var_, 0.0));
  }
  return motion_.Increment(t0, t1, noise, MotionCorrection{yaw_rate_bias_, odometry_scale_});
}

bool Localizer::TrackingWindowCovers(const Eigen::Matrix3d& cov) const {
  double lin = options_.max_linear_window_m, ang = options_.max_angular_window_rad;
  if (options_.method != LocalizerMethod::kMl) {
    lin = options_.max_fmt_shift_m;
    ang = options_.max_fmt_rotation_rad;
  } else if (bnb_tracking_) {
    lin = options_.full_window_m;
    ang = options_.full_window_rad;
  } else if (!options_.adaptive_window) {
    lin = options_.min_linear_window_m;
    ang = options_.min_angular_window_rad;
  }
  return 3.0 * PositionSigma(cov) <= lin && 3.0 * std::sqrt(std::max(cov(2, 2), 0.0)) <= ang;
}

MotionIncrement Localizer::UntrackedIncrement(double t0, double t1) const {
  MotionNoise noise = motion_.options().noise;
  noise.yaw_rate_bias_sigma = 0.0;
  noise.distance_scale_sigma = 0.0;
  return motion_.Increment(t0, t1, noise);
}

void Localizer::PropagateDeadReckoning(const Pose2& from, const MotionIncrement& inc) {
  using Matrix5d = Eigen::Matrix<double, 5, 5>;
  if (!dead_reckoning_active_) {
    dead_reckoning_.setZero();
    dead_reckoning_.topLeftCorner<3, 3>() = covariance_;
    dead_reckoning_(3, 3) = gyro_cov_(1, 1);
    dead_reckoning_(4, 4) = odometry_scale_var_;
    dead_reckoning_active_ = true;
  }
  const double dt = inc.t1 - inc.t0;
  const Eigen::Matrix3d q = UntrackedIncrement(inc.t0, inc.t1).covariance;
  const double c = std::cos(from.yaw), s = std::sin(from.yaw);
  Eigen::Matrix3d rot = Eigen::Matrix3d::Identity();
  rot.topLeftCorner<2, 2>() << c, -s, s, c;
  // x' = x + R(yaw) d, yaw' = yaw + dyaw with d = k d_raw and dyaw = dyaw_raw - b dt.
  Matrix5d F = Matrix5d::Identity();
  F(0, 2) = -s * inc.dx - c * inc.dy;
  F(1, 2) = c * inc.dx - s * inc.dy;
  F(2, 3) = -dt;
  const double k = odometry_scale_ > 0.0 ? odometry_scale_ : 1.0;
  F(0, 4) = (c * inc.dx - s * inc.dy) / k;
  F(1, 4) = (s * inc.dx + c * inc.dy) / k;
  Matrix5d Q = Matrix5d::Zero();
  Q.topLeftCorner<3, 3>() = rot * q * rot.transpose();
  Q(3, 3) =
      options_.track_motion_errors ? options_.gyro_bias_walk * options_.gyro_bias_walk * dt : 0.0;
  Q(4, 4) = options_.track_motion_errors
                ? options_.odometry_scale_walk * options_.odometry_scale_walk * dt
                : 0.0;
  const Matrix5d P = F * dead_reckoning_ * F.transpose() + Q;
  dead_reckoning_ = 0.5 * (P + P.transpose());
  covariance_ = dead_reckoning_.topLeftCorner<3, 3>();
}

void Localizer::TrackMotionErrors(const Pose2& match, const Eigen::Matrix3d& match_cov,
                                  const Pose2& prediction, const Eigen::Matrix3d& predicted_cov,
                                  double stamp) {
  if (!options_.track_motion_errors) return;
  const double walk2 = options_.gyro_bias_walk * options_.gyro_bias_walk;
  const double since = std::isfinite(motion_errors_stamp_) ? stamp - motion_errors_stamp_ : 0.0;
  if (since > 0.0)
    odometry_scale_var_ += options_.odometry_scale_walk * options_.odometry_scale_walk * since;
  // The heading: the gyro's heading theta carried from the last match by the raw yaw increment
  // less b dt (the increment's own noise, without the model's bias term, which b carries; b
  // walks by gyro_bias_walk), then updated with the match's heading.
  if (gyro_heading_valid_ && since > 0.0) {
    const MotionIncrement inc = UntrackedIncrement(motion_errors_stamp_, stamp);
    gyro_heading_ = WrapAngle(gyro_heading_ + inc.dyaw - yaw_rate_bias_ * since);
    Eigen::Matrix2d F;
    F << 1.0, -since, 0.0, 1.0;
    Eigen::Matrix2d Q;
    Q << inc.covariance(2, 2) + walk2 * since * since * since / 3.0, -walk2 * since * since / 2.0,
        -walk2 * since * since / 2.0, walk2 * since;
    gyro_cov_ = F * gyro_cov_ * F.transpose() + Q;
  } else if (since > 0.0) {
    gyro_cov_(1, 1) += walk2 * since;
  }
  motion_errors_stamp_ = stamp;
  const double nu = WrapAngle(match.yaw - gyro_heading_);
  const double s_yaw = gyro_cov_(0, 0) + match_cov(2, 2);
  if (gyro_heading_valid_ && s_yaw > 0.0 && nu * nu <= kGyroHeadingGate * s_yaw) {
    const Eigen::Vector2d k = gyro_cov_.col(0) / s_yaw;
    gyro_heading_ = WrapAngle(gyro_heading_ + k(0) * nu);
    yaw_rate_bias_ += k(1) * nu;
    gyro_cov_ -= k * s_yaw * k.transpose();
    gyro_cov_ = 0.5 * (gyro_cov_ + gyro_cov_.transpose());
  } else {
    // The first match, or one the gyro's heading cannot explain (a relocalization): the heading
    // starts again from it, the bias as it was.
    gyro_heading_ = match.yaw;
    gyro_cov_(0, 0) = match_cov(2, 2);
    gyro_cov_(0, 1) = gyro_cov_(1, 0) = 0.0;
    gyro_heading_valid_ = true;
  }
  const double span = stamp - anchor_stamp_;  // the prediction's span
  if (!(span > 0.0 && span <= 1.0)) return;
  // Along the track (the direction from the anchor to the prediction): nu = (k_true - k) d + noise
  // over the raw distance d.
  const Eigen::Vector2d along(prediction.x - anchor_pose_.x, prediction.y - anchor_pose_.y);
  const double driven = along.norm();
  if (driven > 0.1 && odometry_scale_ > 0.0) {
    const Eigen::Vector2d u = along / driven;
    const double s_along =
        u.dot((predicted_cov.topLeftCorner<2, 2>() + match_cov.topLeftCorner<2, 2>()) * u);
    const double nu = u.dot(Eigen::Vector2d(match.x - prediction.x, match.y - prediction.y));
    const double h = driven / odometry_scale_;
    const double k = odometry_scale_var_ * h / (h * h * odometry_scale_var_ + s_along);
    odometry_scale_ += k * nu;
    odometry_scale_var_ *= 1.0 - k * h;
  }
}

void Localizer::FuseGps(double stamp, FrameResult* r) {
  if (options_.method == LocalizerMethod::kMl || !options_.fuse_gps) return;
  const GpsFix* fix = FixAt(stamp);
  if (fix == nullptr || !(fix->stamp > last_gps_fused_) ||
      stamp - fix->stamp > options_.max_gps_age_s)
    return;
  last_gps_fused_ = fix->stamp;
  // The fix, carried from its stamp to this one by the odometry increment (turned into the map
  // frame at the heading of the fix's time), with that increment's uncertainty added.
  const MotionIncrement inc = CorrectedIncrement(fix->stamp, stamp);
  const double yaw = pose_.yaw - inc.dyaw, c = std::cos(yaw), s = std::sin(yaw);
  Eigen::Matrix2d rot;
  rot << c, -s, s, c;
  const double x = fix->x + c * inc.dx - s * inc.dy, y = fix->y + s * inc.dx + c * inc.dy;
  const Eigen::Matrix2d carry = rot * inc.covariance.topLeftCorner<2, 2>() * rot.transpose();
  const double fix_var = fix->sigma_m * fix->sigma_m;
  PoseEstimate e{pose_, covariance_};
  // The gate takes the fix at its stated error: a jump is far outside it whatever came before.
  if (PositionInnovation(e, x, y, Eigen::Matrix2d::Identity() * fix_var + carry) >
      options_.gps_gate)
    return;
  // The update takes the fix's error as what it is, a first-order Gauss-Markov process with
  // time constant gps_correlation_s: correlation phi = e^{-dt / tau} to the fix fused dt earlier.
  const double phi = std::exp(-(fix->stamp - last_gps_update_) / options_.gps_correlation_s);
  const double inflation = GaussMarkovInflation(phi);
  // The heading is kept: a 10 m fix says next to nothing about it, but through the estimate's
  // heading-position covariance the fixes' wander would turn it.
  const Eigen::Matrix2d R = Eigen::Matrix2d::Identity() * (fix_var * inflation) + carry;
  if (dead_reckoning_active_) {
    // Lost: covariance_ is the dead reckoning's pose block; its bias and scale are kept too.
    const Eigen::Vector2d dx = KalmanUpdatePositionKeepingTheRest(
        &dead_reckoning_, Eigen::Vector2d(x - pose_.x, y - pose_.y), R);
    pose_.x += dx(0);
    pose_.y += dx(1);
    covariance_ = dead_reckoning_.topLeftCorner<3, 3>();
  } else {
    KalmanUpdatePositionKeepingHeading(&e, x, y, R);
    pose_ = e.pose;
    covariance_ = e.covariance;
  }
  last_gps_update_ = fix->stamp;
  r->gps_fused = true;
}

WeightedScan WeighScan(const Engine& engine, const Scan& scan, const WeightingOptions& options) {
  engine.TakeKernelTimes();  // what ran before is not this scan's
  WeightedScan w;
  w.stamp = scan.stamp;
  const Clock::time_point t = Clock::now();
  w.cloud = engine.WeightPoints(scan, options);
  w.weight_ms = MsSince(t);
  w.kernels = engine.TakeKernelTimes();
  return w;
}

FrameResult Localizer::Process(const Scan& scan) {
  Require(initialized_, "Process before Reset or StartFromGps");
  return Process(WeighScan(engine_, scan, weighting_));
}

FrameResult Localizer::Process(const WeightedScan& scan) {
  engine_.TakeKernelTimes();  // what ran before this frame is not the frame's
  FrameResult r = ProcessFrame(scan);
  r.total_ms += scan.weight_ms;  // the frame's latency includes its weighting, done before
  r.kernels = scan.kernels;
  for (const KernelTime& k : engine_.TakeKernelTimes())
    internal::AddKernelTime(&r.kernels, k.kernel, k.launches, k.ms);
  return r;
}

FrameResult Localizer::ProcessFrame(const WeightedScan& scan) {
  Require(initialized_, "Process before Reset or StartFromGps");
  const Clock::time_point t_frame = Clock::now();
  FrameResult r;
  r.frame = frame_++;
  r.stamp = scan.stamp;
  r.weight_ms = scan.weight_ms;
  if (status_ == TrackStatus::kInitializing) {
    Require(!(scan.stamp < stamp_), "time goes backwards");
    stamp_ = scan.stamp;
    return Initialize(scan, r);
  }

  // Predict (Guo eqs. 6-8). Throws for time going backwards.
  MotionIncrement inc = CorrectedIncrement(stamp_, scan.stamp);
  Pose2 prediction = ComposePose(pose_, inc);
  Eigen::Matrix3d predicted_cov = ComposeCovariance(pose_, covariance_, inc);
  const double previous_stamp = stamp_;
  stamp_ = scan.stamp;
  r.prediction = prediction;
  r.motion = inc.status;

  auto fall_back = [&](const std::string& why) {
    ++consecutive_degraded_;
    status_ =
        consecutive_degraded_ >= options_.lost_after ? TrackStatus::kLost : TrackStatus::kDegraded;
    // Lost, the estimate is the dead reckoning, and its covariance carries the gyro bias and
    // distance scale errors as states. Chained per increment with the model's sigmas, a bias
    // error added as white noise, where its heading error grows linearly: on the small simulated
    // run dead-reckoned from the start, 2.4 deg and 7.8 m were reported after 60 s, 16.9 deg and
    // 45 m off (now 36 deg and 96 m, from the model's 0.6 deg/s). A tracked bias's variance and
    // its walk (gyro_bias_walk) grow it more slowly: the large run's 27 s without structure end
    // at 2.2 deg reported, 0.21 deg off (the motion model's heading noise, ten times the
    // simulated gyro's, is most of it).
    if (status_ == TrackStatus::kLost)
      PropagateDeadReckoning(pose_, inc);
    else
      covariance_ = predicted_cov;
    pose_ = prediction;
    r.status = status_;
    r.reason = why;
    if (inc.status != MotionStatus::kOk) r.reason += "; prediction: " + inc.reason;
    FuseGps(scan.stamp, &r);
    r.pose = pose_;
    r.covariance = covariance_;
    r.total_ms = MsSince(t_frame);
    return r;
  };

  // Lost, but with the dead reckoning still inside the tracking search's largest window: the
  // frame is matched as a degraded one is, so that a short outage ends at its first good scan
  // rather than after a relocalization's attempts a second apart (1-8 s on the large run).
  if (status_ == TrackStatus::kLost && !TrackingWindowCovers(predicted_cov)) {
    // Relocalize around the GPS fix when there is one (its error bound does not depend on how
    // long the track has been lost), else around the dead reckoning. The dead reckoning's
    // uncertainty is that of one increment from the last matched pose: chaining per-frame
    // increments would add the gyro bias as white noise and understate the heading error of a
    // long outage (the bias is constant, its heading error grows linearly).
    if (options_.relocalize_when_lost && scan.stamp - last_attempt_ >= options_.init_interval_s) {
      const Eigen::Matrix3d since = ComposeCovariance(anchor_pose_, anchor_covariance_,
                                                      motion_.Increment(anchor_stamp_, scan.stamp));
      const double syaw = std::sqrt(std::max({predicted_cov(2, 2), since(2, 2), 0.0}));
      const double sxy = std::max(PositionSigma(predicted_cov), PositionSigma(since));
      SearchPrior prior{
          prediction.x, prediction.y,
          std::clamp(options_.gps_sigmas * sxy, options_.min_relocalize_window_m,
                     options_.init.linear_window_m),
          prediction.yaw,
          std::clamp(options_.gps_sigmas * syaw, options_.min_relocalize_window_rad, M_PI)};
      const GpsFix* fix = FixAt(scan.stamp);
      if (fix != nullptr && scan.stamp - fix->stamp <= options_.max_gps_age_s) {
        const double driven =
            std::fabs(motion_.DistanceAt(scan.stamp) - motion_.DistanceAt(fix->stamp));
        prior.x = fix->x;
        prior.y = fix->y;
        prior.window_m =
            std::min(options_.gps_sigmas * fix->sigma_m + driven, options_.init.linear_window_m);
      }
      if (Relocalize(scan, prior, &r)) {
        r.reason = "relocalized";
        r.total_ms = MsSince(t_frame);
        return r;
      }
      --consecutive_degraded_;
      return fall_back("lost: relocalization refused: " + r.reason);
    }
    --consecutive_degraded_;  // stays lost; the count does not matter any more
    return fall_back(options_.relocalize_when_lost ? "lost: next relocalization later"
                                                   : "lost: re-initialization needed");
  }

  // The weighted points within the sensor range.
  Clock::time_point t = Clock::now();
  const WeightedCloud cloud = MatchedPoints(scan.cloud);
  r.points = static_cast<int64_t>(cloud.points.size());
  if (cloud.points.empty()) return fall_back("no weighted points within the sensor range");
  if (FuseLidarOdometry(cloud, previous_stamp, scan.stamp, &inc, &r)) {
    prediction = ComposePose(pose_, inc);
    predicted_cov = ComposeCovariance(pose_, covariance_, inc);
    r.prediction = prediction;
  }

  // Candidate window: the fixed full window for branch and bound, else 3 sigma of the
  // prediction, clamped.
  const double res = maps_.georef().resolution;
  double lin_win = options_.min_linear_window_m, ang_win = options_.min_angular_window_rad;
  if (bnb_tracking_) {
    lin_win = options_.full_window_m;
    ang_win = options_.full_window_rad;
  } else if (options_.adaptive_window) {
    lin_win = std::clamp(3.0 * PositionSigma(predicted_cov), options_.min_linear_window_m,
                         options_.max_linear_window_m);
    ang_win = std::clamp(3.0 * std::sqrt(std::max(predicted_cov(2, 2), 0.0)),
                         options_.min_angular_window_rad, options_.max_angular_window_rad);
  }
  SearchParameters search;
  search.linear_step_cells = options_.linear_step_cells;
  search.linear_window_cells =
      std::max(options_.linear_step_cells,
               static_cast<int>(std::ceil(lin_win / (res * options_.linear_step_cells))) *
                   options_.linear_step_cells);
  search.angular_step_rad = options_.angular_step_rad;
  search.angular_window_rad =
      std::ceil(ang_win / options_.angular_step_rad - 1e-9) * options_.angular_step_rad;

  // The submap and its likelihood field, replaced only when the prediction left the cached one:
  // by the one built ahead (on the worker, waiting for it if it is not done; or in slices, its
  // rows left built now) when it covers the prediction, else built now. Either way the choice
  // does not depend on timing.
  t = Clock::now();
  const double needed =
      SubmapRadius(options_.sensor_range_m, search.linear_window_cells * res / 3.0);
  FieldCache& cache = *field_;
  const auto covers = [&](const SubmapField& f) {
    return std::hypot(prediction.x - f.cx, prediction.y - f.cy) + needed <= f.radius;
  };
  const LocalizerMethod method = options_.method;
  if (!cache.valid || !covers(cache.current)) {
    bool swapped = false;
    std::optional<SubmapField> ahead;
    if (cache.next.valid()) ahead = cache.next.get();
    if (cache.sliced_rows >= 0) {
      if (covers(cache.sliced))
        BuildFieldRows(method, options_.likelihood, pyramid_depth(), cache.sliced_rows,
                       FieldRows(method, cache.sliced), &cache.sliced);
      ahead = std::move(cache.sliced);
      cache.sliced_rows = -1;
    }
    if (ahead) {
      if (covers(*ahead)) {
        cache.spare = std::move(cache.current);
        cache.current = std::move(*ahead);
        swapped = true;
      } else {
        cache.spare = std::move(*ahead);
      }
    }
    if (!swapped) {
      cache.valid = false;  // (current's arrays go to the build)
      cache.current = BuildSubmapField(
          maps_, method, options_.likelihood, pyramid_depth(), prediction.x, prediction.y,
          needed + options_.recenter_distance_m, std::move(cache.current));
    }
    cache.valid = true;
    ++fields_built_;
    r.field_rebuilt = true;
  }
  const SubmapField& fc = cache.current;
  // Half way through the current submap's margin, start the next one recenter_distance_m / 2
  // ahead along the direction travelled since its centre; kSliced builds a slice of it in each
  // frame after that.
  const double moved = std::hypot(prediction.x - fc.cx, prediction.y - fc.cy);
  const bool pending = cache.next.valid() || cache.sliced_rows >= 0;
  if (submaps_ != BackgroundSubmaps::kOff && !pending &&
      moved > 0.5 * options_.recenter_distance_m && moved > 0.0) {
    const double ahead = 0.5 * options_.recenter_distance_m / moved;
    const double nx = prediction.x + ahead * (prediction.x - fc.cx);
    const double ny = prediction.y + ahead * (prediction.y - fc.cy);
    const double radius = needed + options_.recenter_distance_m;
    if (submaps_ == BackgroundSubmaps::kOn) {
      cache.next =
          std::async(std::launch::async, BuildSubmapField, std::ref(maps_), method,
                     options_.likelihood, pyramid_depth(), nx, ny, radius, std::move(cache.spare));
    } else {
      cache.sliced = GatherSubmap(maps_, method, nx, ny, radius, std::move(cache.spare));
      cache.sliced_rows = 0;
    }
    ++background_builds_;
  } else if (cache.sliced_rows >= 0 && cache.sliced_rows < FieldRows(method, cache.sliced)) {
    const int rows = FieldRows(method, cache.sliced);
    const int end = std::min(rows, cache.sliced_rows + (rows + kFieldSlices - 1) / kFieldSlices);
    BuildFieldRows(method, options_.likelihood, pyramid_depth(), cache.sliced_rows, end,
                   &cache.sliced);
    cache.sliced_rows = end;
  }
  r.submap_ms = MsSince(t);
  if (fc.cells.degraded_share > options_.max_degraded_share) {
    std::ostringstream m;
    m << "submap: " << 100.0 * fc.cells.degraded_share
      << " % of the cells in tiles that failed to load";
    return fall_back(m.str());
  }

  // The frame's result once a match was taken; a rebuilt submap prefetches the tiles ahead.
  const auto tracked = [&] {
    r.status = status_;
    if (inc.status != MotionStatus::kOk) r.reason = "prediction: " + inc.reason;
    r.pose = pose_;
    r.covariance = covariance_;
    if (r.field_rebuilt) {
      const double speed = inc.t1 > inc.t0 ? inc.distance_m / (inc.t1 - inc.t0) : 0.0;
      maps_.Prefetch(pose_, std::fabs(speed), 5.0, fc.radius);
    }
    r.total_ms = MsSince(t_frame);
    return r;
  };

  if (options_.method != LocalizerMethod::kMl) {
    if (!MatchSpectral(cloud, prediction, predicted_cov, scan.stamp, &r)) {
      r.match_rejected = true;
      return fall_back(r.reason);
    }
    FuseGps(scan.stamp, &r);
    return tracked();
  }

  // Score the candidates (Guo eqs. 9-10).
  t = Clock::now();
  MotionPrior prior;
  if (options_.use_motion_prior) {
    prior.sigma_xy = std::max(PositionSigma(predicted_cov), options_.prior_sigma_xy_floor_m);
    prior.sigma_yaw =
        std::max(std::sqrt(std::max(predicted_cov(2, 2), 0.0)), options_.prior_sigma_yaw_floor_rad);
  }
  ScanMatchResult m;
  if (bnb_tracking_) {
    WindowSearchOptions wo;
    wo.max_nodes = options_.max_search_nodes;
    wo.second_floor = options_.max_peak_ratio;  // the acceptance below needs no lower peak
    m = engine_.SearchCandidates(cloud, fc.pyramid, prediction, search, prior, wo);
  } else {
    m = engine_.ScoreCandidates(cloud, fc.field, prediction, search, prior);
  }
  r.score_ms = MsSince(t);
  r.candidates = m.candidates;
  r.search_nodes = m.nodes_scored;
  r.score = m.best_score;
  r.measurement = m.best_measurement;
  r.peak_ratio = m.peak_ratio;

  // Accept or reject the match.
  std::ostringstream why;
  why.precision(3);
  if (m.budget_exceeded) {
    why << "search budget of " << options_.max_search_nodes << " nodes exceeded";
  } else if (m.best_index < 0) {
    why << "no candidate scored";
  } else if (m.best_measurement < options_.min_measurement) {
    why << "low score: measurement " << m.best_measurement << " < " << options_.min_measurement;
  } else if (m.peak_ratio > options_.max_peak_ratio) {
    why << "ambiguous peak: ratio " << m.peak_ratio << " > " << options_.max_peak_ratio;
  } else if (options_.reject_border_peak) {
    const int64_t plane = static_cast<int64_t>(m.nx) * m.ny;
    const int a = static_cast<int>(m.best_index / plane);
    const int jy = static_cast<int>((m.best_index % plane) / m.nx);
    const int jx = static_cast<int>(m.best_index % m.nx);
    const bool border = jx == 0 || jx == m.nx - 1 || jy == 0 || jy == m.ny - 1 ||
                        (m.num_angles > 1 && (a == 0 || a == m.num_angles - 1));
    if (border) why << "peak on the border of the candidate window";
  }
  if (!why.str().empty()) return fall_back(why.str());

  TrackMotionErrors(m.refined_pose, MatchCovariance(m), prediction, predicted_cov, scan.stamp);
  Accept(m, scan.stamp);
  return tracked();
}

}  // namespace gridloc
