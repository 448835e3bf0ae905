// Rohde's pipeline (FMT map matching, CUSUM integrity, Kalman fusion) and the fused method on the
// small simulated run (30 % of the parked cars changed since mapping), started from GPS alone:
// the accuracy targets of the spectral issue, the integrity monitor against injected faults, GPS
// fixes whose errors are correlated through an outage of the matches, the first match after an
// outage and a lost track's re-anchored integrity monitor (with the noise the run states), and
// LiDAR odometry gated against the wheel odometry.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>

#include "gridloc/error.hpp"
#include "gridloc/localizer.hpp"
#include "gridloc/localizer_presets.hpp"
#include "gridloc/map_manager.hpp"
#include "gridloc/map_store.hpp"
#include "tests/support/sim_run.hpp"

namespace gridloc {
namespace {

constexpr double kDeg = M_PI / 180.0;

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

struct SpectralSummary {
  std::vector<double> err_m, err_deg;
  int initializing = 0, lost = 0, tracking_far = 0;
  int good = 0, good_rejected = 0, injected = 0, injected_rejected = 0;
  // The largest jump of the estimate between frames beyond the true motion (m).
  double max_jump_m = 0.0;
};

SpectralSummary TrackSmallRun(LocalizerMethod method, const MatchFaults& faults,
                              const char* label) {
  testing::SimRun& run = testing::SimulatedRun("small", 1, true);
  const Dataset& ds = *run.localization;
  const Engine engine(EngineOptions{"cpu", "", ""});
  MapManager maps(MapStore::Open(run.dir + "/map"));
  LocalizerOptions o;
  o.method = method;
  o.faults = faults;
  Localizer loc(engine, maps, ds.DefaultWeighting(), MotionModel(ds.odometry(), ds.imu()), o);
  loc.StartFromGps(ds.gps());
  SpectralSummary s;
  bool have_previous = false;
  Pose2 previous;
  for (int k = 0; k < ds.size(); ++k) {
    Scan scan = ds.ReadScan(k);
    scan.stamp = ds.stamp(k);
    const FrameResult f = loc.Process(scan);
    if (f.status == TrackStatus::kInitializing) {
      ++s.initializing;
      continue;
    }
    const Pose2& t = run.truth[k];
    s.err_m.push_back(std::hypot(f.pose.x - t.x, f.pose.y - t.y));
    s.err_deg.push_back(std::fabs(WrapAngle(f.pose.yaw - t.yaw)) / kDeg);
    s.lost += f.status == TrackStatus::kLost;
    s.tracking_far += f.status == TrackStatus::kTracking && s.err_m.back() > 1.0;
    if (f.fmt.points > 0) {  // a map match was made
      (f.fault_injected ? s.injected : s.good) += 1;
      (f.fault_injected ? s.injected_rejected : s.good_rejected) += f.match_rejected;
      if (f.match_rejected && !f.fault_injected)
        std::printf("%s frame %d: good match refused: %s\n", label, k, f.reason.c_str());
    }
    if (have_previous) {
      const Pose2& t0 = run.truth[k - 1];
      s.max_jump_m = std::max(s.max_jump_m, std::hypot((f.pose.x - previous.x) - (t.x - t0.x),
                                                       (f.pose.y - previous.y) - (t.y - t0.y)));
    }
    previous = f.pose;
    have_previous = true;
  }
  std::printf(
      "%s: %zu frames with a pose (%d initializing, %d lost): translation median %.4f m, max "
      "%.3f m; heading median %.4f deg; good matches %d (%d refused), injected %d (%d refused); "
      "largest jump %.3f m\n",
      label, s.err_m.size(), s.initializing, s.lost, Median(s.err_m),
      *std::max_element(s.err_m.begin(), s.err_m.end()), Median(s.err_deg), s.good, s.good_rejected,
      s.injected, s.injected_rejected, s.max_jump_m);
  return s;
}

// Rohde Table I on a run with map changes: median translation 0.12 m, heading 0.03 deg; the
// issue's targets 0.08 m and 0.05 deg.
TEST(FmtTracking, SmallRunFromGpsMeetsTheAccuracyTargets) {
  const SpectralSummary s = TrackSmallRun(LocalizerMethod::kFmt, {}, "fmt");
  EXPECT_LE(s.initializing, 20);
  EXPECT_EQ(s.lost, 0);
  EXPECT_EQ(s.tracking_far, 0);
  EXPECT_LE(Median(s.err_m), 0.08);
  EXPECT_LE(Median(s.err_deg), 0.05);
  EXPECT_LE(s.good_rejected, s.good / 100) << "false rejections of good matches";
}

// 10 % of the matches replaced by poses 0.5-5 m off: at least 99 % of them refused, at most 1 %
// of the good ones, and the fused estimate never jumps more than 0.3 m.
TEST(FusedTracking, RefusesInjectedFaultsAndNeverJumps) {
  MatchFaults faults;
  faults.rate = 0.1;
  faults.seed = 5;
  const SpectralSummary s = TrackSmallRun(LocalizerMethod::kFused, faults, "fused+faults");
  ASSERT_GT(s.injected, 30);
  EXPECT_GE(s.injected_rejected * 100, s.injected * 99);
  EXPECT_LE(s.good_rejected * 100, s.good);
  EXPECT_LE(s.max_jump_m, 0.3);
  EXPECT_EQ(s.lost, 0);
  EXPECT_LE(Median(s.err_m), 0.03);
  EXPECT_LE(Median(s.err_deg), 0.05);
}

// A cheap receiver's error wanders slowly: here it is a constant 8.5 m, the worst case of that, on
// 1 Hz fixes stating 10 m. Through an outage of the matches (scans without a point) the dead
// reckoning is pulled towards the fixes by what they are worth together, about one fix per 2
// gps_correlation_s, not by each as if its error were new, and its reported covariance covers
// its error: after the run's first third matched (the gyro bias and distance scale tracked)
// the fixes leave it where the odometry puts it; dead-reckoned from the start, they bound it.
TEST(FmtTracking, CorrelatedGpsErrorsDoNotPullTheDeadReckoning) {
  testing::SimRun& run = testing::SimulatedRun("small", 1, true);
  const Dataset& ds = *run.localization;
  const Engine engine(EngineOptions{"cpu", "", ""});
  MapManager maps(MapStore::Open(run.dir + "/map"));
  const int n = ds.size();
  std::vector<GpsFix> fixes;
  for (int k = 0; k < n; ++k)
    if (fixes.empty() || ds.stamp(k) - fixes.back().stamp >= 1.0)
      fixes.push_back({ds.stamp(k), run.truth[k].x + 6.0, run.truth[k].y - 6.0, 10.0});
  ASSERT_GT(fixes.size(), 30u);
  struct End {
    double err_m, sigma_m;  // at the last frame; sigma along the covariance's major axis
  };
  // Frames 0 .. matched - 1 with their scans, the rest without a point.
  const auto outage = [&](int matched, bool fuse_gps, double correlation_s) {
    LocalizerOptions o;
    o.method = LocalizerMethod::kFmt;
    o.relocalize_when_lost = false;
    o.fuse_gps = fuse_gps;
    o.gps_correlation_s = correlation_s;
    Localizer loc(engine, maps, ds.DefaultWeighting(), MotionModel(ds.odometry(), ds.imu()), o);
    loc.Reset(run.truth[0], ds.stamp(0), 0.05, 0.1 * kDeg);
    loc.UseGps(fixes);
    FrameResult f;
    for (int k = 0; k < n; ++k) {
      f = testing::ProcessFrame(loc, ds, k, k < matched);
      if (k < matched) {
        EXPECT_EQ(f.status, TrackStatus::kTracking) << "frame " << k;
      } else {
        EXPECT_NE(f.status, TrackStatus::kTracking) << "frame " << k;
      }
    }
    const Pose2& t = run.truth[n - 1];
    const End e{
        std::hypot(f.pose.x - t.x, f.pose.y - t.y),
        std::sqrt(Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(f.covariance.topLeftCorner<2, 2>())
                      .eigenvalues()
                      .maxCoeff())};
    std::printf(
        "%d frames matched, then %.1f s without; fuse_gps %d, gps_correlation_s %g: final error "
        "%.3f m, reported sigma %.3f m\n",
        matched, ds.stamp(n - 1) - ds.stamp(std::max(matched - 1, 0)), fuse_gps, correlation_s,
        e.err_m, e.sigma_m);
    return e;
  };
  const double kIndependent = 1e-3;  // phi ~ 0: every fix taken as new
  {
    SCOPED_TRACE("tracked, then lost");
    const End alone = outage(n / 3, false, 60.0), correlated = outage(n / 3, true, 60.0),
              independent = outage(n / 3, true, kIndependent);
    EXPECT_LT(correlated.err_m, alone.err_m + 0.1);
    EXPECT_LT(correlated.err_m, 3.0 * correlated.sigma_m);
    EXPECT_GT(independent.err_m, alone.err_m + 0.5)
        << "the fixes pull an estimate that trusts them";
  }
  {
    SCOPED_TRACE("dead-reckoned from the start");
    const End alone = outage(0, false, 60.0), correlated = outage(0, true, 60.0);
    EXPECT_LT(alone.err_m, 3.0 * alone.sigma_m) << "the bias error's heading grows linearly";
    EXPECT_LT(correlated.err_m, 0.5 * alone.err_m) << "the fixes bound the dead reckoning";
    EXPECT_LT(correlated.err_m, 3.0 * correlated.sigma_m);
  }
}

// A standing vehicle (odometry standing still, a gyro reading only its bias of 0.4 deg/s) sees
// the same scan frame after frame. No path is driven, so the matches' structure term decorrelates
// only over fmt_match_correlation_s: the estimate keeps near the single match's error, within
// its reported covariance, and the heading holds against the bias, which the matches teach the
// gyro filter (along the path alone, the heading drifted 3.3 deg in these 15 s).
TEST(FmtTracking, AStandingVehicleKeepsItsPoseAndLearnsTheGyroBias) {
  testing::SimRun& run = testing::SimulatedRun("small", 1, true);
  const Dataset& ds = *run.localization;
  const Engine engine(EngineOptions{"cpu", "", ""});
  MapManager maps(MapStore::Open(run.dir + "/map"));
  const int k0 = ds.size() / 2, frames = 150;
  const double t0 = ds.stamp(k0), bias = 0.4 * kDeg;
  std::vector<OdometrySample> odometry;
  std::vector<ImuSample> imu;
  for (int j = 0; j <= 100 * (frames / 10 + 1); ++j) {
    odometry.push_back({t0 + 0.01 * j, 123.0, 0.0});
    imu.push_back({t0 + 0.01 * j, bias});
  }
  LocalizerOptions o;
  o.method = LocalizerMethod::kFmt;
  o.fuse_gps = false;
  Localizer loc(engine, maps, ds.DefaultWeighting(), MotionModel(odometry, imu), o);
  const Pose2& truth = run.truth[k0];
  loc.Reset(truth, t0, 0.05, 0.1 * kDeg);
  Scan scan = ds.ReadScan(k0);
  double first_sigma = 0.0;
  FrameResult f;
  for (int j = 0; j < frames; ++j) {
    scan.stamp = t0 + 0.1 * (j + 1);
    f = loc.Process(scan);
    ASSERT_EQ(f.status, TrackStatus::kTracking) << "frame " << j << ": " << f.reason;
    if (j == 0) first_sigma = std::sqrt(f.covariance(0, 0) + f.covariance(1, 1));
  }
  const double err = std::hypot(f.pose.x - truth.x, f.pose.y - truth.y);
  const double yaw_err = std::fabs(WrapAngle(f.pose.yaw - truth.yaw));
  const double sigma = std::sqrt(f.covariance(0, 0) + f.covariance(1, 1));
  std::printf(
      "standing %d frames: error %.4f m (sigma %.4f m, first match %.4f m), heading %.4f deg "
      "(sigma %.4f deg); gyro bias %.4f deg/s, estimated %.4f deg/s\n",
      frames, err, sigma, first_sigma, yaw_err / kDeg, std::sqrt(f.covariance(2, 2)) / kDeg,
      bias / kDeg, loc.yaw_rate_bias() / kDeg);
  EXPECT_LT(err, 0.05);
  EXPECT_LT(yaw_err, 0.1 * kDeg);
  EXPECT_LT(err, 3.0 * sigma);
  EXPECT_LT(std::fabs(WrapAngle(f.pose.yaw - truth.yaw)), 3.0 * std::sqrt(f.covariance(2, 2)));
  EXPECT_NEAR(loc.yaw_rate_bias(), bias, 0.35 * bias) << "most of the bias learned";
}

// An fmt localizer on `ds` with `o` and the noise the run states (`localize --stated-noise on`),
// without GPS fixes or relocalization.
std::unique_ptr<Localizer> StatedNoiseFmt(const Engine& engine, MapManager& maps, const Dataset& ds,
                                          LocalizerOptions o) {
  o.method = LocalizerMethod::kFmt;
  o.fuse_gps = false;
  o.relocalize_when_lost = false;
  MotionModelOptions m;
  UseStatedNoise(ds, &m, &o);
  return std::make_unique<Localizer>(engine, maps, ds.DefaultWeighting(),
                                     MotionModel(ds.odometry(), ds.imu(), m), o);
}

// The first map match after an outage of 15 s is checked against the last one before it, over
// the odometry between them with the estimated gyro bias and distance scale taken out. With the
// noise the log states (`localize --stated-noise on`) that increment is trusted to a few
// centimetres, so the bias must come out along the path, not only out of the total yaw change:
// taken out after the integration it left the increment metres to the side (0.5 b T D), the
// integrity check refused every match after the outage, and the track stayed lost (on the large
// run 156-190 frames after each of its outages, until a relocalization).
TEST(FmtTracking, TheFirstMatchAfterAnOutageIsAccepted) {
  testing::SimRun& run = testing::SimulatedRun("small", 1, true);
  const Dataset& ds = *run.localization;
  const Engine engine(EngineOptions{"cpu", "", ""});
  MapManager maps(MapStore::Open(run.dir + "/map"));
  const int from = 200, to = 350;  // the outage: frames from .. to - 1
  ASSERT_GT(ds.size(), to + 10);
  const std::unique_ptr<Localizer> fmt = StatedNoiseFmt(engine, maps, ds, LocalizerOptionsFor(ds));
  Localizer& loc = *fmt;
  loc.Reset(run.truth[0], ds.stamp(0), 0.05, 0.1 * kDeg);
  FrameResult f;
  for (int k = 0; k < to; ++k) f = testing::ProcessFrame(loc, ds, k, k < from);
  ASSERT_EQ(f.status, TrackStatus::kLost);
  f = testing::ProcessFrame(loc, ds, to, true);
  const Pose2& t = run.truth[to];
  const double err = std::hypot(f.pose.x - t.x, f.pose.y - t.y);
  std::printf(
      "after %.1f s without matches: %s (%s), integrity residual %.3f m, %.3f deg; error %.3f m; "
      "gyro bias %.3f deg/s\n",
      ds.stamp(to) - ds.stamp(from - 1), TrackStatusName(f.status), f.reason.c_str(),
      f.integrity.residual_m, f.integrity.residual_rad / kDeg, err, loc.yaw_rate_bias() / kDeg);
  EXPECT_EQ(f.status, TrackStatus::kTracking) << f.reason;
  EXPECT_LT(f.integrity.residual_m, 0.3);
  EXPECT_LT(err, 0.1);
}

// The integrity monitor's reference is a match 0.4 m off (the scan shifted by 0.4 m, the first
// match after a reset whose pose the match hardly moves): every right match after it is refused
// against it, and the track is lost after lost_after frames. Lost, a match that agrees with the
// previous refused one re-anchors the monitor on that one, and the track resumes. (Without it,
// on the large run with the stated noise, `fused` was lost for 500 frames behind one wrong
// match, 3.8 m off at the end.)
TEST(FmtTracking, ALostTrackReanchorsOnTwoAgreeingMatches) {
  testing::SimRun& run = testing::SimulatedRun("small", 1, true);
  const Dataset& ds = *run.localization;
  const Engine engine(EngineOptions{"cpu", "", ""});
  MapManager maps(MapStore::Open(run.dir + "/map"));
  const int wrong = 199;
  LocalizerOptions o = LocalizerOptionsFor(ds);
  o.lost_after = 4;  // (the odometry's sigma since the wrong match grows: sooner than 10 frames)
  const std::unique_ptr<Localizer> fmt = StatedNoiseFmt(engine, maps, ds, o);
  Localizer& loc = *fmt;
  loc.Reset(run.truth[wrong - 1], ds.stamp(wrong - 1), 0.02, 0.01 * kDeg);
  Scan shifted = ds.ReadScan(wrong);
  shifted.stamp = ds.stamp(wrong);
  for (PointXYZI& p : shifted.points) p.y += 0.4f;
  FrameResult f = loc.Process(shifted);
  ASSERT_EQ(f.integrity.verdict, IntegrityVerdict::kFirst) << f.reason;
  int refused = 0, resumed = -1;
  for (int k = wrong + 1; k < wrong + 2 * o.lost_after && resumed < 0; ++k) {
    f = testing::ProcessFrame(loc, ds, k, true);
    refused += f.match_rejected;
    if (f.status == TrackStatus::kTracking) resumed = k;
    const Pose2& t = run.truth[k];
    std::printf("frame %d: %s %s (residual %.3f m%s), %.3f m off\n", k, TrackStatusName(f.status),
                f.reason.c_str(), f.integrity.residual_m,
                f.integrity.reanchored ? ", re-anchored" : "",
                std::hypot(f.pose.x - t.x, f.pose.y - t.y));
  }
  ASSERT_GE(resumed, 0) << "still lost";
  EXPECT_TRUE(f.integrity.reanchored);
  EXPECT_GE(refused, o.lost_after) << "lost before it resumed";
  for (int k = resumed + 1; k <= resumed + 10; ++k) {
    f = testing::ProcessFrame(loc, ds, k, true);
    EXPECT_EQ(f.status, TrackStatus::kTracking) << "frame " << k << ": " << f.reason;
  }
  const Pose2& t = run.truth[resumed + 10];
  EXPECT_LT(std::hypot(f.pose.x - t.x, f.pose.y - t.y), 0.05);
}

TEST(FmtTracking, RefusesBadCorrelationLengths) {
  testing::SimRun& run = testing::SimulatedRun("small", 1, true);
  const Dataset& ds = *run.localization;
  const Engine engine(EngineOptions{"cpu", "", ""});
  MapManager maps(MapStore::Open(run.dir + "/map"));
  const auto make = [&](const LocalizerOptions& o) {
    Localizer(engine, maps, ds.DefaultWeighting(), MotionModel(ds.odometry(), ds.imu()), o);
  };
  for (double bad : {0.0, -1.0, double{INFINITY}, double{NAN}}) {
    LocalizerOptions o;
    o.gps_correlation_s = bad;
    EXPECT_THROW(make(o), Error) << "gps_correlation_s " << bad;
    if (bad == 0.0) continue;  // fmt_match_correlation_m 0: independent matches
    o = LocalizerOptions{};
    o.fmt_match_correlation_m = bad;
    EXPECT_THROW(make(o), Error) << "fmt_match_correlation_m " << bad;
  }
  for (double bad : {0.0, -1.0, double{NAN}}) {
    LocalizerOptions o;
    o.fmt_match_correlation_s = bad;
    EXPECT_THROW(make(o), Error) << "fmt_match_correlation_s " << bad;
  }
  LocalizerOptions independent;
  independent.fmt_match_correlation_m = 0.0;
  EXPECT_NO_THROW(make(independent));
  LocalizerOptions along_the_path_only;
  along_the_path_only.fmt_match_correlation_s = INFINITY;
  EXPECT_NO_THROW(make(along_the_path_only));
  for (double bad : {0.0, -1.0, double{NAN}}) {
    LocalizerOptions o;
    o.lidar_odometry_gate = bad;
    EXPECT_THROW(make(o), Error) << "lidar_odometry_gate " << bad;
    o = LocalizerOptions{};
    o.lidar_odometry_accel_sigma = bad;
    EXPECT_THROW(make(o), Error) << "lidar_odometry_accel_sigma " << bad;
    if (bad == 0.0) continue;  // no points term
    o = LocalizerOptions{};
    o.lidar_odometry_points_sigma_m = bad;
    EXPECT_THROW(make(o), Error) << "lidar_odometry_points_sigma_m " << bad;
  }
  LocalizerOptions ungated;
  ungated.lidar_odometry_gate = INFINITY;
  EXPECT_NO_THROW(make(ungated));
  // The LiDAR odometry's own options, at construction where it is fused (not at its first frame).
  LocalizerOptions exponent;
  exponent.method = LocalizerMethod::kFmt;
  exponent.lidar_odometry.range_exponent = 5.0;
  EXPECT_NO_THROW(make(exponent)) << "not fused";
  exponent.fuse_lidar_odometry = true;
  EXPECT_THROW(make(exponent), Error) << "range_exponent 5";
}

// LiDAR odometry fused with the wheel odometry, which is missing 5 s of every 10 s (the motion
// model extrapolates the last speed). On this run a few scan-to-scan registrations are about a
// step off (between walls along the path); fused where the odometry was missing, they put the
// estimate 2.0 m off. The gate fuses only registrations that agree with the wheel
// increment, or without it with the last speed: none that is fused is 0.3 m off, those a step
// off are refused, and the estimate stays within 0.3 m of the truth.
TEST(FmtTracking, LidarOdometryIsFusedOnlyWhereItAgreesWithTheMotion) {
  testing::SimRun& run = testing::SimulatedRun("small", 1, true);
  const Dataset& ds = *run.localization;
  const Engine engine(EngineOptions{"cpu", "", ""});
  MapManager maps(MapStore::Open(run.dir + "/map"));
  std::vector<OdometrySample> odometry;
  for (const OdometrySample& o : ds.odometry())
    if (o.stamp < 10.0 || std::fmod(o.stamp, 10.0) >= 5.0) odometry.push_back(o);
  LocalizerOptions o;
  o.method = LocalizerMethod::kFmt;
  o.fuse_lidar_odometry = true;
  // The registrations of unweighted images: 8 of them are a step off on this run (with the
  // range weighting none is: LidarOdometry.SmallRunStepsAreNeitherShortNorAStepOff), which the
  // gate must refuse.
  o.lidar_odometry.range_exponent = 0.0;
  Localizer loc(engine, maps, ds.DefaultWeighting(), MotionModel(odometry, ds.imu()), o);
  loc.StartFromGps(ds.gps());
  int fused = 0, refused = 0, refused_off = 0, lost = 0;
  double max_err = 0.0, worst_fused = 0.0;
  for (int k = 0; k < ds.size(); ++k) {
    const FrameResult f = testing::ProcessFrame(loc, ds, k, true);
    if (f.status == TrackStatus::kInitializing) continue;
    lost += f.status == TrackStatus::kLost;
    max_err = std::max(max_err, std::hypot(f.pose.x - run.truth[k].x, f.pose.y - run.truth[k].y));
    if (k == 0 || f.lidar_odometry.first || f.lidar_odometry.degraded) continue;
    const Pose2 truth = RelativePlanar(run.truth[k - 1], run.truth[k]);
    const Pose2& step = f.lidar_odometry.increment;
    const double off = std::hypot(step.x - truth.x, step.y - truth.y);
    if (f.lidar_odometry_fused) {
      ++fused;
      worst_fused = std::max(worst_fused, off);
    }
    if (f.lidar_odometry_refused) {
      ++refused;
      refused_off += off > 0.3;
    }
  }
  std::printf(
      "fmt + lidar odometry, wheel odometry missing 5 s of every 10 s: %d registrations fused "
      "(worst %.3f m off), %d refused (%d of them over 0.3 m off); estimate at most %.3f m off, "
      "%d frames lost\n",
      fused, worst_fused, refused, refused_off, max_err, lost);
  EXPECT_GE(fused, ds.size() * 9 / 10);
  EXPECT_LT(worst_fused, 0.3);
  EXPECT_GE(refused_off, 3) << "the registrations a step off";
  EXPECT_LE(max_err, 0.3);
  EXPECT_EQ(lost, 0);
}

// The scan-to-scan registrations of the small run (600 steps of 0.1 s at up to 8 m/s, between
// walls and parked cars) against the truth's increments: with LidarOdometryOptions' defaults (the
// range weighting, range_exponent 1, and the Gaussian splat, splat_sigma 0.7 px) none is a step
// off, the steps along the path are not shortened and the turns not shortened either; with the
// images as they were (unweighted, bilinear) the images' fading with the distance from the
// sensor pulled the steps towards no motion, and the bilinear splat's axis-aligned spectrum the
// turns towards no turn.
TEST(LidarOdometry, SmallRunStepsAreNeitherShortNorAStepOff) {
  testing::SimRun& run = testing::SimulatedRun("small", 1, false);
  const Dataset& ds = *run.localization;
  const Engine engine(EngineOptions{"cpu", "", ""});
  const WeightingOptions weighting = ds.DefaultWeighting();
  std::vector<WeightedCloud> clouds;
  for (int k = 0; k < ds.size(); ++k)
    clouds.push_back(engine.WeightPoints(ds.ReadScan(k), weighting));
  struct Steps {
    int off = 0;  // registrations more than 0.3 m off
    double mean_along = 0.0, std_along = 0.0, std_across = 0.0;  // the others (m)
    double turn_slope = 0.0;  // least-squares slope of the heading error over the true turn
  };
  const auto steps = [&](const LidarOdometryOptions& o) {
    LidarOdometry odo(engine, weighting, o);
    std::vector<double> along, across, turn, turn_err;
    Steps r;
    for (int k = 0; k < ds.size(); ++k) {
      const OdometryStep s = odo.Process(clouds[k], ds.stamp(k));
      if (s.first) continue;
      const Pose2 truth = RelativePlanar(run.truth[k - 1], run.truth[k]);
      const double ex = s.registered.x - truth.x, ey = s.registered.y - truth.y;
      const double eyaw = std::remainder(s.registered.yaw - truth.yaw, 2.0 * M_PI);
      if (std::hypot(ex, ey) > 0.3 || std::fabs(eyaw) > 0.5 * kDeg) {
        r.off += std::hypot(ex, ey) > 0.3;
        continue;
      }
      // Along and across the true step (the vehicle moves along the sensor's x).
      along.push_back(ex);
      across.push_back(ey);
      turn.push_back(truth.yaw);
      turn_err.push_back(eyaw);
    }
    const double n = static_cast<double>(along.size());
    double sa = 0.0, saa = 0.0, scc = 0.0, st = 0.0, se = 0.0;
    for (size_t i = 0; i < along.size(); ++i) {
      sa += along[i];
      saa += along[i] * along[i];
      scc += across[i] * across[i];
      st += turn[i];
      se += turn_err[i];
    }
    double stt = 0.0, ste = 0.0;
    for (size_t i = 0; i < turn.size(); ++i) {
      stt += (turn[i] - st / n) * (turn[i] - st / n);
      ste += (turn[i] - st / n) * (turn_err[i] - se / n);
    }
    r.mean_along = sa / n;
    r.std_along = std::sqrt(std::max(0.0, saa / n - r.mean_along * r.mean_along));
    r.std_across = std::sqrt(scc / n);
    r.turn_slope = ste / stt;
    std::printf(
        "lidar odometry, range exponent %.1f, splat %.1f px: %d registrations over 0.3 m off; the "
        "others along the path %+.4f m mean, %.4f m std, across %.4f m rms; turns %+.2f %% off\n",
        o.range_exponent, o.splat_sigma, r.off, r.mean_along, r.std_along, r.std_across,
        100.0 * r.turn_slope);
    return r;
  };
  // Measured: 0 off, +0.0032 / 0.015 m along, across ~0.006 m, turns 0.0 % off; unweighted and
  // bilinear 9 off (one of them turned by 180 deg), -0.0148 / 0.028 m along, 0.013 m across,
  // turns 1.2 % short.
  const Steps now = steps(LidarOdometryOptions{});
  EXPECT_EQ(now.off, 0);
  EXPECT_LT(std::fabs(now.mean_along), 0.008);
  EXPECT_LT(now.std_along, 0.02);
  EXPECT_LT(now.std_across, 0.009);
  EXPECT_LT(std::fabs(now.turn_slope), 0.004);
  LidarOdometryOptions before;
  before.range_exponent = 0.0;
  before.splat_sigma = 0.0;
  const Steps then = steps(before);
  EXPECT_GE(then.off, 4) << "the unweighted images' registrations a step off";
  EXPECT_LT(then.mean_along, -0.01) << "and short";
  EXPECT_LT(then.turn_slope, -0.008) << "and short in turns";
}

}  // namespace
}  // namespace gridloc
