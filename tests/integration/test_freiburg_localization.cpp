// ML tracking on real 2D laser data: the Freiburg campus CARMEN log, map from the first half of
// the route (corrected poses), localization of second-half stretches that revisit mapped places
// from odometry and IMU synthesized from the corrected poses with 1 % scale error, 0.2 deg/s gyro
// bias and white noise, started 0.36 m and 1 deg off; errors against the corrected poses.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <numeric>
#include <string>
#include <tuple>
#include <vector>

#include "gridloc/localizer.hpp"
#include "gridloc/localizer_presets.hpp"
#include "gridloc/map_builder.hpp"
#include "gridloc/map_manager.hpp"
#include "gridloc/map_store.hpp"
#include "gridloc/motion_model.hpp"
#include "gridloc/synthetic_odometry.hpp"
#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

namespace fs = std::filesystem;

constexpr double kDeg = M_PI / 180.0;

std::string FreiburgLog() {
  return testing::DataDir() + "/carmen/freiburg-campus-corrected.log.gz";
}

Pose2 PlanarPose(const Eigen::Isometry3d& T) {
  const Eigen::Matrix3d R = T.rotation();
  return Pose2{T.translation().x(), T.translation().y(), std::atan2(R(1, 0), R(0, 0))};
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

// The log, its corrected poses, the map of its first half (written once per process) and the
// synthesized streams.
struct Freiburg {
  std::unique_ptr<Dataset> ds;
  std::vector<Pose2> truth;
  int half = 0;
  std::string map_dir;
  SyntheticOdometry odometry;
};

std::string& MapDir() {
  static std::string dir;
  return dir;
}

const Freiburg& Log() {
  static const Freiburg* log = [] {
    auto* f = new Freiburg;
    f->ds = OpenDataset(FreiburgLog());
    for (int k = 0; k < f->ds->size(); ++k) f->truth.push_back(PlanarPose(f->ds->T_map_sensor(k)));
    f->half = f->ds->size() / 2;
    const Engine engine(EngineOptions{"cpu", "", ""});
    const TiledMap map = BuildMap(engine, *f->ds, f->ds->DefaultWeighting(), MapGeoreference{},
                                  GridOptions{}, 0, f->half);
    f->map_dir = ::testing::TempDir() + "gridloc_freiburg_loc_" + std::to_string(getpid());
    fs::remove_all(f->map_dir);
    MapStore::Write(map, f->map_dir);
    MapDir() = f->map_dir;
    std::atexit([] {
      std::error_code ec;
      fs::remove_all(MapDir(), ec);
    });
    f->odometry = SynthesizeOdometry(*f->ds);  // the defaults: 1 %, 0.2 deg/s, seed 1
    return f;
  }();
  return *log;
}

// Distance from scan k's corrected pose to the nearest first-half pose.
double DistanceToFirstHalf(const Freiburg& f, int k) {
  double nearest = 1e300;
  for (int j = 0; j < f.half; ++j)
    nearest =
        std::min(nearest, std::hypot(f.truth[j].x - f.truth[k].x, f.truth[j].y - f.truth[k].y));
  return nearest;
}

struct StretchResult {
  std::vector<double> err_m, err_deg;
  int tracking = 0, degraded = 0, lost = 0;
  int tracking_far = 0;               // tracking with a translation error > 1 m
  double dead_reckoning_end_m = 0.0;  // the odometry alone, from the same start
  double ms_median = 0.0;
};

StretchResult Localize(const Freiburg& f, int first, int last, double dx = 0.3, double dy = -0.2) {
  const Dataset& ds = *f.ds;
  const Engine engine(EngineOptions{"cpu", "", ""});
  MapManager maps(MapStore::Open(f.map_dir));
  const MotionModel motion(f.odometry.odometry, f.odometry.imu);
  Localizer loc(engine, maps, ds.DefaultWeighting(), motion, LocalizerOptionsFor(ds));
  const Pose2& t0 = f.truth[first];
  const Pose2 start{t0.x + dx, t0.y + dy, t0.yaw + 1.0 * kDeg};
  loc.Reset(start, ds.stamp(first), 0.5, 0.05);
  StretchResult r;
  std::vector<double> ms;
  Pose2 dr = start;
  TrackStatus previous = TrackStatus::kTracking;
  for (int k = first; k < last; ++k) {
    Scan scan = ds.ReadScan(k);
    scan.stamp = ds.stamp(k);
    const FrameResult fr = loc.Process(scan);
    if (k > first) dr = ComposePose(dr, motion.Increment(ds.stamp(k - 1), ds.stamp(k)));
    const Pose2& t = f.truth[k];
    r.err_m.push_back(std::hypot(fr.pose.x - t.x, fr.pose.y - t.y));
    r.err_deg.push_back(std::fabs(WrapAngle(fr.pose.yaw - t.yaw)) / kDeg);
    r.tracking += fr.status == TrackStatus::kTracking;
    r.degraded += fr.status == TrackStatus::kDegraded;
    r.lost += fr.status == TrackStatus::kLost;
    r.tracking_far += fr.status == TrackStatus::kTracking && r.err_m.back() > 1.0;
    ms.push_back(fr.total_ms);
    if (fr.status == TrackStatus::kDegraded ||
        (fr.status == TrackStatus::kLost && previous != TrackStatus::kLost))
      std::printf("freiburg frame %d: %s, err %.3f m, measurement %.3f: %s\n", k,
                  TrackStatusName(fr.status), r.err_m.back(), fr.measurement, fr.reason.c_str());
    previous = fr.status;
  }
  r.dead_reckoning_end_m = std::hypot(dr.x - f.truth[last - 1].x, dr.y - f.truth[last - 1].y);
  r.ms_median = Median(ms);
  const double mean = std::accumulate(r.err_m.begin(), r.err_m.end(), 0.0) / r.err_m.size();
  std::printf(
      "freiburg scans %d:%d (%zu frames: %d tracking, %d degraded, %d lost): translation error "
      "median %.3f m, mean %.3f m, max %.3f m; rotation mean %.3f deg; dead reckoning alone ends "
      "%.2f m off; %.1f ms per frame (median, CPU backend)\n",
      first, last, r.err_m.size(), r.tracking, r.degraded, r.lost, Median(r.err_m), mean,
      *std::max_element(r.err_m.begin(), r.err_m.end()),
      std::accumulate(r.err_deg.begin(), r.err_deg.end(), 0.0) / r.err_deg.size(),
      r.dead_reckoning_end_m, r.ms_median);
  return r;
}

// Stretches of the second half whose every pose lies within 5 m of a first-half pose.
void ExpectRevisit(const Freiburg& f, int first, int last) {
  ASSERT_GE(first, f.half);
  double worst = 0.0;
  for (int k = first; k < last; ++k) worst = std::max(worst, DistanceToFirstHalf(f, k));
  ASSERT_LT(worst, 5.0) << "scans " << first << ":" << last << " leave the mapped places";
}

TEST(FreiburgLocalization, TracksRevisitsOfTheFirstHalfFromSyntheticOdometry) {
  if (!fs::exists(FreiburgLog())) GTEST_SKIP() << "no CARMEN data";
  const Freiburg& f = Log();
  ASSERT_TRUE(f.ds->odometry().empty() && f.ds->imu().empty()) << "the log has no motion sensors";
  ASSERT_EQ(f.odometry.steps, f.ds->size() - 1);

  // Scans 1242..1387: a loop through places mapped in the first half, with turns.
  ExpectRevisit(f, 1242, 1388);
  const StretchResult a = Localize(f, 1242, 1388);
  // Measured: median 0.061 m, mean 0.088 m, 140 of 146 frames tracking, none lost (seeds 1-3:
  // median 0.058-0.061 m); dead reckoning alone ends 25.6 m off (the 0.2 deg/s bias turns the
  // heading by 29 deg over the stretch's 146 s of placeholder clock).
  EXPECT_LT(Median(a.err_m), 0.10);
  EXPECT_GE(a.tracking, 0.9 * a.err_m.size());
  EXPECT_EQ(a.lost, 0);
  EXPECT_GT(a.dead_reckoning_end_m, 0.5) << "the synthetic odometry errors are visible";

  // Scans 1849..2007: the end of the route, back along the first half's path.
  ExpectRevisit(f, 1849, 2008);
  const StretchResult b = Localize(f, 1849, 2008);
  // Measured: median 0.020 m, mean 0.025 m, every frame tracking; dead reckoning 22.8 m off.
  EXPECT_LT(Median(b.err_m), 0.05);
  EXPECT_GE(b.tracking, 0.95 * b.err_m.size());
  EXPECT_EQ(b.lost, 0);
  EXPECT_GT(b.dead_reckoning_end_m, 0.5);
}

// The lower CARMEN acceptance threshold still does not take a wrong start for tracking: 8 m off
// (across and along the path) with a confident sigma, the tracker rejects the matches, is lost
// after lost_after frames, and then tries to relocalize by branch and bound over at least 10 m
// around its dead reckoning (a pose is taken when two consecutive attempts agree). Measured: from
// 1849 relocalized after 20 frames (10 tracking, none more than 1 m off), from 1242 not within
// the 30 frames (0 tracking).
TEST(FreiburgLocalization, AWrongInitialPoseIsNotReportedAsTracking) {
  if (!fs::exists(FreiburgLog())) GTEST_SKIP() << "no CARMEN data";
  const Freiburg& f = Log();
  for (const auto& [first, dx, dy] : {std::tuple{1849, 4.0, 6.93}, std::tuple{1242, -5.0, 5.0}}) {
    const StretchResult r = Localize(f, first, first + 30, dx, dy);
    EXPECT_LE(r.tracking_far, 3) << "frames from " << first << " reported as tracking > 1 m off";
    EXPECT_GT(r.lost, 0) << "lost after lost_after degraded frames";
  }
}

}  // namespace
}  // namespace gridloc
