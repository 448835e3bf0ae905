// gridloc::Localizer: per frame predict with the motion model, cut the submap around the
// prediction, match the scan, report status. Three matchers (LocalizerMethod): Guo §IV-B's
// candidate scoring (ML with the motion prior), Rohde §IV's FMT map matching with CUSUM
// integrity checks and Kalman fusion, and both in turn (FMT's wide basin refined by ML scoring).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "gridloc/dataset.hpp"
#include "gridloc/engine.hpp"
#include "gridloc/fmt_matcher.hpp"
#include "gridloc/integrity.hpp"
#include "gridloc/lidar_odometry.hpp"
#include "gridloc/likelihood.hpp"
#include "gridloc/map_manager.hpp"
#include "gridloc/motion_model.hpp"
#include "gridloc/pose_init.hpp"
#include "gridloc/scan_match.hpp"
#include "gridloc/weighting.hpp"

namespace gridloc {

// kInitializing: no pose yet (started from GPS); the frame's pose is the GPS fix with its
// uncertainty and no heading, and a branch-and-bound search around the fix
// runs every init_interval_s until it accepts a pose (Guo §IV-A: otherwise dead-reckon and retry
// on later frames). kTracking: the frame's pose is the match. kDegraded: the match was rejected
// (see FrameResult::reason) and the pose is the motion model's prediction. kLost: `lost_after`
// consecutive degraded frames; the pose is dead reckoning, and the same search runs every
// init_interval_s (relocalize_when_lost) around the GPS fix, or without GPS around the dead
// reckoning, until it accepts a pose. While the dead reckoning's 3 sigma still fits the tracking
// window, a lost frame is matched as a degraded one instead (with or without
// relocalize_when_lost).
enum class TrackStatus { kInitializing, kTracking, kDegraded, kLost };
const char* TrackStatusName(TrackStatus status);

// kMl (Guo): the best candidate pose of the likelihood-field search is the pose. kFmt (Rohde):
// the FMT match (fmt_matcher.hpp) passes the integrity monitor and is fused by a Kalman update
// with the prediction (and GPS fixes). kFused: the FMT match is refined by ML candidate scoring
// over a small window around it, then checked and fused as kFmt's.
enum class LocalizerMethod { kMl, kFmt, kFused };

// Where the next submap is built (LocalizerOptions::background_submaps).
enum class BackgroundSubmaps {
  kAuto,    // kOn for fmt and fused, and for ml on more than 2 hardware threads; else kSliced
  kOn,      // on a worker thread ahead of the vehicle
  kSliced,  // ahead of the vehicle on the frames' own threads: its cells in one frame, then its
            // likelihood field a quarter of the rows per frame (fmt's submap has no field: its
            // values and weight sums are all gathered in the one frame)
  kOff,     // in the frame that needs it
};
const char* BackgroundSubmapsName(BackgroundSubmaps mode);  // "auto" | "on" | "sliced" | "off"
// "auto" | "on" | "sliced" | "off"; throws Error(kInvalidArgument) for anything else.
BackgroundSubmaps ParseBackgroundSubmaps(const std::string& name);
// How kMl searches its candidate window (LocalizerOptions::tracking_search).
enum class TrackingSearch {
  kExhaustive,     // every candidate of the (adaptive) window is scored
  kBranchAndBound  // the fixed full window, exactly, by branch and bound over a max pyramid
};
const char* TrackingSearchName(TrackingSearch search);  // "exhaustive" | "bnb"
// "exhaustive" | "bnb"; throws Error(kInvalidArgument) for anything else.
TrackingSearch ParseTrackingSearch(const std::string& name);
const char* LocalizerMethodName(LocalizerMethod method);
// "ml" | "fmt" | "fused"; throws Error(kInvalidArgument) for anything else.
LocalizerMethod ParseLocalizerMethod(const std::string& name);

// Fault injection for validating the integrity monitor: this share of the map matches (kFmt,
// kFused) is replaced, before the integrity check, by the match moved min_m..max_m in a random
// direction (uniform distance). FrameResult::fault_injected marks them.
struct MatchFaults {
  double rate = 0.0;  // 0: none
  double min_m = 0.5;
  double max_m = 5.0;
  uint64_t seed = 1;
};

struct LocalizerOptions {
  LocalizerMethod method = LocalizerMethod::kMl;
  MotionModelOptions motion;
  LikelihoodOptions likelihood;
  // Weighted points farther than this from the sensor (horizontally, m) are not matched. The
  // submap has the radius SubmapRadius(sensor_range_m, sigma) + recenter_distance_m, so it still
  // covers the range around any prediction within recenter_distance_m of its centre; the field
  // is rebuilt only when the prediction moves farther than that (or the uncertainty grows).
  double sensor_range_m = 50.0;
  double recenter_distance_m = 10.0;
  // kOn: build the next submap (and field) on a worker thread ahead of the vehicle, once it is
  // half way through the current one's margin, so that a frame waits for a rebuild only when the
  // worker has not finished (or the vehicle went elsewhere than predicted). kSliced: the same
  // submap from the same frame on, but built by the frames themselves, a slice each (the cells,
  // then four slices of the field's rows; what is left when the submap is needed, in that
  // frame). kOff: in the frame that leaves the current one. kAuto: fmt and fused build ahead
  // (their submaps, the values and weight sums, take up to 7-10 ms in the frame on the 2-core
  // VM; ahead or in the frame gave the same fmt latency p99, 33.5 against 33.6 ms, on frames
  // 0:2000 of the large run); ml's field comes from the cell values alone (0.7 ms for a 1 201^2
  // submap, and 4 ms for its field), and on 2 cores a worker beside the frames costs them more
  // than that (large run, 2026-12-16: ahead 174-189 frames/s with a latency p99 of 14.6-16.0 ms,
  // in the frame 207 frames/s and 12.2 ms), so ml builds in slices there (bench/RESULTS.md) and
  // ahead with more cores.
  BackgroundSubmaps background_submaps = BackgroundSubmaps::kAuto;
  // The matched points are merged per match_cell_m cell of the sensor frame (weighted centroid,
  // summed weight; 0 keeps every point): a wall seen by several beams costs one gather per cell.
  double match_cell_m = 0.1;
  // Candidate window (Guo §IV-B): half-extents in metres and radians, steps in cells and radians.
  // With adaptive_window the half-extents are 3 sigma of the predicted covariance, clamped to
  // [min, max].
  bool adaptive_window = true;
  double min_linear_window_m = 0.5;
  double max_linear_window_m = 1.0;
  double min_angular_window_rad = 1.0 * M_PI / 180.0;
  double max_angular_window_rad = 2.0 * M_PI / 180.0;
  int linear_step_cells = 1;  // 0.1 m on a 0.1 m map
  // kMl with kBranchAndBound: the window is fixed at +-full_window_m and +-full_window_rad (the
  // steps above; the linear step must be 1 cell) whatever the covariance, and searched exactly
  // by branch and bound (Engine::SearchCandidates) over a max pyramid of search_depth levels
  // that each submap keeps with its field. A search that has scored max_search_nodes nodes
  // stops and the frame is degraded (a bounded worst case: the exhaustive window is
  // (2 full_window_m / 0.1 m + 1)^2 x (2 full_window_rad / angular_step_rad + 1) candidates).
  TrackingSearch tracking_search = TrackingSearch::kExhaustive;
  double full_window_m = 1.5;
  double full_window_rad = 3.0 * M_PI / 180.0;
  int search_depth = 4;
  int64_t max_search_nodes = 60000;
  double angular_step_rad = 0.25 * M_PI / 180.0;
  // Guo eq. (9): the prior is the Gaussian of the predicted covariance, its sigmas floored here.
  // The floors are wide on purpose: the eq. (10) score is a normalized sum (a best candidate of
  // 0.9 has neighbours of 0.8 a few cells away), not a product of per-point likelihoods, so a
  // prior as tight as the odometry (centimetres) outweighs it and the estimate lags behind the
  // truth. Measured on the tiny simulated run: floors 0.1 m / 0.5 deg gave 0.12 m mean error
  // (0.17 m along the road at worst), 1 m / 2 deg about 0.02 m. The prior then only breaks ties
  // along degenerate directions (a featureless road).
  bool use_motion_prior = true;
  double prior_sigma_xy_floor_m = 1.0;
  double prior_sigma_yaw_floor_rad = 2.0 * M_PI / 180.0;
  // Acceptance of a match: measurement score (Guo eq. 10, in [0, 1]) at least this, peak ratio
  // (second distinct peak over the best) at most this, best candidate not on the window border.
  // Measured on the tiny simulated run (VLP-16, 30 % of the parked cars changed): 0.62..0.97 at
  // the true pose, at most 0.18 around a pose 8 m off.
  double min_measurement = 0.35;
  double max_peak_ratio = 0.95;
  bool reject_border_peak = true;
  // At most this share of the submap's cells in tiles that failed to load.
  double max_degraded_share = 0.5;
  int lost_after = 10;  // consecutive degraded frames
  // Floor of the reported covariance of a matched pose (variances, m^2 and rad^2).
  double min_position_var = 0.005 * 0.005;
  double min_yaw_var = std::pow(0.01 * M_PI / 180.0, 2);
  // Initialization from GPS (Guo §IV-A): the search window is gps_sigmas times the fix's sigma
  // plus the distance driven since the fix, at most init.linear_window_m; all headings (or
  // init.angular_window_rad around 0); at most one attempt per init_interval_s, with a fix at
  // most max_gps_age_s old. An accepted pose is refined by the tracking matcher over
  // +-refine_window_m and +-refine_window_rad before tracking starts.
  PoseInitOptions init;
  double gps_sigmas = 3.0;
  double init_interval_s = 1.0;
  double max_gps_age_s = 2.0;
  double refine_window_m = 0.3;
  double refine_window_rad = 1.0 * M_PI / 180.0;
  // A pose is taken only when this many consecutive attempts accept poses that agree after dead
  // reckoning between them (within confirm_tolerance_m + 3 sigma of the increment, and
  // confirm_tolerance_rad + 3 sigma): one scan can match a wrong place when the GPS fix is
  // farther off than it claims (multipath) and the truth lies outside the window.
  int init_confirmations = 2;
  double confirm_tolerance_m = 0.3;
  double confirm_tolerance_rad = 1.0 * M_PI / 180.0;
  // Lost: every init_interval_s the same search around the GPS fix (as for initialization), or
  // without GPS around the dead-reckoned pose, over gps_sigmas times its sigmas (at least the
  // minimum windows below, at most init.linear_window_m); the heading window is gps_sigmas times
  // the dead reckoning's heading sigma either way (at least min_relocalize_window_rad).
  bool relocalize_when_lost = true;
  double min_relocalize_window_m = 10.0;
  double min_relocalize_window_rad = 5.0 * M_PI / 180.0;
  // kFmt / kFused map matching (Rohde §IV-A). The FMT search window is 3 sigma of the
  // predicted covariance, clamped to [min, max] (fmt.max_shift_m and fmt.fmt.max_rotation are
  // set per frame from it). With a values-only map the cell value M replaces the weight channel.
  FmtMatchOptions fmt;
  double min_fmt_shift_m = 0.5, max_fmt_shift_m = 1.5;
  double min_fmt_rotation_rad = 0.5 * M_PI / 180.0, max_fmt_rotation_rad = 2.0 * M_PI / 180.0;
  // The rotation batch has 2 fmt_rotation_steps + 1 rotations across the window, which the
  // refinement (fmt.fmt.refine_steps) then refines. Small run, first 250 frames: 3 steps gave a
  // mean heading error of 0.043 deg at 192 ms per frame, 1 step 0.022 deg at 168 ms.
  int fmt_rotation_steps = 1;
  // kFmt: what a match's scan structure costs it (FmtMatchOptions::points_sigma_m / N^0.75 and
  // points_sigma_rad / N) is the same from one frame to the next while the scene is (a fence in
  // a field keeps its ambiguity): that part of the match covariance is taken as a first-order
  // Gauss-Markov error along the path, correlated over fmt_match_correlation_m, and inflated by
  // (1 + phi) / (1 - phi), phi = e^{-ds / L}, ds the distance driven since the last accepted
  // match (the peak-shape part stays independent). 0: every match's error taken as new. On the
  // large simulated run, consecutive 35-40-point matches in the fields had otherwise brought the
  // filter's sigma to 0.06 m while 0.59 m off; with 5 m, the mean error went from 0.076 to
  // 0.054 m, the tracking frames beyond 3 sigma from 2.5 % to 0.2 %, and the largest error while
  // tracking from 0.59 to 0.29 m (the small run's median from 0.0086 to 0.0077 m).
  double fmt_match_correlation_m = 5.0;
  // ... and over fmt_match_correlation_s in time, phi = e^{-ds / L - dt / T} with dt the time since
  // that match: a standing vehicle's matches, the same structure frame after frame, then still
  // hold its heading against the gyro's bias (along the path alone, ds = 0 took their structure
  // as worth nothing, and the heading drifted 3.3 deg in 15 s standing on the small run, its
  // sigma 1.0 deg). Infinite: along the path alone.
  double fmt_match_correlation_s = 5.0;
  // kFused: the ML refinement window around the FMT match (half-extents).
  double fused_window_m = 0.3;
  double fused_window_rad = 0.5 * M_PI / 180.0;
  // Integrity monitoring of kFmt / kFused matches (Rohde §IV-C); false: every match is fused
  // (Rohde Table I's "without outlier rejection").
  bool check_integrity = true;
  // The gate: FMT translation peaks (POMF) on the small simulated run
  // (tests/integration/test_fmt_matching.cpp, 20 frames): right matches 0.16..1.06, median 0.71;
  // matches searched 4 m from the truth (all wrong) 0.007..0.30, median 0.037. Tracking the whole
  // run, right matches went down to 0.138 (a stretch of frames 98-105). The two overlap, so the
  // gate only refuses what is surely wrong (about 70 % of the wrong matches) and the CUSUM test
  // does the rest. Rohde's gate was 0.015 on their grids. The drift is lowered below 0.6.
  IntegrityOptions integrity = [] {
    IntegrityOptions i;
    i.min_quality = 0.1;
    i.full_quality = 0.6;
    return i;
  }();
  // GPS fixes are fused into kFmt / kFused estimates (position updates), each once, when the
  // innovation's squared Mahalanobis distance at the fix's stated sigma is below gps_gate
  // (chi-square, 2 dof, 99.9 %: 13.8): a fix far outside its stated error (multipath) is left
  // out. A cheap receiver's error wanders slowly (multipath, the atmosphere): it is taken as a
  // first-order Gauss-Markov process with time constant gps_correlation_s, so that a fix dt after
  // the last one fused has its variance inflated by (1 + phi) / (1 - phi), phi = e^{-dt / tau}
  // (about 2 tau / dt: 1 Hz fixes over tau bring the information of one independent fix, not of
  // tau), and the update leaves the heading as it is (KalmanUpdatePositionKeepingHeading). Taken
  // as independent, the 1 Hz fixes of the large simulated run (10 m, correlated over 120 s)
  // turned kFused's heading 3.0 deg through its 27 s without structure, which then ended 8.6 m
  // off (0.44 m now; kMl's dead reckoning, without the fixes, 0.23 m). kMl takes its matches as
  // they are and dead-reckons between them.
  bool fuse_gps = true;
  double gps_gate = 13.8;
  double gps_correlation_s = 60.0;
  // The gyro's yaw-rate bias b and the wheel odometry's distance scale k are estimated from the
  // accepted matches and taken out of every prediction. b by a Kalman filter of two states, the
  // gyro's heading and b: the heading carried from match to match by the raw yaw increment less
  // b dt (the increment's noise without the model's bias term), updated with each match's
  // heading and its variance; a heading innovation beyond 4 sigma (a relocalization) starts the
  // heading again from the match. k by a scalar filter: the innovation along the track over the
  // raw distance d observes (k_true - k) d, with the variance of the prediction plus the match's.
  // They start from the motion model's yaw_rate_bias_sigma and distance_scale_sigma and let the
  // values walk by gyro_bias_walk (rad/s per sqrt s) and odometry_scale_walk (per sqrt s). A
  // scalar filter of b from the heading innovation over one frame, as k's, had taken the
  // prediction's heading variance as the innovation's noise every frame: it learned b as from
  // matches a frame apart, never from their long baseline (the large run's fmt, 15 outages of
  // 20 s: mean end error 0.84 m, max 8.9 m; 0.58 and 4.95 m with the two states). Without them the
  // Kalman estimate of kFmt / kFused lags behind the matches (on the small simulated run the
  // heading error had a mean of -0.18 deg), and every method's dead reckoning through an outage
  // drifts: on the large simulated run, ml's 27 s without structure ended 18.5 m off (1.7 m with
  // the bias alone). Weighted by their variances, a run of poor matches on the way into such an
  // outage moves the estimates little (with a fixed gain of 0.05 kFmt's few-point matches there
  // turned the bias about 0.8 deg/s off, and its outage ended 17 m off; 4.7 m with these
  // filters, 1.34 m once the FMT covariance also counted the scan's points,
  // FmtMatchOptions::points_sigma_m). false: neither.
  bool track_motion_errors = true;
  double gyro_bias_walk = 2e-4;
  double odometry_scale_walk = 1e-4;
  // kFmt / kFused: LiDAR odometry (Rohde §IV-B, gridloc/lidar_odometry.hpp) fused with the
  // wheel odometry and IMU increment into u_k by their information, a registration taken with
  // lidar_odometry_sigma_m per axis and lidar_odometry_sigma_rad (the 45 real KITTI pairs:
  // median error 0.014 m and 0.067 deg), plus the scan's structure as FmtMatchOptions counts it
  // for the map matches, lidar_odometry_points_sigma_m / N^0.75 per axis and
  // lidar_odometry_points_sigma_rad / N in heading for N weighted points (OdometryStep::points),
  // in quadrature; a rejected registration leaves the wheel increment. Without the points term,
  // frames 12 000-14 391 of the large simulated run (the fields, 15-100 points per scan) ended
  // fmt at a mean error of 0.38 m and a max of 7.1 m; with it 0.14 and 2.3 m (0.055 and 0.78 m
  // without the LiDAR odometry). A registration is fused only where it agrees with the motion it
  // replaces: its difference d from the reference increment, d^T (C_ref + C_lidar)^-1 d, must not
  // exceed lidar_odometry_gate (chi-square, 3 degrees of freedom; 16.27: p = 0.001). The reference
  // is the wheel odometry and IMU increment; where the odometry is missing (the motion model
  // extrapolates the last speed with a variance of metres per second), the speed of the last
  // increment used (fused, or the wheel odometry's) over this frame's interval instead, its
  // variance (lidar_odometry_accel_sigma * dt * age)^2 per axis for a step dt after a speed `age`
  // seconds old (no gate before a first speed). On the small simulated run 1.3 % of the
  // registrations are off by about a step (1.5-1.7 m registered for steps of 0.8 m, between walls
  // along the path); fused, they put fmt's max error at 0.71 m against 0.15 m without the
  // odometry, and with the wheel odometry missing 5 s in every 10 at 2.0 m (bench/RESULTS.md).
  // The points sigmas 0 leave their term out; the gate infinite fuses every registration.
  bool fuse_lidar_odometry = false;
  // The registrations' options: LidarOdometryOptions' defaults but the images as they were
  // before the range weighting and the Gaussian splat (range_exponent 0, splat_sigma 0). With
  // the range weighting, fmt over the whole large simulated run lost the track in its fields
  // (4.27 m max against 0.58 m; bench/RESULTS.md), although it helped on the small run and from
  // GPS in the fields; the splat is not measured in the localizer yet.
  LidarOdometryOptions lidar_odometry = [] {
    LidarOdometryOptions l;
    l.range_exponent = 0.0;
    l.splat_sigma = 0.0;
    return l;
  }();
  double lidar_odometry_sigma_m = 0.02;
  double lidar_odometry_sigma_rad = 0.1 * M_PI / 180.0;
  double lidar_odometry_points_sigma_m = 3.0;
  double lidar_odometry_points_sigma_rad = 30.0 * M_PI / 180.0;
  double lidar_odometry_gate = 16.27;
  double lidar_odometry_accel_sigma = 3.0;  // m/s^2
  MatchFaults faults;
};

struct FrameResult {
  int frame = -1;  // running count since the last Reset (0 = first processed frame)
  double stamp = 0.0;
  Pose2 pose;                                            // T_map_sensor in the plane
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();  // (x, y, yaw), m^2 / rad^2
  Pose2 prediction;                                      // the motion model's prediction
  double score = 0.0;        // posterior of the best candidate (measurement x prior)
  double measurement = 0.0;  // Guo eq. (10) of the best candidate, in [0, 1]
  double peak_ratio = 0.0;   // second distinct peak over the best
  TrackStatus status = TrackStatus::kTracking;
  std::string reason;                       // why degraded or lost; empty when tracking
  MotionStatus motion = MotionStatus::kOk;  // whether the prediction bridged missing data
  bool field_rebuilt = false;               // the submap and its likelihood field were (re)built
  int64_t candidates = 0;                   // in the window
  int64_t search_nodes = 0;  // scored: the candidates, or branch and bound's nodes at all levels
  int64_t points = 0;        // weighted points matched
  // Initialization: whether this frame ran the search, and its result.
  bool init_attempted = false;
  PoseInitResult init;
  // kFmt / kFused: the FMT match (its registration's peak is the correlation coefficient), the
  // integrity check of the final match, whether the match was refused (by the check or as
  // unusable; FrameResult::reason says why), whether it was a fault injected for testing, and
  // whether a GPS fix was fused this frame.
  FmtMatch fmt;
  IntegrityCheck integrity;
  bool match_rejected = false;
  bool fault_injected = false;
  bool gps_fused = false;
  // With fuse_lidar_odometry: the scan-to-scan registration, whether it was fused, and whether
  // it was refused as inconsistent with the reference increment (lidar_odometry_gate; then
  // lidar_odometry_gate_m2 is its squared Mahalanobis distance).
  OdometryStep lidar_odometry;
  bool lidar_odometry_fused = false;
  bool lidar_odometry_refused = false;
  double lidar_odometry_gate_m2 = 0.0;
  // Stage timings, milliseconds of wall time: weighting, submap + likelihood field (0 when the
  // cached field was used), candidate scoring (ML; for kFused its refinement), FMT matching;
  // total of the frame.
  double weight_ms = 0.0, submap_ms = 0.0, score_ms = 0.0, fmt_ms = 0.0, total_ms = 0.0;
  // Per kernel, its launches and device time in this frame (Engine::TakeKernelTimes: OpenCL
  // profiling events, or the CPU twins' wall time).
  std::vector<KernelTime> kernels;
};

// A scan weighted ahead of its frame (WeighScan), e.g. by the reading stage of the frame
// pipeline (gridloc/pipeline.hpp) on its own engine while the localizer matches the frame before.
struct WeightedScan {
  double stamp = 0.0;
  WeightedCloud cloud;
  double weight_ms = 0.0;           // wall time of the weighting
  std::vector<KernelTime> kernels;  // its kernels' times (Engine::TakeKernelTimes)
};
// Engine::WeightPoints of the scan, timed; throws what it throws.
WeightedScan WeighScan(const Engine& engine, const Scan& scan, const WeightingOptions& options);

class Localizer {
 public:
  // The engine and the manager must outlive the localizer. Throws Error(kInvalidArgument) for
  // inconsistent options (non-positive steps or ranges, min > max windows, lost_after < 1).
  Localizer(const Engine& engine, MapManager& maps, const WeightingOptions& weighting,
            MotionModel motion, const LocalizerOptions& options = {});
  ~Localizer();
  Localizer(const Localizer&) = delete;
  Localizer& operator=(const Localizer&) = delete;

  // Starts tracking from `pose` (map frame) at time `stamp` (s) with this uncertainty: sigma of
  // the position in metres and of the heading in radians (both > 0). Clears the lost state.
  void Reset(const Pose2& pose, double stamp, double sigma_xy, double sigma_yaw);

  // GPS fixes (stamps non-decreasing, finite, sigma > 0; else Error(kInvalidArgument)) that a
  // lost track relocalizes with; kept across Reset.
  void UseGps(std::vector<GpsFix> gps);
  // UseGps, then starts without a pose: frames initialize from the fixes.
  void StartFromGps(std::vector<GpsFix> gps);

  // Processes one scan (sensor frame) at scan.stamp. Throws Error(kInvalidArgument) before Reset
  // or StartFromGps, or for a stamp earlier than the previous frame's, and whatever WeightPoints
  // throws for a bad scan. A scan without weighted points or a poor match is a degraded frame, not
  // an error.
  FrameResult Process(const Scan& scan);
  // The same for a scan weighted already (with weighting options equal to this localizer's);
  // FrameResult::total_ms includes WeightedScan::weight_ms.
  FrameResult Process(const WeightedScan& scan);
  const WeightingOptions& weighting() const { return weighting_; }

  const LocalizerOptions& options() const { return options_; }
  const MotionModel& motion_model() const { return motion_; }
  // The estimated yaw-rate bias of the gyro (rad/s) and scale of the odometry's distances
  // (LocalizerOptions::track_motion_errors).
  double yaw_rate_bias() const { return yaw_rate_bias_; }
  double odometry_scale() const { return odometry_scale_; }
  TrackStatus status() const { return status_; }
  const Pose2& pose() const { return pose_; }
  const Eigen::Matrix3d& covariance() const { return covariance_; }
  // Submaps (with their likelihood fields) put in use since construction.
  int fields_built() const { return fields_built_; }
  // Of those, submaps started ahead of the vehicle (on the background worker, or in slices).
  int background_builds() const { return background_builds_; }
  // Where the next submap is built (background_submaps with kAuto resolved: kOn, kSliced, kOff).
  BackgroundSubmaps submap_building() const { return submaps_; }

 private:
  struct FieldCache;
  FrameResult ProcessFrame(const WeightedScan& scan);
  // A branch-and-bound search window: centre, half-extent (m), heading centre and half-window.
  struct SearchPrior {
    double x, y, window_m, yaw, yaw_window_rad;
  };
  bool Relocalize(const WeightedScan& scan, const SearchPrior& prior, FrameResult* r);
  FrameResult Initialize(const WeightedScan& scan, FrameResult r);
  // Takes the match's refined pose and floored covariance at `stamp`; status tracking.
  void Accept(const ScanMatchResult& m, double stamp);
  // A covariance with its variances floored (min_position_var, min_yaw_var).
  Eigen::Matrix3d Floored(Eigen::Matrix3d c) const;
  // A match's covariance, symmetrized and floored.
  Eigen::Matrix3d MatchCovariance(const ScanMatchResult& m) const;
  // The last matched (or given) pose, what dead reckoning's uncertainty is measured from.
  void SetAnchor();
  // The weighted points within sensor_range_m, merged per match_cell_m (empty when none).
  WeightedCloud MatchedPoints(const WeightedCloud& cloud) const;
  // The latest fix at or before t, or nullptr.
  const GpsFix* FixAt(double t) const;
  // kFmt / kFused: matches the cloud at the prediction, checks and fuses the match; true when it
  // was fused (pose_ and covariance_ updated), else r->reason says why.
  bool MatchSpectral(const WeightedCloud& cloud, const Pose2& prediction,
                     const Eigen::Matrix3d& predicted_cov, double stamp, FrameResult* r);
  // kFmt / kFused with fuse_lidar_odometry: registers the cloud against the previous frame's
  // and fuses the result into `inc` (the wheel increment from t0 to the cloud's stamp); true
  // when it did. FrameResult::lidar_odometry holds the step.
  bool FuseLidarOdometry(const WeightedCloud& cloud, double t0, double stamp, MotionIncrement* inc,
                         FrameResult* r);
  // kFmt / kFused: a Kalman update with the newest GPS fix not fused yet (gated).
  void FuseGps(double stamp, FrameResult* r);
  // The odometry and IMU increment from t0 to t1 with the estimated gyro bias and distance scale
  // taken out; with track_motion_errors its covariance takes the bias and scale terms from those
  // estimates' variances instead of the model's prior sigmas (which the estimates start from).
  MotionIncrement CorrectedIncrement(double t0, double t1) const;
  // The integrity monitor forgets its reference match and the last refused one (a reset, a start
  // from GPS, a relocalization).
  void ResetIntegrity();
  // FuseLidarOdometry's gate (LocalizerOptions::lidar_odometry_gate) and fusion of r's
  // registration into `inc`, the increment over the dt seconds to `stamp`, with or without its
  // wheel odometry.
  bool GateAndFuse(bool odometry, double stamp, double dt, MotionIncrement* inc,
                   FrameResult* r) const;
  // The raw increment with the covariance of its own noise: the model's without the bias and
  // scale terms, which the estimates of those errors carry (the dead reckoning, the gyro filter).
  MotionIncrement UntrackedIncrement(double t0, double t1) const;
  // Whether 3 sigma of `cov` lies within the method's largest tracking window (the adaptive
  // window's maximum, the fixed one, or FMT's largest shift and rotation).
  bool TrackingWindowCovers(const Eigen::Matrix3d& cov) const;
  // Lost: the dead reckoning's covariance (dead_reckoning_) carried over the corrected increment
  // `inc` applied at `from`, and covariance_ set to its pose block (the first lost frame starts it
  // from covariance_ and the two estimates' variances).
  void PropagateDeadReckoning(const Pose2& from, const MotionIncrement& inc);
  // The gyro bias and the distance scale from an accepted match (pose, covariance) against a
  // prediction (pose, covariance) made from the anchor (before SetAnchor moves it to the match).
  void TrackMotionErrors(const Pose2& match, const Eigen::Matrix3d& match_cov,
                         const Pose2& prediction, const Eigen::Matrix3d& predicted_cov,
                         double stamp);

  const Engine& engine_;
  MapManager& maps_;
  WeightingOptions weighting_;
  MotionModel motion_;
  LocalizerOptions options_;
  std::unique_ptr<FieldCache> field_;

  bool initialized_ = false;
  std::vector<GpsFix> gps_;
  double last_attempt_ = -INFINITY;
  // The accepted but not yet confirmed pose of the last attempt, its stamp and how many
  // consecutive attempts agreed with it.
  Pose2 anchor_pose_;
  Eigen::Matrix3d anchor_covariance_ = Eigen::Matrix3d::Zero();
  double anchor_stamp_ = 0.0;
  int candidate_count_ = 0;
  Pose2 candidate_;
  double candidate_stamp_ = 0.0;
  Pose2 pose_;
  Eigen::Matrix3d covariance_ = Eigen::Matrix3d::Zero();
  double stamp_ = 0.0;
  int frame_ = 0;
  int consecutive_degraded_ = 0;
  TrackStatus status_ = TrackStatus::kTracking;
  int fields_built_ = 0;
  int background_builds_ = 0;
  BackgroundSubmaps submaps_ = BackgroundSubmaps::kOn;
  bool bnb_tracking_ = false;  // kMl with TrackingSearch::kBranchAndBound
  int pyramid_depth() const { return bnb_tracking_ ? options_.search_depth : 0; }
  IntegrityMonitor integrity_;
  // The last map match the integrity monitor refused (a CUSUM alarm), until one is accepted or the
  // track is reset: while lost, a match that agrees with it re-anchors the monitor on it.
  struct RefusedMatch {
    bool valid = false;
    Pose2 pose;
    double stamp = 0.0;
  } refused_match_;
  // While lost: the covariance of (x, y, yaw, gyro bias, distance scale) errors of the dead
  // reckoning, the two motion errors as states of their own, so that a bias error turns the
  // heading linearly and the position along the path as driven (PropagateDeadReckoning).
  Eigen::Matrix<double, 5, 5> dead_reckoning_ = Eigen::Matrix<double, 5, 5>::Zero();
  bool dead_reckoning_active_ = false;  // false from every SetAnchor on
  double last_gps_fused_ = -INFINITY;   // the last fix considered (fused or gated out)
  double last_gps_update_ = -INFINITY;  // the last fix fused (FuseGps: its correlation)
  // The gyro's heading (rad) and yaw-rate bias (rad/s), and their covariance (TrackMotionErrors);
  // the bias's variance starts from the motion model's at construction.
  double gyro_heading_ = 0.0;
  bool gyro_heading_valid_ = false;  // false until a match, and from every Reset on
  double yaw_rate_bias_ = 0.0;
  Eigen::Matrix2d gyro_cov_ = Eigen::Matrix2d::Zero();
  double odometry_scale_ = 1.0;
  double odometry_scale_var_ = 0.0;   // set from the motion model at construction
  double motion_errors_stamp_ = NAN;  // the stamp of the last match they took
  std::unique_ptr<LidarOdometry> lidar_odometry_;
  double lidar_stamp_ = -INFINITY;  // the stamp of its last scan
  // The forward speed of the last increment fused or taken from the wheel odometry (m/s), and
  // its stamp: the reference of the gate where the odometry is missing.
  double lidar_speed_ = 0.0;
  double lidar_speed_stamp_ = -INFINITY;
  std::mt19937_64 fault_rng_;
};

}  // namespace gridloc
