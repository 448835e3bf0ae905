// LiDAR odometry (Rohde §IV-B) on generated VLP-16 street scans: known planar motions between two
// sweeps (shifts along and across the street, turns of a few degrees either way) recovered as
// increments in the previous sensor frame, composition into a trajectory, the rejection of weak
// registrations in favour of the fallback increment, and bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

constexpr double kHeight = 1.8;

Pose2 Planar(const Eigen::Isometry3d& T) {
  return {T.translation().x(), T.translation().y(), std::atan2(T(1, 0), T(0, 0))};
}

Scan StreetScan(const Scene& scene, const Pose2& p, uint32_t seed) {
  return SimulateScan(scene, LidarModel{}, testing::PlanarPose(p.x, p.y, p.yaw, kHeight), seed);
}

class Odometry : public ::testing::TestWithParam<std::string> {
 protected:
  Engine engine_ = testing::MakeEngine(GetParam());
};

TEST_P(Odometry, RecoversKnownMotionsBetweenTwoStreetScans) {
  const Scene scene = Scene::Street(7);
  struct Case {
    Pose2 from, to;
  };
  // Shifts along and across the street, left and right turns of a few degrees.
  const Case cases[] = {{{-3.0, -1.5, 0.0}, {-1.8, -1.5, 0.0}},
                        {{-2.0, -1.5, 0.03}, {-0.9, -1.1, 0.03 + 3.0 * M_PI / 180}},
                        {{1.0, -2.0, -0.05}, {2.3, -2.4, -0.05 - 4.0 * M_PI / 180}},
                        {{0.0, -1.0, 0.1}, {-0.7, -1.3, 0.1 + 2.0 * M_PI / 180}}};
  double worst_t = 0.0, worst_r = 0.0;
  uint32_t seed = 11;
  for (const Case& c : cases) {
    LidarOdometry odo(engine_, testing::Vlp16Options(kHeight), {}, c.from);
    const OdometryStep s0 = odo.Process(StreetScan(scene, c.from, seed++));
    EXPECT_TRUE(s0.first);
    EXPECT_GT(s0.points, 1000);
    const OdometryStep s1 = odo.Process(StreetScan(scene, c.to, seed++));
    const Pose2 want = RelativePlanar(c.from, c.to);
    const double et = std::hypot(s1.increment.x - want.x, s1.increment.y - want.y);
    const double er = std::fabs(std::remainder(s1.increment.yaw - want.yaw, 2 * M_PI)) * 180 / M_PI;
    std::printf(
        "%s: want (%.3f, %.3f, %.2f deg) got (%.3f, %.3f, %.2f deg): error %.4f m %.4f deg, "
        "peak %.3f psr %.1f\n",
        GetParam().c_str(), want.x, want.y, want.yaw * 180 / M_PI, s1.increment.x, s1.increment.y,
        s1.increment.yaw * 180 / M_PI, et, er, s1.registration.peak, s1.registration.psr);
    EXPECT_FALSE(s1.first);
    EXPECT_FALSE(s1.degraded) << s1.reason;
    // Measured: at most 0.022 m and 0.08 deg.
    EXPECT_LT(et, 0.04);
    EXPECT_LT(er, 0.15);
    // The composed pose is the start followed by the increment.
    const Pose2 p = ComposePlanar(c.from, s1.increment);
    EXPECT_NEAR(odo.pose().x, p.x, 1e-9);
    EXPECT_NEAR(odo.pose().y, p.y, 1e-9);
    EXPECT_NEAR(odo.pose().yaw, p.yaw, 1e-9);
    EXPECT_NEAR(std::hypot(odo.pose().x - c.to.x, odo.pose().y - c.to.y), 0.0, 0.05);
    worst_t = std::max(worst_t, et);
    worst_r = std::max(worst_r, er);
  }
  std::printf("%s street pairs: worst translation error %.4f m, rotation %.4f deg\n",
              GetParam().c_str(), worst_t, worst_r);
}

TEST_P(Odometry, RejectsAWeakRegistrationAndUsesTheFallback) {
  // A peak of 1.5 is unreachable: every registration is rejected.
  LidarOdometryOptions o;
  o.min_peak = 1.5;
  LidarOdometry odo(engine_, testing::Vlp16Options(kHeight), o);
  odo.Process(testing::Vlp16StreetScan(3, 0.0));
  const Pose2 fallback{0.9, 0.01, 0.002};
  const OdometryStep s = odo.Process(testing::Vlp16StreetScan(3, 1.0), fallback);
  EXPECT_TRUE(s.degraded);
  EXPECT_NE(s.reason.find("correlation peak"), std::string::npos) << s.reason;
  EXPECT_EQ(s.increment.x, fallback.x);
  EXPECT_EQ(s.increment.yaw, fallback.yaw);
  EXPECT_NEAR(s.registered.x, 1.0, 0.05) << "the registration itself is still reported";
  EXPECT_NEAR(odo.pose().x, 0.9, 1e-12);
  // A step bound below the motion rejects it too.
  o = {};
  o.max_step_m = 0.5;
  LidarOdometry bounded(engine_, testing::Vlp16Options(kHeight), o);
  bounded.Process(testing::Vlp16StreetScan(3, 0.0));
  const OdometryStep b = bounded.Process(testing::Vlp16StreetScan(3, 1.0));
  EXPECT_TRUE(b.degraded);
  EXPECT_NE(b.reason.find("step of"), std::string::npos) << b.reason;
  EXPECT_EQ(b.increment.x, 0.0) << "default fallback: no motion";
}

TEST_P(Odometry, RefusesBadInput) {
  const WeightingOptions w = testing::Vlp16Options(kHeight);
  for (int size : {100, 4, 4096}) {
    LidarOdometryOptions o;
    o.image_size = size;
    EXPECT_EQ(testing::ErrorCodeOf([&] { LidarOdometry(engine_, w, o); }),
              ErrorCode::kInvalidArgument)
        << size;
  }
  LidarOdometryOptions o;
  o.resolution = 0.0;
  EXPECT_EQ(testing::ErrorCodeOf([&] { LidarOdometry(engine_, w, o); }),
            ErrorCode::kInvalidArgument);
  for (const double e : {-0.5, 4.5, std::nan("")}) {
    o = {};
    o.range_exponent = e;
    EXPECT_EQ(testing::ErrorCodeOf([&] { LidarOdometry(engine_, w, o); }),
              ErrorCode::kInvalidArgument)
        << e;
    o = {};
    o.splat_sigma = e;
    EXPECT_EQ(testing::ErrorCodeOf([&] { LidarOdometry(engine_, w, o); }),
              ErrorCode::kInvalidArgument)
        << e;
  }
  o = {};
  o.max_range = -1.0;
  EXPECT_EQ(testing::ErrorCodeOf([&] { LidarOdometry(engine_, w, o); }),
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(testing::ErrorCodeOf([&] {
              LidarOdometry(engine_, w, {}, {std::nan(""), 0, 0});
            }),
            ErrorCode::kInvalidArgument);
  LidarOdometry odo(engine_, w);
  EXPECT_EQ(testing::ErrorCodeOf([&] { odo.Process(Scan{}); }), ErrorCode::kInvalidInput)
      << "empty scan";
  EXPECT_EQ(testing::ErrorCodeOf([&] {
              odo.Process(testing::Vlp16StreetScan(3), {0.0, INFINITY, 0.0});
            }),
            ErrorCode::kInvalidInput);
  // Every weighted point beyond max_range.
  o = {};
  o.max_range = 0.5;
  LidarOdometry near(engine_, w, o);
  EXPECT_EQ(testing::ErrorCodeOf([&] { near.Process(testing::Vlp16StreetScan(3)); }),
            ErrorCode::kInvalidInput);
  EXPECT_EQ(odo.scans(), 0) << "failed scans leave no state";
}

TEST(OdometryPlanar, ComposeAndRelativeAreInverse) {
  const Pose2 a{1.0, -2.0, 3.0}, inc{0.5, 0.2, 0.4};
  const Pose2 b = ComposePlanar(a, inc);
  EXPECT_NEAR(b.yaw, std::remainder(3.4, 2 * M_PI), 1e-12);
  const Pose2 r = RelativePlanar(a, b);
  EXPECT_NEAR(r.x, inc.x, 1e-12);
  EXPECT_NEAR(r.y, inc.y, 1e-12);
  EXPECT_NEAR(r.yaw, inc.yaw, 1e-12);
  EXPECT_NEAR(Planar(testing::PlanarPose(b.x, b.y, b.yaw, 0.0)).yaw, b.yaw, 1e-12);
}

INSTANTIATE_TEST_SUITE_P(Backends, Odometry, ::testing::ValuesIn(testing::BackendKinds()),
                         [](const auto& info) { return info.param; });

}  // namespace
}  // namespace gridloc
