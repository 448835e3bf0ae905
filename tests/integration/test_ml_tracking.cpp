// ML tracking (Guo §IV-B) on the tiny simulated run against the map of its mapping run: dead
// reckoning drifts as the simulated sensor errors predict, tracking from a perturbed true pose
// stays within centimetres, and a wrong initial pose is not reported as tracking.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <numeric>
#include <random>

#include "gridloc/error.hpp"
#include "gridloc/localizer.hpp"
#include "gridloc/localizer_presets.hpp"
#include "gridloc/map_builder.hpp"
#include "gridloc/map_manager.hpp"
#include "gridloc/map_store.hpp"
#include "gridloc/motion_model.hpp"
#include "gridloc/simulator.hpp"
#include "host/backend.hpp"
#include "tests/support/inputs.hpp"
#include "tests/support/sim_run.hpp"

namespace gridloc {
namespace {

constexpr double kDeg = M_PI / 180.0;

using testing::SimRun;

SimRun& TinyRun(bool with_map) { return testing::SimulatedRun("tiny", 4, with_map); }

MotionModel ModelOf(const Dataset& ds) { return MotionModel(ds.odometry(), ds.imu()); }

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

TEST(MotionModelSim, DeadReckoningDriftsAsTheSensorErrorsPredict) {
  const SimRun& run = TinyRun(false);
  const Dataset& ds = *run.localization;
  const MotionModel model = ModelOf(ds);
  const int n = ds.size();
  ASSERT_GT(n, 50);
  Pose2 dr = run.truth[0];
  int degraded = 0;
  for (int k = 1; k < n; ++k) {
    const MotionIncrement inc = model.Increment(ds.stamp(k - 1), ds.stamp(k));
    degraded += inc.status != MotionStatus::kOk;
    dr = ComposePose(dr, inc);
  }
  EXPECT_EQ(degraded, 0) << "the simulated streams cover the run";
  // What the configured errors alone predict: the true increments scaled by the odometry scale
  // and turned by the heading error the gyro bias accumulates.
  const double scale = run.summary.localization.odometry_scale;
  const double bias = run.summary.localization.imu_bias_deg_s * kDeg;
  Eigen::Vector2d expected(run.truth[0].x, run.truth[0].y);
  double length = 0.0;
  for (int k = 1; k < n; ++k) {
    const Eigen::Vector2d d(run.truth[k].x - run.truth[k - 1].x,
                            run.truth[k].y - run.truth[k - 1].y);
    const double e = bias * (0.5 * (ds.stamp(k) + ds.stamp(k - 1)) - ds.stamp(0));
    expected += scale * (Eigen::Rotation2Dd(e) * d);
    length += d.norm();
  }
  const Eigen::Vector2d end(run.truth[n - 1].x, run.truth[n - 1].y), got(dr.x, dr.y);
  const double drift = (got - end).norm(), predicted = (expected - end).norm();
  const double yaw_err = WrapAngle(dr.yaw - run.truth[n - 1].yaw);
  const double yaw_pred = bias * (ds.stamp(n - 1) - ds.stamp(0));
  std::printf(
      "dead reckoning over %.1f m, %.1f s (odometry scale %.5f, gyro bias %.3f deg/s): endpoint "
      "drift %.3f m (predicted by the errors %.3f m, %.3f m apart), yaw error %.3f deg "
      "(predicted %.3f deg)\n",
      length, ds.stamp(n - 1) - ds.stamp(0), scale, bias / kDeg, drift, predicted,
      (got - expected).norm(), yaw_err / kDeg, yaw_pred / kDeg);
  ASSERT_GT(length, 40.0);
  EXPECT_GT(drift, 0.2) << "the simulated errors are visible";
  EXPECT_LT((got - expected).norm(), 0.15 * predicted + 0.1);
  EXPECT_NEAR(yaw_err, yaw_pred, 0.3 * kDeg) << "the gyro bias accounts for the yaw drift";
}

struct TrackSummary {
  std::vector<double> err_m, err_deg;
  int initializing = 0, tracking = 0, degraded = 0, lost = 0;
  int tracking_far = 0;  // tracking with a translation error > 1 m
  std::vector<double> weight_ms, submap_ms, score_ms, total_ms;
  int fields = 0;
  int fields_ahead = 0;  // of `fields`, those started ahead (on the worker or in slices)
  BackgroundSubmaps building = BackgroundSubmaps::kAuto;
  double min_measurement = 1.0;      // over the frames that were matched
  std::vector<double> sigma_xy_m;    // reported sqrt(max(var x, var y)) of the matched frames
  std::vector<double> lon_m, lat_m;  // |longitudinal|, |lateral| error of the frames with a pose
  std::vector<double> init_ms;       // initialization attempts
  std::vector<double> search_share;  // nodes scored over the window's candidates, matched frames
  // The frames whose error exceeds 3 reported sigmas (matched frames).
  int outside_3_sigma = 0;
};

double Mean(const std::vector<double>& v) {
  return v.empty() ? 0.0 : std::accumulate(v.begin(), v.end(), 0.0) / v.size();
}

// Tracks the whole localization run, from `start` (Reset) or, with from_gps, from the run's GPS.
TrackSummary Track(const SimRun& run, const Pose2& start, double sigma_xy, double sigma_yaw,
                   const char* label, const LocalizerOptions& options = {}, bool from_gps = false) {
  const Dataset& ds = *run.localization;
  // The CPU backend: on the two-core test machines it scores faster than PoCL, and the parity
  // tests already hold the two backends to the same best index.
  const Engine engine(EngineOptions{"cpu", "", ""});
  MapManager maps(MapStore::Open(run.dir + "/map"));
  Localizer loc(engine, maps, ds.DefaultWeighting(), ModelOf(ds), options);
  if (from_gps)
    loc.StartFromGps(ds.gps());
  else
    loc.Reset(start, ds.stamp(0), sigma_xy, sigma_yaw);
  TrackSummary s;
  TrackStatus previous = TrackStatus::kTracking;
  for (int k = 0; k < ds.size(); ++k) {
    Scan scan = ds.ReadScan(k);
    scan.stamp = ds.stamp(k);
    const FrameResult f = loc.Process(scan);
    if (f.init_attempted) s.init_ms.push_back(f.total_ms);
    if (f.status == TrackStatus::kInitializing) {
      ++s.initializing;
      if (f.init_attempted)
        std::printf("%s frame %3d: %s (score %.3f, ratio %.3f)\n", label, k, f.reason.c_str(),
                    f.init.score, f.init.peak_ratio);
      continue;
    }
    const Pose2& t = run.truth[k];
    const double e = std::hypot(f.pose.x - t.x, f.pose.y - t.y);
    // The error in the true heading's frame: along and across the direction of travel.
    const double lon = std::cos(t.yaw) * (f.pose.x - t.x) + std::sin(t.yaw) * (f.pose.y - t.y);
    const double lat = -std::sin(t.yaw) * (f.pose.x - t.x) + std::cos(t.yaw) * (f.pose.y - t.y);
    s.err_m.push_back(e);
    s.lon_m.push_back(std::fabs(lon));
    s.lat_m.push_back(std::fabs(lat));
    s.err_deg.push_back(std::fabs(WrapAngle(f.pose.yaw - t.yaw)) / kDeg);
    s.tracking += f.status == TrackStatus::kTracking;
    s.degraded += f.status == TrackStatus::kDegraded;
    s.lost += f.status == TrackStatus::kLost;
    s.tracking_far += f.status == TrackStatus::kTracking && e > 1.0;
    if (f.status != TrackStatus::kLost) {
      s.weight_ms.push_back(f.weight_ms);
      s.submap_ms.push_back(f.submap_ms);
      s.score_ms.push_back(f.score_ms);
    }
    s.total_ms.push_back(f.total_ms);
    if (f.status == TrackStatus::kTracking && f.candidates > 0)
      s.search_share.push_back(static_cast<double>(f.search_nodes) / f.candidates);
    if (f.status == TrackStatus::kTracking) {
      s.sigma_xy_m.push_back(std::sqrt(std::max(f.covariance(0, 0), f.covariance(1, 1))));
      const Eigen::Vector2d d(f.pose.x - t.x, f.pose.y - t.y);
      s.outside_3_sigma += d.dot(f.covariance.topLeftCorner<2, 2>().inverse() * d) > 9.0;
    }
    s.min_measurement = f.status == TrackStatus::kLost ? s.min_measurement
                                                       : std::min(s.min_measurement, f.measurement);
    if (k % 10 == 0 || f.status != previous)
      std::printf(
          "%s frame %3d: %-8s err %.3f m (lon %+.3f lat %+.3f) %.2f deg  meas %.3f peak %.2f  "
          "cand %lld pts %lld  %.1f ms %s\n",
          label, k, TrackStatusName(f.status), e, lon, lat, s.err_deg.back(), f.measurement,
          f.peak_ratio, static_cast<long long>(f.candidates), static_cast<long long>(f.points),
          f.total_ms, f.reason.c_str());
    previous = f.status;
  }
  s.fields = loc.fields_built();
  s.fields_ahead = loc.background_builds();
  s.building = loc.submap_building();
  const double mean = std::accumulate(s.err_m.begin(), s.err_m.end(), 0.0) / s.err_m.size();
  const double mean_deg =
      std::accumulate(s.err_deg.begin(), s.err_deg.end(), 0.0) / s.err_deg.size();
  std::printf(
      "%s: %zu frames with a pose (%d initializing, %d tracking, %d degraded, %d lost, %d "
      "tracking > 1 m off), translation error mean %.3f median %.3f max %.3f m, lateral mean "
      "%.3f, longitudinal mean %.3f m, rotation error mean %.3f max %.3f deg; lowest "
      "measurement %.3f; reported sigma_xy median %.4f m, %d frames outside 3 sigma; per frame "
      "median: weight %.1f, submap %.1f, score %.1f, total %.1f ms (%d fields built, at most "
      "%.1f ms each, backend %s)\n",
      label, s.err_m.size(), s.initializing, s.tracking, s.degraded, s.lost, s.tracking_far, mean,
      Median(s.err_m), *std::max_element(s.err_m.begin(), s.err_m.end()), Mean(s.lat_m),
      Mean(s.lon_m), mean_deg, *std::max_element(s.err_deg.begin(), s.err_deg.end()),
      s.min_measurement, Median(s.sigma_xy_m), s.outside_3_sigma, Median(s.weight_ms),
      Median(s.submap_ms), Median(s.score_ms), Median(s.total_ms), s.fields,
      *std::max_element(s.submap_ms.begin(), s.submap_ms.end()), engine.backend_kind().c_str());
  return s;
}

// With the next submap built ahead on the worker, ahead in slices and in the frame that needs it
// (kAuto picks one of them by method and cores). The slices build the worker's submaps in the
// same frames, so the poses are the same.
TEST(MlTracking, TracksTheTinyRunFromAPerturbedTruePose) {
  const SimRun& run = TinyRun(true);
  const Pose2& t0 = run.truth[0];
  std::vector<double> on_err_m, on_err_deg;
  for (BackgroundSubmaps mode :
       {BackgroundSubmaps::kOn, BackgroundSubmaps::kSliced, BackgroundSubmaps::kOff}) {
    const bool ahead = mode != BackgroundSubmaps::kOff;
    SCOPED_TRACE(std::string("submaps built ") + BackgroundSubmapsName(mode));
    LocalizerOptions o;
    o.background_submaps = mode;
    const TrackSummary s = Track(run, Pose2{t0.x + 0.5, t0.y - 0.3, t0.yaw + 1.0 * kDeg}, 1.0,
                                 2.0 * kDeg, "perturbed", o);
    const double mean = std::accumulate(s.err_m.begin(), s.err_m.end(), 0.0) / s.err_m.size();
    // Measured: mean 0.011 m, median 0.009 m, max 0.037 m (the first frame already pulls the
    // 0.58 m / 1 deg offset in), every frame tracking.
    EXPECT_EQ(s.lost, 0);
    EXPECT_EQ(s.degraded, 0);
    EXPECT_LT(mean, 0.05);
    EXPECT_LT(*std::max_element(s.err_m.begin(), s.err_m.end()), 0.15);
    EXPECT_LT(std::accumulate(s.err_deg.begin(), s.err_deg.end(), 0.0) / s.err_deg.size(), 0.2);
    EXPECT_EQ(s.building, mode);
    EXPECT_GT(s.fields, 1) << "the run leaves its first submap";
    if (ahead)
      EXPECT_GT(s.fields_ahead, 0);
    else
      EXPECT_EQ(s.fields_ahead, 0);
    if (mode == BackgroundSubmaps::kOn) {
      on_err_m = s.err_m;
      on_err_deg = s.err_deg;
    } else if (mode == BackgroundSubmaps::kSliced) {
      EXPECT_EQ(s.err_m, on_err_m) << "the same submaps as the worker's";
      EXPECT_EQ(s.err_deg, on_err_deg);
    }
  }
}

// The fixed window, +-1.5 m x +-3 deg at 0.1 m and 0.25 deg (24 025 candidates), searched
// exactly by branch and bound: a start 1.24 m and 2.5 deg off (outside the exhaustive search's
// largest adaptive window, 1 m and 2 deg; the start's sigmas say so) is pulled in by the first
// frame, and every frame scores a small share of the window.
TEST(MlTracking, BranchAndBoundTracksTheTinyRunOverTheFullWindow) {
  const SimRun& run = TinyRun(true);
  const Pose2& t0 = run.truth[0];
  const double c = std::cos(t0.yaw), s = std::sin(t0.yaw);
  const Pose2 start{t0.x + 0.3 * c - 1.2 * s, t0.y + 0.3 * s + 1.2 * c, t0.yaw - 2.5 * kDeg};
  for (TrackingSearch mode : {TrackingSearch::kExhaustive, TrackingSearch::kBranchAndBound}) {
    LocalizerOptions o;
    o.tracking_search = mode;
    const TrackSummary r = Track(run, start, 1.5, 3.0 * kDeg, TrackingSearchName(mode), o);
    if (mode == TrackingSearch::kExhaustive) {
      EXPECT_GT(r.degraded + r.lost, 0) << "the truth lies outside its window at first";
      continue;
    }
    EXPECT_EQ(r.lost, 0);
    EXPECT_EQ(r.degraded, 0);
    EXPECT_LT(*std::max_element(r.err_m.begin(), r.err_m.end()), 0.15) << "the first frame too";
    EXPECT_LT(Mean(r.err_m), 0.05);
    EXPECT_LT(Mean(r.err_deg), 0.2);
    ASSERT_FALSE(r.search_share.empty());
    EXPECT_LT(Median(r.search_share), 0.1) << "nodes scored over the 24 025 candidates";
  }
}

// The gyro bias and the odometry's distance scale are tracked from the matches' innovations, so
// an outage of the matches (the second part of the run fed as scans without a point) is
// dead-reckoned with both taken out: its heading error grows far slower than the bias alone
// makes it, its drift along the track far slower than the scale error alone makes it.
TEST(MlTracking, AnOutageIsDeadReckonedWithoutTheGyroBiasAndScaleError) {
  const SimRun& run = TinyRun(true);
  const Dataset& ds = *run.localization;
  const int n = ds.size(), outage = n * 3 / 5;
  ASSERT_GT(n - outage, 30);
  const double bias = run.summary.localization.imu_bias_deg_s * kDeg;
  const double scale = run.summary.localization.odometry_scale;
  ASSERT_GT(std::fabs(bias), 0.1 * kDeg) << "the run's gyro has a bias to track";
  ASSERT_GT(std::fabs(scale - 1.0), 0.003) << "the run's odometry has a scale error to track";
  const Engine engine(EngineOptions{"cpu", "", ""});
  MapManager maps(MapStore::Open(run.dir + "/map"));
  Localizer loc(engine, maps, ds.DefaultWeighting(), ModelOf(ds), LocalizerOptions{});
  loc.Reset(run.truth[0], ds.stamp(0), 0.2, 0.5 * kDeg);
  double bias_at_outage = 0.0, scale_at_outage = 1.0;
  FrameResult f;
  for (int k = 0; k < n; ++k) {
    f = testing::ProcessFrame(loc, ds, k, k < outage);
    if (k < outage) {
      ASSERT_EQ(f.status, TrackStatus::kTracking) << "frame " << k;
      bias_at_outage = loc.yaw_rate_bias();
      scale_at_outage = loc.odometry_scale();
    } else {
      EXPECT_NE(f.status, TrackStatus::kTracking) << "frame " << k;
    }
  }
  const Pose2 &t0 = run.truth[outage - 1], &t1 = run.truth[n - 1];
  const double span = ds.stamp(n - 1) - ds.stamp(outage - 1);
  const double driven = std::hypot(t1.x - t0.x, t1.y - t0.y);
  const double yaw_err = std::fabs(WrapAngle(f.pose.yaw - t1.yaw));
  const double along =
      std::fabs(std::cos(t1.yaw) * (f.pose.x - t1.x) + std::sin(t1.yaw) * (f.pose.y - t1.y));
  // Measured: bias -0.3413 deg/s, estimated -0.3431 (-0.3323 by the scalar filter of the heading
  // innovations before); scale 1.00791, estimated 0.99227 (0.01 % left); after the 4.1 s, 31.2 m
  // outage 0.100 deg, reported sigma 0.615 deg (the bias's 1.4 deg; the last match's heading
  // error is most of it) and 0.029 m along the track (the scale's 0.247 m).
  std::printf(
      "gyro bias %.4f deg/s, estimated %.4f deg/s; odometry scale %.5f, estimated %.5f (of "
      "the distances; after %d matched frames); after a %.1f s, %.1f m outage: heading error "
      "%.3f deg (the bias alone: %.3f deg; reported sigma %.3f deg), along the track %.3f m (the "
      "scale alone: %.3f m)\n",
      bias / kDeg, bias_at_outage / kDeg, scale, scale_at_outage, outage, span, driven,
      yaw_err / kDeg, std::fabs(bias) * span / kDeg, std::sqrt(f.covariance(2, 2)) / kDeg, along,
      std::fabs(scale - 1.0) * driven);
  EXPECT_NEAR(bias_at_outage, bias, 0.25 * std::fabs(bias));
  EXPECT_NEAR(scale_at_outage * scale, 1.0, 0.3 * std::fabs(scale - 1.0));
  EXPECT_LT(yaw_err, 0.35 * std::fabs(bias) * span);
  EXPECT_LT(yaw_err, 3.0 * std::sqrt(f.covariance(2, 2))) << "the dead reckoning's covariance";
  EXPECT_LT(along, 0.5 * std::fabs(scale - 1.0) * driven);
}

// A 2 s outage (scans without a point) makes the track lost after lost_after frames, but its
// dead reckoning stays well inside the tracking window: the first scan after the outage is
// matched and tracked, by either method, instead of waiting for a relocalization's attempts a
// second apart (before, the tiny run stayed lost to its end).
TEST(MlTracking, AShortOutageEndsAtItsFirstScan) {
  const SimRun& run = TinyRun(true);
  const Dataset& ds = *run.localization;
  const int from = 30, to = 50;  // the outage: frames from .. to - 1
  ASSERT_GT(ds.size(), to + 10);
  const Engine engine(EngineOptions{"cpu", "", ""});
  MapManager maps(MapStore::Open(run.dir + "/map"));
  for (LocalizerMethod method : {LocalizerMethod::kMl, LocalizerMethod::kFmt}) {
    SCOPED_TRACE(LocalizerMethodName(method));
    LocalizerOptions o;
    o.method = method;
    ASSERT_LT(o.lost_after, to - from);
    Localizer loc(engine, maps, ds.DefaultWeighting(), ModelOf(ds), o);
    loc.Reset(run.truth[0], ds.stamp(0), 0.05, 0.1 * kDeg);
    for (int k = 0; k < to + 10; ++k) {
      const bool outage = k >= from && k < to;
      const FrameResult f = testing::ProcessFrame(loc, ds, k, !outage);
      if (outage) {
        if (k >= from + o.lost_after) {
          EXPECT_EQ(f.status, TrackStatus::kLost) << "frame " << k;
        }
        continue;
      }
      ASSERT_EQ(f.status, TrackStatus::kTracking) << "frame " << k << ": " << f.reason;
      const Pose2& t = run.truth[k];
      const double err = std::hypot(f.pose.x - t.x, f.pose.y - t.y);
      EXPECT_LT(err, 0.1) << "frame " << k;
      if (k == to)
        std::printf("%s: the first scan after the %d-frame outage tracked %.3f m off\n",
                    LocalizerMethodName(method), to - from, err);
    }
  }
}

// The same 2 s outage for ml, dead-reckoned with the model's defaults and with what the simulated
// run states of its sensors (`localize --stated-noise on`: its noise, its IMU rates as interval
// means): both cover the error at the outage's last frame within 3 sigma, and the stated noise
// narrows the heading's sigma (measured: defaults 0.062 m and 0.024 deg off at sigmas of 0.103 m
// and 0.38 deg; stated 0.111 m and 0.011 deg off at 0.074 m and 0.074 deg; after 2 s the
// position's sigma is mostly what it was when the outage began).
TEST(MlTracking, TheStatedNoiseNarrowsTheDeadReckoning) {
  const SimRun& run = TinyRun(true);
  const Dataset& ds = *run.localization;
  const int from = 30, to = 50;
  const Engine engine(EngineOptions{"cpu", "", ""});
  MapManager maps(MapStore::Open(run.dir + "/map"));
  double sigma[2], yaw_sigma[2];
  for (int stated = 0; stated < 2; ++stated) {
    SCOPED_TRACE(stated ? "stated noise" : "defaults");
    LocalizerOptions o = LocalizerOptionsFor(ds);
    MotionModelOptions m;
    if (stated) UseStatedNoise(ds, &m, &o);  // as `localize --stated-noise on`
    Localizer loc(engine, maps, ds.DefaultWeighting(), MotionModel(ds.odometry(), ds.imu(), m), o);
    loc.Reset(run.truth[0], ds.stamp(0), 0.05, 0.1 * kDeg);
    FrameResult f;
    for (int k = 0; k < to; ++k) f = testing::ProcessFrame(loc, ds, k, k < from);
    ASSERT_EQ(f.status, TrackStatus::kLost);
    const Pose2& t = run.truth[to - 1];
    const double err = std::hypot(f.pose.x - t.x, f.pose.y - t.y);
    const double yaw_err = std::fabs(WrapAngle(f.pose.yaw - t.yaw));
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(f.covariance.topLeftCorner<2, 2>());
    sigma[stated] = std::sqrt(eig.eigenvalues()(1));
    yaw_sigma[stated] = std::sqrt(f.covariance(2, 2));
    std::printf("%s: %.3f m and %.4f deg off after %d frames, sigma %.3f m and %.4f deg\n",
                stated ? "stated noise" : "defaults", err, yaw_err / kDeg, to - from, sigma[stated],
                yaw_sigma[stated] / kDeg);
    EXPECT_LE(err, 3.0 * sigma[stated]);
    EXPECT_LE(yaw_err, 3.0 * yaw_sigma[stated]);
  }
  EXPECT_LT(sigma[1], sigma[0]);
  EXPECT_LT(yaw_sigma[1], 0.5 * yaw_sigma[0]);
}

TEST(MlTracking, AWrongInitialPoseIsNotReportedAsTracking) {
  const SimRun& run = TinyRun(true);
  const Pose2& t0 = run.truth[0];
  // 8 m off, across and along the road, with a confident (wrong) sigma.
  const double c = std::cos(t0.yaw), s = std::sin(t0.yaw);
  const double along = 4.0, across = 6.93;
  const Pose2 wrong{t0.x + c * along - s * across, t0.y + s * along + c * across, t0.yaw};
  const TrackSummary r = Track(run, wrong, 1.0, 2.0 * kDeg, "wrong-init");
  EXPECT_LE(r.tracking_far, 3) << "frames reported as tracking more than 1 m off";
  EXPECT_GT(r.lost, 0) << "lost after lost_after degraded frames";
  // Measured: relocalized (branch and bound around the dead reckoning) at the first lost frame,
  // then 91 frames tracking with a median error of 0.010 m.
  EXPECT_GT(r.tracking, 50) << "relocalized";
  EXPECT_LT(Median(r.err_m), 0.05);
}

// Issue 4's end-to-end target: the small scenario (30 % of the parked cars changed, other
// traffic) localized from its consumer GPS alone, no initial pose given.
TEST(MlTracking, SmallRunFromGpsAloneMeetsTheAccuracyTargets) {
  SimRun& run = testing::SimulatedRun("small", 1, true);
  const TrackSummary s = Track(run, {}, 1.0, 1.0, "small-gps", {}, true);
  EXPECT_LE(s.initializing, 20) << "accepted within two attempts";
  EXPECT_EQ(s.lost, 0);
  EXPECT_EQ(s.tracking_far, 0);
  EXPECT_LT(Mean(s.err_m), 0.10);
  EXPECT_LT(Mean(s.lat_m), 0.05);
  EXPECT_LT(Mean(s.err_deg), 0.1);
  EXPECT_LT(s.outside_3_sigma, static_cast<int>(s.err_m.size()) / 10)
      << "the reported covariance is not overconfident";
}

// Initialization from random GPS fixes 10 m off the truth (a persistent error, as a consumer
// receiver's is), at random frames of the small run: each trial gets 15 attempts (one per second
// while driving on: Guo's "dead-reckon and retry"; a long street of uniform facades is ambiguous
// along itself until a cross street comes into view) and must accept a pose within 0.3 m; a pose
// more than 1 m off must never be accepted. GRIDLOC_INIT_TRIALS sets the number of trials (default
// 8; the closing note's figure is from 100).
TEST(MlInit, RandomGpsFixesTenMetresOff) {
  SimRun& run = testing::SimulatedRun("small", 1, true);
  const Dataset& ds = *run.localization;
  const char* env = std::getenv("GRIDLOC_INIT_TRIALS");
  const int trials = env ? std::max(1, std::atoi(env)) : 8;
  const Engine engine(EngineOptions{"cpu", "", ""});
  MapManager maps(MapStore::Open(run.dir + "/map"));
  std::mt19937 rng(2026);
  constexpr int kAttempts = 15;
  std::uniform_int_distribution<int> frame(0, ds.size() - 10 * (kAttempts + 1));
  std::uniform_real_distribution<double> dir(-M_PI, M_PI);
  int accepted = 0, wrong = 0, first_attempt = 0;
  std::vector<double> errors, attempt_ms;
  for (int t = 0; t < trials; ++t) {
    const int k0 = frame(rng);
    const double a = dir(rng);
    std::vector<GpsFix> gps;
    for (int j = 0; j <= kAttempts + 1; ++j) {  // 1 Hz fixes along the drive, all 10 m off
      const Pose2& at = run.truth[std::min(k0 + 10 * j, ds.size() - 1)];
      gps.push_back({ds.stamp(k0) + j, at.x + 10.0 * std::cos(a), at.y + 10.0 * std::sin(a), 10.0});
    }
    Localizer loc(engine, maps, ds.DefaultWeighting(), ModelOf(ds));
    loc.StartFromGps(gps);
    int attempts = 0;
    bool done = false;
    for (int k = k0; k < ds.size() && attempts < kAttempts && !done; ++k) {
      Scan scan = ds.ReadScan(k);
      scan.stamp = ds.stamp(k);
      const FrameResult f = loc.Process(scan);
      attempts += f.init_attempted;
      if (f.init_attempted) {
        attempt_ms.push_back(f.total_ms);
        std::printf(
            "trial %2d frame %3d attempt %d: %.0f ms (submap %.0f, search %.0f: %lld nodes, %lld "
            "leaves, %lld points) %s\n",
            t, k, attempts, f.total_ms, f.submap_ms, f.score_ms,
            static_cast<long long>(f.init.nodes_scored),
            static_cast<long long>(f.init.leaves_scored), static_cast<long long>(f.init.points),
            f.reason.c_str());
      }
      if (f.status == TrackStatus::kInitializing) continue;
      const double e = std::hypot(f.pose.x - run.truth[k].x, f.pose.y - run.truth[k].y);
      std::printf(
          "trial %2d frame %3d: accepted at attempt %d, error %.3f m, score %.3f, ratio %.3f\n", t,
          k0, attempts, e, f.init.score, f.init.peak_ratio);
      errors.push_back(e);
      accepted += e < 0.3;
      wrong += e > 1.0;
      first_attempt += attempts == 1;
      done = true;
    }
    if (!done) std::printf("trial %2d frame %3d: not accepted in %d attempts\n", t, k0, kAttempts);
  }
  std::printf(
      "initialization: %d trials, %d accepted within 0.3 m (%d at the first attempt), %d "
      "accepted more than 1 m off; median error %.3f m; attempt median %.0f ms, max %.0f ms\n",
      trials, accepted, first_attempt, wrong, Median(errors), Median(attempt_ms),
      attempt_ms.empty() ? 0.0 : *std::max_element(attempt_ms.begin(), attempt_ms.end()));
  EXPECT_EQ(wrong, 0);
  EXPECT_GE(accepted, trials - trials / 100);
}

TEST(MlTracking, RefusesUseBeforeResetAndTimeGoingBackwards) {
  const SimRun& run = TinyRun(true);
  const Dataset& ds = *run.localization;
  const Engine engine(EngineOptions{"cpu", "", ""});
  MapManager maps(MapStore::Open(run.dir + "/map"));
  Localizer loc(engine, maps, ds.DefaultWeighting(), ModelOf(ds));
  Scan scan = ds.ReadScan(1);
  scan.stamp = ds.stamp(1);
  EXPECT_THROW(loc.Process(scan), Error);
  EXPECT_THROW(loc.Reset(run.truth[1], scan.stamp, 0.0, 0.01), Error);
  loc.Reset(run.truth[1], scan.stamp, 0.1, 0.01);
  EXPECT_EQ(loc.Process(scan).status, TrackStatus::kTracking);
  scan.stamp = ds.stamp(0);
  EXPECT_THROW(loc.Process(scan), Error) << "time going backwards";
  LocalizerOptions bad;
  bad.lost_after = 0;
  EXPECT_THROW(Localizer(engine, maps, ds.DefaultWeighting(), ModelOf(ds), bad), Error);
  for (const double walk : {-0.1, static_cast<double>(INFINITY), static_cast<double>(NAN)}) {
    bad = {};
    bad.gyro_bias_walk = walk;
    EXPECT_THROW(Localizer(engine, maps, ds.DefaultWeighting(), ModelOf(ds), bad), Error);
    bad = {};
    bad.odometry_scale_walk = walk;
    EXPECT_THROW(Localizer(engine, maps, ds.DefaultWeighting(), ModelOf(ds), bad), Error);
  }
  LocalizerOptions bnb;
  bnb.tracking_search = TrackingSearch::kBranchAndBound;
  for (const auto& spoil : std::vector<std::function<void(LocalizerOptions*)>>{
           [](LocalizerOptions* o) { o->linear_step_cells = 2; },
           [](LocalizerOptions* o) { o->search_depth = 0; },
           [](LocalizerOptions* o) { o->full_window_m = std::nan(""); },
           [](LocalizerOptions* o) { o->full_window_rad = 4.0; },
           [](LocalizerOptions* o) { o->max_search_nodes = 0; }}) {
    LocalizerOptions o = bnb;
    spoil(&o);
    EXPECT_THROW(Localizer(engine, maps, ds.DefaultWeighting(), ModelOf(ds), o), Error);
  }
  EXPECT_THROW(ParseTrackingSearch("greedy"), Error);
  EXPECT_EQ(ParseTrackingSearch("bnb"), TrackingSearch::kBranchAndBound);
}

// The frame pipeline on each backend, every stage on it (routing "device"; "opencl-copy" is the
// copying path of discrete GPUs): after a warm-up no frame grows a device buffer pool, every
// frame reports its kernels' device times, and those fit inside the frame's wall time.
class FrameCosts : public ::testing::TestWithParam<std::string> {};

TEST_P(FrameCosts, AllocatesNoDeviceBufferAfterWarmUpAndReportsKernelTimes) {
  const SimRun& run = TinyRun(true);
  const Dataset& ds = *run.localization;
  const bool copy = GetParam() == "opencl-copy";
  if (copy) setenv("GRIDLOC_OPENCL_COPY", "1", 1);
  const Engine engine = testing::MakeEngine(copy ? "opencl" : GetParam());
  if (copy) unsetenv("GRIDLOC_OPENCL_COPY");
  MapManager maps(MapStore::Open(run.dir + "/map"));
  Localizer loc(engine, maps, ds.DefaultWeighting(), ModelOf(ds));
  loc.Reset(run.truth[0], ds.stamp(0), 0.1, 0.01);
  const int warm_up = 10, n = ds.size();
  ASSERT_GT(n, 3 * warm_up);
  internal::OpenClBufferCounters before;
  int tracking = 0;
  for (int k = 0; k < n; ++k) {
    if (k == warm_up) before = internal::OpenClBuffers();
    Scan scan = ds.ReadScan(k);
    scan.stamp = ds.stamp(k);
    const FrameResult f = loc.Process(scan);
    tracking += f.status == TrackStatus::kTracking;
    double device_ms = 0.0;
    for (const char* kernel : {"gl_range_image_scatter", "gl_weight_points", "gl_rotate_points",
                               "gl_score_candidates"}) {
      const auto it = std::find_if(f.kernels.begin(), f.kernels.end(),
                                   [&](const KernelTime& t) { return t.kernel == kernel; });
      ASSERT_NE(it, f.kernels.end()) << "frame " << k << " reports no " << kernel;
      EXPECT_EQ(it->launches, 1) << kernel;
      EXPECT_GE(it->ms, 0.0) << kernel;
    }
    for (const KernelTime& t : f.kernels) device_ms += t.ms;
    EXPECT_LE(device_ms, f.total_ms + 0.5) << "frame " << k;
  }
  const internal::OpenClBufferCounters after = internal::OpenClBuffers();
  std::printf(
      "%s: %d of %d frames tracking; device pools: %lld allocations (%lld bytes) before frame %d, "
      "%lld after; %lld host-array buffers after\n",
      GetParam().c_str(), tracking, n, static_cast<long long>(before.pool_allocations),
      static_cast<long long>(before.pool_bytes), warm_up,
      static_cast<long long>(after.pool_allocations - before.pool_allocations),
      static_cast<long long>(after.host_wrappers - before.host_wrappers));
  EXPECT_EQ(tracking, n);
  EXPECT_EQ(after.pool_allocations, before.pool_allocations)
      << "frames after the warm-up grew a device buffer pool";
  if (GetParam() != "cpu") {
    EXPECT_GT(before.pool_allocations, 0) << "the counters count";
  }
}

// The frame pipeline (weighting of scan k + 1 beside the match of scan k, on a second engine)
// gives the same frames as processing one scan after the other, and refuses a bad range.
TEST(FramePipeline, GivesTheSameFramesAsProcessingScanAfterScan) {
  const SimRun& run = TinyRun(true);
  const Dataset& ds = *run.localization;
  const Engine engine(EngineOptions{"cpu", "", ""});
  MapManager maps(MapStore::Open(run.dir + "/map"));
  Localizer sequential(engine, maps, ds.DefaultWeighting(), ModelOf(ds));
  Localizer pipelined(engine, maps, ds.DefaultWeighting(), ModelOf(ds));
  sequential.Reset(run.truth[0], ds.stamp(0), 0.1, 0.01);
  pipelined.Reset(run.truth[0], ds.stamp(0), 0.1, 0.01);
  EXPECT_THROW(FramePipeline(ds, pipelined, EngineOptions{"cpu", "", ""}, 5, 5), Error);
  EXPECT_THROW(FramePipeline(ds, pipelined, EngineOptions{"cpu", "", ""}, 0, ds.size() + 1), Error);
  FramePipeline pipeline(ds, pipelined, EngineOptions{"cpu", "", ""}, 0, ds.size());
  FrameResult p;
  int frames = 0;
  for (int k = 0; k < ds.size(); ++k) {
    ASSERT_EQ(pipeline.next_frame(), k);
    ASSERT_TRUE(pipeline.Next(&p));
    Scan scan = ds.ReadScan(k);
    scan.stamp = ds.stamp(k);
    const FrameResult s = sequential.Process(scan);
    EXPECT_EQ(p.pose.x, s.pose.x) << k;
    EXPECT_EQ(p.pose.y, s.pose.y) << k;
    EXPECT_EQ(p.pose.yaw, s.pose.yaw) << k;
    EXPECT_EQ(p.status, s.status) << k;
    EXPECT_EQ(p.points, s.points) << k;
    EXPECT_GE(p.total_ms, p.weight_ms) << "the latency includes the weighting done ahead";
    ++frames;
  }
  EXPECT_FALSE(pipeline.Next(&p));
  EXPECT_EQ(frames, ds.size());
}

// --pipeline auto: on where the weighting's worker has serial host work to fill (fmt, fused) or
// a core of its own, off for ml on 2 hardware threads (where it only added latency); on and
// off are kept; anything else is refused.
TEST(FramePipeline, AutoRunsItExceptForMlOnTwoHardwareThreads) {
  using C = FramePipelineChoice;
  for (unsigned threads : {0u, 1u, 2u, 4u, 16u}) {
    for (LocalizerMethod m :
         {LocalizerMethod::kMl, LocalizerMethod::kFmt, LocalizerMethod::kFused}) {
      EXPECT_TRUE(UsesFramePipeline(C::kOn, m, threads));
      EXPECT_FALSE(UsesFramePipeline(C::kOff, m, threads));
      EXPECT_EQ(UsesFramePipeline(C::kAuto, m, threads), m != LocalizerMethod::kMl || threads > 2)
          << LocalizerMethodName(m) << " on " << threads << " threads";
    }
  }
  EXPECT_EQ(ParseFramePipelineChoice("auto"), C::kAuto);
  EXPECT_EQ(ParseFramePipelineChoice("on"), C::kOn);
  EXPECT_EQ(ParseFramePipelineChoice("off"), C::kOff);
  EXPECT_THROW(ParseFramePipelineChoice("yes"), Error);
  EXPECT_THROW(ParseFramePipelineChoice(""), Error);
}

std::vector<std::string> PipelineKinds() {
  std::vector<std::string> kinds = testing::BackendKinds();
  if (kinds.size() > 1) kinds.push_back("opencl-copy");
  return kinds;
}

INSTANTIATE_TEST_SUITE_P(Backends, FrameCosts, ::testing::ValuesIn(PipelineKinds()),
                         [](const ::testing::TestParamInfo<std::string>& i) {
                           return i.param == "opencl-copy" ? std::string("opencl_copy") : i.param;
                         });

}  // namespace
}  // namespace gridloc
