// FMT map matching (Rohde §IV-A) on the small simulated run (map changes included) against the
// map of its mapping run: from predictions up to 0.5 m and 1 deg off, the match recovers the
// true pose within centimetres, its reported covariance is not overconfident, and its heading
// does not follow the prediction's.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>

#include "gridloc/error.hpp"
#include "gridloc/fmt_matcher.hpp"
#include "gridloc/localizer.hpp"
#include "gridloc/map_manager.hpp"
#include "gridloc/map_store.hpp"
#include "tests/support/inputs.hpp"
#include "tests/support/sim_run.hpp"

namespace gridloc {
namespace {

constexpr double kDeg = M_PI / 180.0;

double Percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[std::min(v.size() - 1, static_cast<size_t>(q * v.size()))];
}

TEST(FmtMatching, RecoversTheTruePoseOnTheSmallRun) {
  testing::SimRun& run = testing::SimulatedRun("small", 1, true);
  const Dataset& ds = *run.localization;
  const Engine engine(EngineOptions{"cpu", "", ""});
  MapManager maps(MapStore::Open(run.dir + "/map"));
  const char* env = std::getenv("GRIDLOC_FMT_FRAMES");
  const int frames = env ? std::max(1, std::atoi(env)) : 20;
  const bool verbose = std::getenv("GRIDLOC_FMT_VERBOSE") != nullptr;
  FmtMatchOptions o;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> off(-0.5, 0.5), turn(-1.0 * kDeg, 1.0 * kDeg);
  std::vector<double> err_m, err_deg, nees, peaks;
  for (int t = 0; t < frames; ++t) {
    const int k = static_cast<int>((t + 0.5) * ds.size() / frames);
    const Pose2& truth = run.truth[k];
    const Pose2 pred{truth.x + off(rng), truth.y + off(rng), truth.yaw + turn(rng)};
    const WeightedCloud cloud = engine.WeightPoints(ds.ReadScan(k), ds.DefaultWeighting());
    const SubmapResult sub = maps.Submap(pred.x, pred.y, 0.5 * o.image_size * 0.1 + 1.0);
    const FmtMatch m = MatchFmt(engine, cloud, sub.grid, pred, o);
    // The localizer's lighter submap (values and weight sums as floats) gives the same match:
    // the weight sums round to floats, which moves the peak by float noise only.
    if (t < 3) {
      const SubmapValues cells =
          maps.SubmapCellValues(pred.x, pred.y, 0.5 * o.image_size * 0.1 + 1.0, true);
      const FmtMatch mc = MatchFmt(engine, cloud, cells, pred, o);
      EXPECT_NEAR(mc.pose.x, m.pose.x, 1e-4);
      EXPECT_NEAR(mc.pose.y, m.pose.y, 1e-4);
      EXPECT_NEAR(mc.pose.yaw, m.pose.yaw, 1e-6);
      EXPECT_NEAR(mc.registration.peak, m.registration.peak, 1e-4);
      EXPECT_NEAR(mc.map_mass, m.map_mass, 1e-5 * m.map_mass);
      if (t == 0) {
        // The structure term's scales must be finite and >= 0; 0 leaves it out.
        for (const double bad : {-1.0, std::nan("")}) {
          FmtMatchOptions b = o;
          b.points_sigma_m = bad;
          EXPECT_EQ(testing::ErrorCodeOf([&] { MatchFmt(engine, cloud, sub.grid, pred, b); }),
                    ErrorCode::kInvalidArgument);
          b = o;
          b.points_sigma_rad = bad;
          EXPECT_EQ(testing::ErrorCodeOf([&] { MatchFmt(engine, cloud, sub.grid, pred, b); }),
                    ErrorCode::kInvalidArgument);
        }
        for (const double bad : {-0.1, 4.5, std::nan("")}) {  // the scan's splat, cells
          FmtMatchOptions b = o;
          b.splat_sigma = bad;
          EXPECT_EQ(testing::ErrorCodeOf([&] { MatchFmt(engine, cloud, sub.grid, pred, b); }),
                    ErrorCode::kInvalidArgument);
        }
        FmtMatchOptions without = o;
        without.points_sigma_m = without.points_sigma_rad = 0.0;
        const FmtMatch w = MatchFmt(engine, cloud, sub.grid, pred, without);
        EXPECT_EQ(w.pose.x, m.pose.x) << "the term changes the covariance only";
        EXPECT_LT(w.covariance(0, 0), m.covariance(0, 0));
        EXPECT_LT(w.covariance(2, 2), m.covariance(2, 2));
      }
      if (t == 0) {  // without its weight sums only the value channel works
        const SubmapValues values =
            maps.SubmapCellValues(pred.x, pred.y, 0.5 * o.image_size * 0.1 + 1.0);
        EXPECT_EQ(testing::ErrorCodeOf([&] { MatchFmt(engine, cloud, values, pred, o); }),
                  ErrorCode::kInvalidArgument);
        FmtMatchOptions by_value = o;
        by_value.map_channel = GridChannel::kValue;
        const FmtMatch mv = MatchFmt(engine, cloud, values, pred, by_value);
        const FmtMatch gv = MatchFmt(engine, cloud, sub.grid, pred, by_value);
        EXPECT_EQ(mv.pose.x, gv.pose.x) << "the same values, the same image";
        EXPECT_EQ(mv.pose.y, gv.pose.y);
        SubmapValues broken = values;
        broken.value.pop_back();
        EXPECT_EQ(testing::ErrorCodeOf([&] { MatchFmt(engine, cloud, broken, pred, by_value); }),
                  ErrorCode::kInvalidArgument);
      }
    }
    const double ex = m.pose.x - truth.x, ey = m.pose.y - truth.y;
    const double eyaw = std::remainder(m.pose.yaw - truth.yaw, 2 * M_PI);
    err_m.push_back(std::hypot(ex, ey));
    err_deg.push_back(std::fabs(eyaw) / kDeg);
    peaks.push_back(m.registration.peak);
    const Eigen::Vector3d e(ex, ey, eyaw);
    nees.push_back(e.dot(m.covariance.ldlt().solve(e)));
    if (verbose)
      std::printf(
          "frame %4d: err %.3f m %.3f deg  peak %.3f psr %.1f rotpeak %.3f  sig %.3f %.3f m "
          "%.3f deg  nees %.2f  pts %d\n",
          k, err_m.back(), err_deg.back(), m.registration.peak, m.registration.psr,
          m.registration.rotation_peak, std::sqrt(m.covariance(0, 0)),
          std::sqrt(m.covariance(1, 1)), std::sqrt(m.covariance(2, 2)) / kDeg, nees.back(),
          m.points);
  }
  std::printf(
      "FMT matching, %d frames: error median %.3f m / %.3f deg, p90 %.3f m / %.3f deg, max %.3f m "
      "/ %.3f deg; NEES median %.2f p90 %.2f; peak min %.3f median %.3f\n",
      frames, Percentile(err_m, 0.5), Percentile(err_deg, 0.5), Percentile(err_m, 0.9),
      Percentile(err_deg, 0.9), Percentile(err_m, 1.0), Percentile(err_deg, 1.0),
      Percentile(nees, 0.5), Percentile(nees, 0.9), Percentile(peaks, 0.0), Percentile(peaks, 0.5));
  // The correlation gate's calibration: the same frames matched from predictions 4 m off, so
  // that the truth lies outside the +-1.5 m search window and every match is wrong.
  std::vector<double> wrong_peaks;
  std::uniform_real_distribution<double> dir(-M_PI, M_PI);
  for (int t = 0; t < frames; ++t) {
    const int k = static_cast<int>((t + 0.5) * ds.size() / frames);
    const Pose2& truth = run.truth[k];
    const double a = dir(rng);
    const Pose2 pred{truth.x + 4.0 * std::cos(a), truth.y + 4.0 * std::sin(a), truth.yaw};
    const WeightedCloud cloud = engine.WeightPoints(ds.ReadScan(k), ds.DefaultWeighting());
    const SubmapResult sub = maps.Submap(pred.x, pred.y, 0.5 * o.image_size * 0.1 + 1.0);
    wrong_peaks.push_back(MatchFmt(engine, cloud, sub.grid, pred, o).registration.peak);
  }
  const double gate = LocalizerOptions{}.integrity.min_quality;
  std::printf(
      "correlation peaks: right %.3f..%.3f (median %.3f), wrong %.3f..%.3f (median %.3f); "
      "gate %.3f\n",
      Percentile(peaks, 0.0), Percentile(peaks, 1.0), Percentile(peaks, 0.5),
      Percentile(wrong_peaks, 0.0), Percentile(wrong_peaks, 1.0), Percentile(wrong_peaks, 0.5),
      gate);
  EXPECT_GT(Percentile(peaks, 0.0), gate) << "the gate refuses a right match";
  EXPECT_LT(Percentile(wrong_peaks, 0.6), gate) << "the gate passes most wrong matches";
  EXPECT_LT(Percentile(err_m, 0.5), 0.05);
  EXPECT_LT(Percentile(err_deg, 0.5), 0.05);
  EXPECT_LT(Percentile(err_m, 0.9), 0.15);
  // Not overconfident: at most a tenth of the matches beyond the 99 % quantile of the NEES of a
  // consistent 3-dof estimate (chi-square, 11.34). With the heading floored at 0.005 deg, 6 of
  // these 20 were (NEES up to 434: errors of 0.11-0.18 deg at sigmas of 0.008-0.012 deg).
  const auto beyond = std::count_if(nees.begin(), nees.end(), [](double v) { return v > 11.34; });
  EXPECT_LE(beyond, frames / 10) << "of " << frames << " matches beyond the NEES 99 % quantile";
}

// The localizer's narrowest rotation window (+-0.5 deg, one step each side), from predictions at
// the true position turned by -0.3, 0 and +0.3 deg: the matched heading is the same from all
// three. With the scan's image resampled for each rotation tried, the rotations near the
// prediction's correlated best (resampling attenuates fine structure at any rotation but 0)
// and the match corrected about half of a 0.3 deg error: headings 0.3 deg apart.
TEST(FmtMatching, TheHeadingDoesNotFollowThePrediction) {
  testing::SimRun& run = testing::SimulatedRun("small", 1, true);
  const Dataset& ds = *run.localization;
  const Engine engine(EngineOptions{"cpu", "", ""});
  MapManager maps(MapStore::Open(run.dir + "/map"));
  FmtMatchOptions o;
  o.fmt.max_rotation = o.fmt.rotation_step = 0.5 * kDeg;
  o.max_shift_m = 0.5;
  constexpr int kFrames = 12;
  std::vector<double> spread_deg, err_deg;
  for (int t = 0; t < kFrames; ++t) {
    const int k = static_cast<int>((t + 0.5) * ds.size() / kFrames);
    const Pose2& truth = run.truth[k];
    const WeightedCloud cloud = engine.WeightPoints(ds.ReadScan(k), ds.DefaultWeighting());
    const SubmapValues cells =
        maps.SubmapCellValues(truth.x, truth.y, 0.5 * o.image_size * 0.1 + 1.0, true);
    double lo = 1e9, hi = -1e9;
    for (const double turn : {-0.3, 0.0, 0.3}) {
      const Pose2 pred{truth.x, truth.y, truth.yaw + turn * kDeg};
      const double e =
          std::remainder(MatchFmt(engine, cloud, cells, pred, o).pose.yaw - truth.yaw, 2 * M_PI) /
          kDeg;
      lo = std::min(lo, e);
      hi = std::max(hi, e);
      err_deg.push_back(std::fabs(e));
    }
    spread_deg.push_back(hi - lo);
  }
  std::printf(
      "heading from predictions 0.3 deg either side: spread median %.4f max %.4f deg; error "
      "median %.4f p90 %.4f deg\n",
      Percentile(spread_deg, 0.5), Percentile(spread_deg, 1.0), Percentile(err_deg, 0.5),
      Percentile(err_deg, 0.9));
  EXPECT_LT(Percentile(spread_deg, 0.5), 0.05);
  EXPECT_LT(Percentile(spread_deg, 1.0), 0.1);
  EXPECT_LT(Percentile(err_deg, 0.5), 0.03);
}

}  // namespace
}  // namespace gridloc
