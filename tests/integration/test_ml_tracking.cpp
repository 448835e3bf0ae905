// ML tracking (Guo §IV-B) on the tiny simulated run against the map of its mapping run: dead
// reckoning drifts as the simulated sensor errors predict, tracking from a perturbed true pose
// stays within centimetres, and a wrong initial pose is not reported as tracking.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <numeric>

#include "gridloc/error.hpp"
#include "gridloc/map_builder.hpp"
#include "gridloc/map_manager.hpp"
#include "gridloc/map_store.hpp"
#include "gridloc/ml_localizer.hpp"
#include "gridloc/motion_model.hpp"
#include "gridloc/simulator.hpp"

namespace gridloc {
namespace {

namespace fs = std::filesystem;

constexpr double kDeg = M_PI / 180.0;

Pose2 PlanarPose(const Eigen::Isometry3d& T) {
  const Eigen::Matrix3d R = T.rotation();
  return Pose2{T.translation().x(), T.translation().y(), std::atan2(R(1, 0), R(0, 0))};
}

struct SimRun {
  std::string dir;
  SimulationSummary summary;
  std::unique_ptr<Dataset> localization;
  std::vector<Pose2> truth;  // per scan of the localization run
};

std::string& RunDir() {
  static std::string dir;
  return dir;
}

// The tiny scenario simulated once per process; with_map also builds and writes the map of the
// mapping run into dir/map.
SimRun& TinyRun(bool with_map) {
  static SimRun* run = [] {
    auto* r = new SimRun;
    r->dir = ::testing::TempDir() + "gridloc_ml_tracking_" + std::to_string(getpid());
    fs::remove_all(r->dir);
    RunDir() = r->dir;
    std::atexit([] {
      std::error_code ec;
      fs::remove_all(RunDir(), ec);
    });
    SimulatorOptions options;
    options.scenario = "tiny";
    options.seed = 4;
    r->summary = Simulate(options, r->dir);
    r->localization = OpenDataset(r->dir + "/localization");
    for (int k = 0; k < r->localization->size(); ++k)
      r->truth.push_back(PlanarPose(r->localization->T_map_sensor(k)));
    return r;
  }();
  static bool mapped = false;
  if (with_map && !mapped) {
    const auto mapping = OpenDataset(run->dir + "/mapping");
    const Engine engine;
    const TiledMap map = BuildMap(engine, *mapping, mapping->DefaultWeighting(), MapGeoreference{},
                                  GridOptions{}, 0, -1);
    MapStore::Write(map, run->dir + "/map");
    mapped = true;
  }
  return *run;
}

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
  int tracking = 0, degraded = 0, lost = 0;
  int tracking_far = 0;  // tracking with a translation error > 1 m
  std::vector<double> weight_ms, submap_ms, score_ms, total_ms;
  int fields = 0;
  double min_measurement = 1.0;    // over the frames that were matched
  std::vector<double> sigma_xy_m;  // reported sqrt(max(var x, var y)) of the matched frames
};

TrackSummary Track(const SimRun& run, const Pose2& start, double sigma_xy, double sigma_yaw,
                   const char* label, const MlLocalizerOptions& options = {}) {
  const Dataset& ds = *run.localization;
  // The CPU backend: on the two-core test machines it scores faster than PoCL, and the parity
  // tests already hold the two backends to the same best index.
  const Engine engine(EngineOptions{"cpu", ""});
  MapManager maps(MapStore::Open(run.dir + "/map"));
  MlLocalizer loc(engine, maps, ds.DefaultWeighting(), ModelOf(ds), options);
  loc.Reset(start, ds.stamp(0), sigma_xy, sigma_yaw);
  TrackSummary s;
  TrackStatus previous = TrackStatus::kTracking;
  for (int k = 0; k < ds.size(); ++k) {
    Scan scan = ds.ReadScan(k);
    scan.stamp = ds.stamp(k);
    const FrameResult f = loc.Process(scan);
    const Pose2& t = run.truth[k];
    const double e = std::hypot(f.pose.x - t.x, f.pose.y - t.y);
    // The error in the true heading's frame: along and across the direction of travel.
    const double lon = std::cos(t.yaw) * (f.pose.x - t.x) + std::sin(t.yaw) * (f.pose.y - t.y);
    const double lat = -std::sin(t.yaw) * (f.pose.x - t.x) + std::cos(t.yaw) * (f.pose.y - t.y);
    s.err_m.push_back(e);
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
    if (f.status == TrackStatus::kTracking)
      s.sigma_xy_m.push_back(std::sqrt(std::max(f.covariance(0, 0), f.covariance(1, 1))));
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
  const double mean = std::accumulate(s.err_m.begin(), s.err_m.end(), 0.0) / s.err_m.size();
  const double mean_deg =
      std::accumulate(s.err_deg.begin(), s.err_deg.end(), 0.0) / s.err_deg.size();
  std::printf(
      "%s: %zu frames (%d tracking, %d degraded, %d lost, %d tracking > 1 m off), translation "
      "error mean %.3f median %.3f max %.3f m, rotation error mean %.3f max %.3f deg; lowest "
      "measurement %.3f; reported sigma_xy median %.3f m; per frame median: weight %.1f, submap "
      "%.1f, score %.1f, total %.1f ms (%d fields built, at most %.1f ms each, backend "
      "%s)\n",
      label, s.err_m.size(), s.tracking, s.degraded, s.lost, s.tracking_far, mean, Median(s.err_m),
      *std::max_element(s.err_m.begin(), s.err_m.end()), mean_deg,
      *std::max_element(s.err_deg.begin(), s.err_deg.end()), s.min_measurement,
      Median(s.sigma_xy_m), Median(s.weight_ms), Median(s.submap_ms), Median(s.score_ms),
      Median(s.total_ms), s.fields, *std::max_element(s.submap_ms.begin(), s.submap_ms.end()),
      engine.backend_kind().c_str());
  return s;
}

TEST(MlTracking, TracksTheTinyRunFromAPerturbedTruePose) {
  const SimRun& run = TinyRun(true);
  const Pose2& t0 = run.truth[0];
  MlLocalizerOptions o;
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
}

TEST(MlTracking, RefusesUseBeforeResetAndTimeGoingBackwards) {
  const SimRun& run = TinyRun(true);
  const Dataset& ds = *run.localization;
  const Engine engine(EngineOptions{"cpu", ""});
  MapManager maps(MapStore::Open(run.dir + "/map"));
  MlLocalizer loc(engine, maps, ds.DefaultWeighting(), ModelOf(ds));
  Scan scan = ds.ReadScan(1);
  scan.stamp = ds.stamp(1);
  EXPECT_THROW(loc.Process(scan), Error);
  EXPECT_THROW(loc.Reset(run.truth[1], scan.stamp, 0.0, 0.01), Error);
  loc.Reset(run.truth[1], scan.stamp, 0.1, 0.01);
  EXPECT_EQ(loc.Process(scan).status, TrackStatus::kTracking);
  scan.stamp = ds.stamp(0);
  EXPECT_THROW(loc.Process(scan), Error) << "time going backwards";
  MlLocalizerOptions bad;
  bad.lost_after = 0;
  EXPECT_THROW(MlLocalizer(engine, maps, ds.DefaultWeighting(), ModelOf(ds), bad), Error);
}

}  // namespace
}  // namespace gridloc
