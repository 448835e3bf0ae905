// Motion model (Guo eqs. 6-8) on synthetic streams: exact increments on straight and circular
// motion, composition, covariance growth, missing data reported, time going backwards refused.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <random>

#include "gridloc/error.hpp"
#include "gridloc/motion_model.hpp"
#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

// 100 Hz streams of constant speed v (m/s) and yaw rate w (rad/s) over [0, duration].
MotionModel Constant(double v, double w, double duration = 5.0, double rate_hz = 100.0,
                     const MotionModelOptions& options = {}) {
  std::vector<OdometrySample> odo;
  std::vector<ImuSample> imu;
  const int n = static_cast<int>(std::lround(duration * rate_hz));
  for (int k = 0; k <= n; ++k) {
    const double t = k / rate_hz;
    odo.push_back({t, v * t, v});
    imu.push_back({t, w});
  }
  return MotionModel(odo, imu, options);
}

TEST(MotionModel, StraightMotionIsExact) {
  const MotionModel m = Constant(8.0, 0.0);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0.0, 4.9);
  for (int t = 0; t < 20; ++t) {
    double t0 = u(rng), t1 = u(rng);
    if (t1 < t0) std::swap(t0, t1);
    const MotionIncrement inc = m.Increment(t0, t1);
    EXPECT_EQ(inc.status, MotionStatus::kOk) << inc.reason;
    EXPECT_NEAR(inc.distance_m, 8.0 * (t1 - t0), 1e-9);
    EXPECT_NEAR(inc.dx, 8.0 * (t1 - t0), 1e-9);
    EXPECT_NEAR(inc.dy, 0.0, 1e-12);
    EXPECT_NEAR(inc.dyaw, 0.0, 1e-12);
  }
}

// An integrating gyro's samples (each the mean rate over the 10 ms before its stamp, as the
// simulator's imu.csv) through a turn whose rate ramps from 0 to 1 rad/s over 1 s: as interval
// means the heading change is exact over any span; taken as instantaneous rates it lags by
// dt / 2 times the rate's change (5 ms x 1 rad/s = 0.29 deg at the end of the ramp).
TEST(MotionModel, IntervalMeanYawRatesAreIntegratedExactly) {
  const double dt = 0.01;
  const auto heading = [](double t) { return 0.5 * t * t; };  // rate t rad/s
  std::vector<OdometrySample> odo;
  std::vector<ImuSample> imu;
  for (int k = 0; k <= 100; ++k) {
    const double t = k * dt;
    odo.push_back({t, 5.0 * t, 5.0});
    imu.push_back({t, k == 0 ? 0.0 : (heading(t) - heading(t - dt)) / dt});
  }
  MotionModelOptions means;
  means.yaw_rate_samples = YawRateSamples::kIntervalMeans;
  const MotionModel m(odo, imu, means), trapezoid(odo, imu);
  for (const auto& [t0, t1] :
       {std::pair{0.0, 1.0}, std::pair{0.2, 0.7}, std::pair{0.013, 0.4571}}) {
    SCOPED_TRACE(std::to_string(t0) + " .. " + std::to_string(t1));
    // Within a sample's interval the mean rate holds: the heading there is the piecewise-linear
    // interpolation of the sampled headings.
    const auto sampled = [&](double t) {
      const int k = static_cast<int>(std::floor(t / dt + 1e-9));
      const double a = heading(k * dt), b = heading((k + 1) * dt);
      return a + (b - a) * (t - k * dt) / dt;
    };
    const double truth = sampled(t1) - sampled(t0);
    const MotionIncrement inc = m.Increment(t0, t1);
    EXPECT_EQ(inc.status, MotionStatus::kOk) << inc.reason;
    EXPECT_NEAR(inc.dyaw, truth, 1e-12);
    EXPECT_NEAR(trapezoid.Increment(t0, t1).dyaw - truth, -0.5 * dt * (t1 - t0), 1e-4);
  }
}

// A gyro that reads b too high and wheels that read 1 / k of the distance, on a straight drive
// and on a circle: with the correction {b, k} the increment over 20 s is the true one, x and y
// included. Taking b out of the total yaw change alone, after the integration, leaves the path
// integrated along the biased heading: v / b (1 - cos b T) to the side on the straight drive
// (10.5 m of 200 m at 0.3 deg/s).
TEST(MotionModel, KnownGyroBiasAndDistanceScaleAreTakenOutAlongThePath) {
  const double b = 0.3 * M_PI / 180.0, k = 1.02, v = 10.0, duration = 20.0;
  for (double w : {0.0, 0.2}) {
    SCOPED_TRACE("true yaw rate " + std::to_string(w));
    std::vector<OdometrySample> odo;
    std::vector<ImuSample> imu;
    for (int i = 0; i <= 2000; ++i) {
      const double t = 0.01 * i;
      odo.push_back({t, v * t / k, v / k});
      imu.push_back({t, w + b});
    }
    const MotionModel m(odo, imu);
    const MotionIncrement inc = m.Increment(0.0, duration, MotionNoise{}, MotionCorrection{b, k});
    EXPECT_EQ(inc.status, MotionStatus::kOk) << inc.reason;
    const double th = w * duration;
    EXPECT_NEAR(inc.distance_m, v * duration, 1e-9);
    EXPECT_NEAR(inc.dyaw, th, 1e-12);
    EXPECT_NEAR(inc.dx, w == 0.0 ? v * duration : v / w * std::sin(th), 1e-9);
    EXPECT_NEAR(inc.dy, w == 0.0 ? 0.0 : v / w * (1.0 - std::cos(th)), 1e-9);
    // The same covariance as the true streams' increment (the corrected totals').
    std::vector<OdometrySample> true_odo = odo;
    std::vector<ImuSample> true_imu = imu;
    for (OdometrySample& o : true_odo) {
      o.distance_m *= k;
      o.speed_mps *= k;
    }
    for (ImuSample& s : true_imu) s.yaw_rate -= b;
    const MotionIncrement truth = MotionModel(true_odo, true_imu).Increment(0.0, duration);
    EXPECT_LT((inc.covariance - truth.covariance).norm(), 1e-9 * truth.covariance.norm());
    if (w == 0.0) {
      const MotionIncrement raw = m.Increment(0.0, duration);
      EXPECT_NEAR(k * raw.dy, v / b * (1.0 - std::cos(b * duration)), 1e-6);
    }
  }
  // Over missing IMU data the rate stays 0: no gyro, no gyro bias.
  std::vector<OdometrySample> odo;
  std::vector<ImuSample> imu;
  for (int i = 0; i <= 500; ++i) {
    odo.push_back({0.01 * i, 0.1 * i, 10.0});
    if (i <= 100 || i >= 400) imu.push_back({0.01 * i, b});
  }
  const MotionModel gappy(odo, imu);
  const MotionIncrement gap = gappy.Increment(0.0, 5.0, MotionNoise{}, MotionCorrection{b, 1.0});
  EXPECT_EQ(gap.status, MotionStatus::kDegraded);
  EXPECT_NEAR(gap.missing_imu_s, 3.0, 1e-9);
  EXPECT_NEAR(gap.dyaw, 0.0, 1e-12);
  EXPECT_THROW(gappy.Increment(0.0, 1.0, MotionNoise{}, MotionCorrection{NAN, 1.0}), Error);
}

TEST(MotionModel, CircularMotionIsExact) {
  for (double w : {0.5, -0.8}) {
    const double v = 10.0, radius = v / w;
    const MotionModel m = Constant(v, w);
    for (const auto& [t0, t1] :
         {std::pair{0.3, 2.7}, std::pair{1.005, 1.105}, std::pair{0.0, 5.0}}) {
      const MotionIncrement inc = m.Increment(t0, t1);
      const double th = w * (t1 - t0);
      SCOPED_TRACE("w " + std::to_string(w) + " from " + std::to_string(t0));
      EXPECT_EQ(inc.status, MotionStatus::kOk);
      EXPECT_NEAR(inc.dyaw, th, 1e-9);
      EXPECT_NEAR(inc.dx, radius * std::sin(th), 1e-9);
      EXPECT_NEAR(inc.dy, radius * (1.0 - std::cos(th)), 1e-9);
    }
    // Composing frame increments gives the whole arc.
    Pose2 p{1.0, -2.0, 0.4};
    for (int k = 0; k < 40; ++k) p = ComposePose(p, m.Increment(0.1 * k, 0.1 * (k + 1)));
    const Pose2 whole = ComposePose(Pose2{1.0, -2.0, 0.4}, m.Increment(0.0, 4.0));
    EXPECT_NEAR(p.x, whole.x, 1e-9);
    EXPECT_NEAR(p.y, whole.y, 1e-9);
    EXPECT_NEAR(WrapAngle(p.yaw - whole.yaw), 0.0, 1e-9);
  }
}

TEST(MotionModel, YawIsTheTrapezoidalIntegral) {
  // A yaw rate linear in time: the trapezoid is exact, also between samples.
  std::vector<OdometrySample> odo;
  std::vector<ImuSample> imu;
  for (int k = 0; k <= 300; ++k) {
    const double t = 0.01 * k;
    odo.push_back({t, 5.0 * t + 0.5 * t * t, 5.0 + t});
    imu.push_back({t, 0.2 - 0.1 * t});
  }
  const MotionModel m(odo, imu);
  const double t0 = 0.123, t1 = 2.456;
  const MotionIncrement inc = m.Increment(t0, t1);
  const auto yaw = [](double t) { return 0.2 * t - 0.05 * t * t; };
  EXPECT_NEAR(inc.dyaw, yaw(t1) - yaw(t0), 1e-12);
  // The distance is interpolated linearly between samples (quadratic truth: within v' dt^2/8).
  EXPECT_NEAR(inc.distance_m, (5.0 * t1 + 0.5 * t1 * t1) - (5.0 * t0 + 0.5 * t0 * t0), 2e-5);
}

TEST(MotionModel, CovarianceGrowsWithDistanceAndYaw) {
  const MotionModel straight = Constant(10.0, 0.0), turning = Constant(10.0, 0.6);
  const MotionIncrement a = straight.Increment(0.0, 1.0), b = straight.Increment(0.0, 2.0);
  EXPECT_GT(b.covariance(0, 0), a.covariance(0, 0));
  EXPECT_GT(b.covariance(1, 1), a.covariance(1, 1));
  EXPECT_GT(b.covariance(2, 2), a.covariance(2, 2));
  EXPECT_GT(turning.Increment(0.0, 1.0).covariance(2, 2), a.covariance(2, 2));
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(b.covariance);
  EXPECT_GT(eig.eigenvalues().minCoeff(), 0.0);
  // Stopped: only the time-driven yaw terms remain.
  const MotionIncrement still = Constant(0.0, 0.0).Increment(0.0, 1.0);
  EXPECT_NEAR(still.covariance(0, 0), 0.0, 1e-15);
  EXPECT_GT(still.covariance(2, 2), 0.0);
  // Propagated onto a pose: the heading uncertainty spreads across the direction of travel.
  const Eigen::Matrix3d p0 = Eigen::Vector3d(0.0, 0.0, 1e-4).asDiagonal();
  const Eigen::Matrix3d p1 = ComposeCovariance(Pose2{0, 0, 0}, p0, a);
  EXPECT_NEAR(p1(1, 1), a.covariance(1, 1) + 1e-4 * 100.0, 1e-9);
}

// A caller's noise in place of the model's changes the covariance alone: without the bias and
// scale terms, the heading variance of a straight second is the model's less (bias sigma dt)^2
// and the distance variance less (scale sigma ds)^2.
TEST(MotionModel, TheCovarianceCanComeFromTheCallersNoise) {
  const MotionModel m = Constant(10.0, 0.0);
  const MotionIncrement own = m.Increment(0.0, 1.0),
                        same = m.Increment(0.0, 1.0, m.options().noise);
  EXPECT_EQ(same.covariance, own.covariance);
  MotionNoise noise = m.options().noise;
  noise.yaw_rate_bias_sigma = 0.0;
  noise.distance_scale_sigma = 0.0;
  const MotionIncrement bare = m.Increment(0.0, 1.0, noise);
  EXPECT_EQ(bare.dx, own.dx);
  EXPECT_EQ(bare.dyaw, own.dyaw);
  const MotionNoise& n = m.options().noise;
  EXPECT_NEAR(own.covariance(2, 2) - bare.covariance(2, 2), std::pow(n.yaw_rate_bias_sigma, 2),
              1e-15);
  EXPECT_NEAR(own.covariance(0, 0) - bare.covariance(0, 0),
              std::pow(n.distance_scale_sigma * 10.0, 2), 1e-9);
}

TEST(MotionModel, MissingDataIsReportedNotHidden) {
  const MotionModel m = Constant(10.0, 0.1, 2.0);
  const MotionIncrement ok = m.Increment(1.0, 1.5);
  EXPECT_EQ(ok.status, MotionStatus::kOk);
  EXPECT_TRUE(ok.reason.empty());
  // Beyond the end of both streams.
  const MotionIncrement past = m.Increment(1.9, 2.4);
  EXPECT_EQ(past.status, MotionStatus::kDegraded);
  EXPECT_NEAR(past.missing_odometry_s, 0.4, 1e-9);
  EXPECT_NEAR(past.missing_imu_s, 0.4, 1e-9);
  EXPECT_NEAR(past.distance_m, 5.0, 1e-9) << "extrapolated with the last speed";
  EXPECT_FALSE(past.reason.empty());
  EXPECT_GT(past.covariance(0, 0), 100.0 * m.Increment(1.0, 1.5).covariance(0, 0));
  // A gap in the IMU stream.
  std::vector<ImuSample> imu;
  for (int k = 0; k <= 200; ++k)
    if (k < 50 || k > 120) imu.push_back({0.01 * k, 0.1});
  const MotionModel gappy(m.odometry(), imu);
  const MotionIncrement g = gappy.Increment(0.2, 1.5);
  EXPECT_EQ(g.status, MotionStatus::kDegraded);
  EXPECT_NEAR(g.missing_imu_s, 0.72, 1e-9);
  EXPECT_EQ(g.missing_odometry_s, 0.0);
  // No streams at all.
  const MotionIncrement none = MotionModel({}, {}).Increment(0.0, 0.1);
  EXPECT_EQ(none.status, MotionStatus::kDegraded);
  EXPECT_EQ(none.distance_m, 0.0);
  // A zero-length interval is a zero increment.
  const MotionIncrement zero = m.Increment(1.0, 1.0);
  EXPECT_EQ(zero.status, MotionStatus::kOk);
  EXPECT_EQ(zero.dx, 0.0);
}

TEST(MotionModel, RefusesTimeGoingBackwardsAndBadStreams) {
  const MotionModel m = Constant(10.0, 0.1, 2.0);
  EXPECT_EQ(testing::ErrorCodeOf([&] { m.Increment(1.0, 0.9); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(testing::ErrorCodeOf([&] { m.Increment(NAN, 0.9); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(testing::ErrorCodeOf([] {
              MotionModel({{0.1, 0, 0}, {0.0, 0, 0}}, {});
            }),
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(testing::ErrorCodeOf([] {
              MotionModel({}, {{0.0, NAN}});
            }),
            ErrorCode::kInvalidArgument);
  MotionModelOptions bad;
  bad.noise.distance_scale_sigma = -1.0;
  EXPECT_EQ(testing::ErrorCodeOf([&] { MotionModel({}, {}, bad); }), ErrorCode::kInvalidArgument);
}

TEST(MotionModel, WrapAngle) {
  EXPECT_NEAR(WrapAngle(3.0 * M_PI), M_PI, 1e-12);
  EXPECT_NEAR(WrapAngle(-M_PI), M_PI, 1e-12);
  EXPECT_NEAR(WrapAngle(0.1 - 4.0 * M_PI), 0.1, 1e-12);
}

}  // namespace
}  // namespace gridloc
