// Rohde's pipeline (FMT map matching, CUSUM integrity, Kalman fusion) and the fused method on the
// small simulated run (30 % of the parked cars changed since mapping), started from GPS alone:
// the accuracy targets of the spectral issue, and the integrity monitor against injected faults.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "gridloc/localizer.hpp"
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

}  // namespace
}  // namespace gridloc
