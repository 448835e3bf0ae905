// CUSUM (Rohde eq. 5-6), the map-match integrity monitor (Rohde §IV-C) and the Kalman updates of
// the pose estimate: alarms on an injected step, quiet on clean data, refused matches leave the
// reference alone, fusion shrinks the covariance and lands between prediction and measurement.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "gridloc/error.hpp"
#include "gridloc/integrity.hpp"
#include "gridloc/pose_filter.hpp"
#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

using testing::ErrorCodeOf;

TEST(Cusum, AlarmsOnAnInjectedStepAndStaysQuietOnCleanData) {
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 0.01);
  for (int trial = 0; trial < 20; ++trial) {
    CusumTest test(0.2);
    int first_alarm = -1;
    for (int k = 0; k < 400; ++k) {
      // |N(0, 0.01)| residuals, then a step of 0.1 from sample 300 on.
      const double s = std::fabs(noise(rng)) + (k >= 300 ? 0.1 : 0.0);
      if (test.Add(s, 0.05, k) && first_alarm < 0) first_alarm = k;
    }
    ASSERT_GE(first_alarm, 300) << "false alarm on clean data, trial " << trial;
    // g grows by about 0.1 + 0.008 - 0.05 per sample: above 0.2 after 4 samples.
    EXPECT_LE(first_alarm, 305);
    EXPECT_GE(test.change_sample(), 295);
    EXPECT_LE(test.change_sample(), 300) << "the change time is where g last was 0";
  }
}

TEST(Cusum, RefusesBadArguments) {
  EXPECT_EQ(ErrorCodeOf([] { CusumTest t(0.0); }), ErrorCode::kInvalidArgument);
  CusumTest t(1.0);
  EXPECT_EQ(ErrorCodeOf([&] { t.Add(-1.0, 0.1, 0); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(ErrorCodeOf([&] { t.Add(NAN, 0.1, 0); }), ErrorCode::kInvalidArgument);
}

// A straight drive at 1 m per step with noisy matches; some replaced by wrong ones.
TEST(IntegrityMonitor, RejectsJumpsOfHalfAMetreAndKeepsGoodMatches) {
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0.0, 0.01), yaw_noise(0.0, 0.0005);
  std::uniform_real_distribution<double> dist(0.5, 5.0), dir(-M_PI, M_PI), u01(0.0, 1.0);
  IntegrityOptions o;
  o.min_quality = 0.2;
  IntegrityMonitor monitor(o);
  int good = 0, good_refused = 0, bad = 0, bad_refused = 0;
  for (int k = 0; k < 2000; ++k) {
    Pose2 z{1.0 * k + noise(rng), noise(rng), yaw_noise(rng)};
    const bool wrong = k > 0 && u01(rng) < 0.1;
    if (wrong) {
      const double d = dist(rng), a = dir(rng);
      z.x += d * std::cos(a);
      z.y += d * std::sin(a);
    }
    // The odometry from the reference's stamp: straight ahead, 1 m per second, 1 % sigma.
    const double dt = k - monitor.reference_stamp();
    const IntegrityCheck c = monitor.Check(z, k, 0.5, Pose2{dt, 0.0, 0.0}, 0.01 * dt, 0.0002 * dt);
    if (k == 0) {
      EXPECT_EQ(c.verdict, IntegrityVerdict::kFirst);
      continue;
    }
    (wrong ? bad : good) += 1;
    (wrong ? bad_refused : good_refused) += !c.accepted();
    if (!c.accepted()) {
      EXPECT_FALSE(c.reason.empty());
    }
  }
  EXPECT_GE(bad_refused, bad * 99 / 100) << bad_refused << " of " << bad;
  EXPECT_LE(good_refused, good / 100) << good_refused << " of " << good;
  EXPECT_EQ(monitor.refused(), bad_refused + good_refused);
}

TEST(IntegrityMonitor, GatesLowCorrelationAndAlarmsOnHeading) {
  IntegrityOptions o;
  o.min_quality = 0.2;
  IntegrityMonitor m(o);
  EXPECT_EQ(m.Check({0, 0, 0}, 0.0, 0.1, {}, 0, 0).verdict, IntegrityVerdict::kLowQuality);
  EXPECT_FALSE(m.has_reference()) << "a gated match does not become the reference";
  EXPECT_EQ(m.Check({0, 0, 0}, 0.0, 0.5, {}, 0, 0).verdict, IntegrityVerdict::kFirst);
  const IntegrityCheck turned = m.Check({1, 0, 0.05}, 1.0, 0.5, {1, 0, 0}, 0.0, 0.0);
  EXPECT_EQ(turned.verdict, IntegrityVerdict::kHeadingAlarm) << turned.reason;
  EXPECT_DOUBLE_EQ(m.reference_stamp(), 0.0) << "a refused match leaves the reference";
  EXPECT_EQ(m.Check({1, 0, 0}, 1.0, 0.5, {1, 0, 0}, 0.0, 0.0).verdict, IntegrityVerdict::kAccepted);
  IntegrityOptions bad;
  bad.delta_m = -1.0;
  EXPECT_EQ(ErrorCodeOf([&] { IntegrityMonitor x(bad); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(ErrorCodeOf([&] {
              m.Check({NAN, 0, 0}, 2.0, 0.5, {}, 0, 0);
            }),
            ErrorCode::kInvalidArgument);
}

// A reference match 1 deg off in heading: every right match after it is refused against it, its
// residual growing with the distance. Re-anchored on one of them, the next is accepted, checked
// against that one with the statistics at 0; the re-anchoring is not counted as a check.
TEST(IntegrityMonitor, ReanchoredOnARefusedMatchChecksAgainstIt) {
  IntegrityMonitor m;
  const double off = 1.0 * M_PI / 180.0;
  EXPECT_EQ(m.Check({0, 0, off}, 0.0, 1.0, {}, 0, 0).verdict, IntegrityVerdict::kFirst);
  // Straight ahead at 10 m per second: the odometry, in the (wrong) reference's frame, is
  // straight along its heading, 0.17 m to the side of the truth per second.
  for (int k = 2; k <= 4; ++k) {
    const IntegrityCheck c = m.Check({10.0 * k, 0, 0}, k, 1.0, {10.0 * k, 0, 0}, 0.01, 0.0);
    EXPECT_FALSE(c.accepted()) << "step " << k;
    EXPECT_NEAR(c.residual_m, 10.0 * k * std::sin(off), 0.01 * k);
  }
  const int64_t checked = m.checked();
  m.Reanchor({40.0, 0, 0}, 4.0);
  EXPECT_EQ(m.checked(), checked);
  EXPECT_DOUBLE_EQ(m.reference_stamp(), 4.0);
  const IntegrityCheck c = m.Check({50.0, 0.01, 0}, 5.0, 1.0, {10.0, 0, 0}, 0.01, 0.0);
  EXPECT_EQ(c.verdict, IntegrityVerdict::kAccepted) << c.reason;
  EXPECT_NEAR(c.residual_m, 0.01, 1e-9);
  EXPECT_DOUBLE_EQ(c.g_m, 0.0);
  EXPECT_EQ(ErrorCodeOf([&] { m.Reanchor({NAN, 0, 0}, 5.0); }), ErrorCode::kInvalidArgument);
}

TEST(KalmanUpdate, FusesLikeTheInformationFormAndWrapsTheHeading) {
  PoseEstimate e{{1.0, 2.0, M_PI - 0.01}, Eigen::Vector3d(0.04, 0.09, 0.001).asDiagonal()};
  const Eigen::Matrix3d R = Eigen::Vector3d(0.04, 0.01, 0.001).asDiagonal();
  const Pose2 z{1.2, 2.0, -M_PI + 0.01};  // 0.02 rad further, across the wrap
  const double d2 = KalmanUpdatePose(&e, z, R);
  EXPECT_NEAR(e.pose.x, 1.1, 1e-12);  // equal variances: the midpoint
  EXPECT_NEAR(e.pose.y, 2.0, 1e-12);
  EXPECT_NEAR(std::remainder(e.pose.yaw - M_PI, 2 * M_PI), 0.0, 1e-12);  // midpoint of the wrap
  EXPECT_NEAR(e.covariance(0, 0), 0.02, 1e-12);
  EXPECT_NEAR(e.covariance(1, 1), 0.09 * 0.01 / 0.1, 1e-12);
  EXPECT_NEAR(d2, 0.04 / 0.08 + 0.0004 / 0.002, 1e-9);
  const double g = KalmanUpdatePosition(&e, 1.1, 2.0, Eigen::Matrix2d::Identity() * 0.02);
  EXPECT_NEAR(g, 0.0, 1e-12);
  EXPECT_NEAR(e.covariance(0, 0), 0.01, 1e-12);
  Eigen::Matrix3d not_pd = Eigen::Matrix3d::Identity();
  not_pd(2, 2) = -1.0;
  EXPECT_EQ(ErrorCodeOf([&] { KalmanUpdatePose(&e, z, not_pd); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(ErrorCodeOf([&] {
              KalmanUpdatePose(&e, {NAN, 0, 0}, R);
            }),
            ErrorCode::kInvalidArgument);
}

// The heading as a consider state: the position takes the optimal gain, the heading and its
// variance stay, their covariance shrinks with the position's (Joseph form with that gain).
TEST(KalmanUpdate, APositionFixCanKeepTheHeading) {
  Eigen::Matrix3d P;
  P << 0.04, 0.0, 0.002,  //
      0.0, 0.09, 0.0,     //
      0.002, 0.0, 0.001;
  PoseEstimate full{{1.0, 2.0, 0.3}, P}, kept{{1.0, 2.0, 0.3}, P};
  const Eigen::Matrix2d R = Eigen::Matrix2d::Identity() * 0.04;
  const double d_full = KalmanUpdatePosition(&full, 1.2, 2.0, R);
  const double d_kept = KalmanUpdatePositionKeepingHeading(&kept, 1.2, 2.0, R);
  EXPECT_NEAR(d_kept, d_full, 1e-12);
  EXPECT_NEAR(kept.pose.x, 1.1, 1e-12);  // equal variances: the midpoint, as the full update
  EXPECT_NEAR(kept.pose.x, full.pose.x, 1e-12);
  EXPECT_NEAR(kept.pose.y, 2.0, 1e-12);
  EXPECT_NE(full.pose.yaw, 0.3) << "the full update turns the heading through the covariance";
  EXPECT_EQ(kept.pose.yaw, 0.3);
  EXPECT_NEAR(kept.covariance(2, 2), 0.001, 1e-15);
  EXPECT_LT(full.covariance(2, 2), 0.001);
  EXPECT_NEAR(kept.covariance(0, 0), 0.02, 1e-12);
  EXPECT_NEAR(kept.covariance(0, 2), 0.5 * 0.002, 1e-12);  // (1 - K) P_x,yaw with K = 1/2
  EXPECT_EQ(ErrorCodeOf([&] { KalmanUpdatePositionKeepingHeading(&kept, NAN, 0.0, R); }),
            ErrorCode::kInvalidArgument);
}

TEST(KalmanUpdate, FusedIncrementsWeighByInformation) {
  const Eigen::Matrix3d ca = Eigen::Vector3d(0.01, 0.04, 0.001).asDiagonal();
  const Eigen::Matrix3d cb = Eigen::Vector3d(0.03, 0.04, 0.003).asDiagonal();
  Eigen::Matrix3d cov;
  // Headings on both sides of the wrap: the mean lies between them, not at 0.
  const Pose2 u = FuseIncrements({1.0, 0.0, M_PI - 0.02}, ca, {1.4, 0.2, -M_PI + 0.02}, cb, &cov);
  EXPECT_NEAR(u.x, 1.1, 1e-12);  // weights 3 : 1
  EXPECT_NEAR(u.y, 0.1, 1e-12);  // 1 : 1
  EXPECT_NEAR(std::remainder(u.yaw - (M_PI - 0.01), 2 * M_PI), 0.0, 1e-12);
  EXPECT_NEAR(cov(0, 0), 0.0075, 1e-12);
  EXPECT_NEAR(cov(1, 1), 0.02, 1e-12);
  EXPECT_EQ(ErrorCodeOf([&] {
              FuseIncrements({NAN, 0, 0}, ca, {}, cb, &cov);
            }),
            ErrorCode::kInvalidArgument);
}

}  // namespace
}  // namespace gridloc
