// Odometry and IMU synthesized from trusted poses: noise-free streams integrate back to the poses
// (straight, circular, reversing and jittery paths) through MotionModel, the configured errors
// show up with the configured statistics, the same seed gives the same streams, bad input throws.
#include <gtest/gtest.h>

#include <cmath>
#include <numeric>
#include <random>
#include <vector>

#include "gridloc/error.hpp"
#include "gridloc/motion_model.hpp"
#include "gridloc/synthetic_odometry.hpp"
#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

constexpr double kDeg = M_PI / 180.0;

// A log of poses without scans, in memory.
class PoseDataset : public Dataset {
 public:
  PoseDataset(std::vector<double> stamps, std::vector<Pose2> poses, bool has_poses = true)
      : stamps_(std::move(stamps)), poses_(std::move(poses)), has_poses_(has_poses) {}
  std::string kind() const override { return "test"; }
  const std::string& path() const override { return path_; }
  int size() const override { return static_cast<int>(poses_.size()); }
  double stamp(int k) const override { return stamps_.at(k); }
  Scan ReadScan(int) const override { throw Error(ErrorCode::kIo, "no scans"); }
  bool has_poses() const override { return has_poses_; }
  Eigen::Isometry3d T_map_sensor(int k) const override {
    if (!has_poses_) throw Error(ErrorCode::kInvalidInput, "no poses");
    return testing::PlanarPose(poses_.at(k).x, poses_.at(k).y, poses_.at(k).yaw, 0.0);
  }
  WeightingOptions DefaultWeighting() const override { return {}; }

 private:
  std::string path_ = "in-memory";
  std::vector<double> stamps_;
  std::vector<Pose2> poses_;
  bool has_poses_;
};

SyntheticOdometryOptions NoiseFree() {
  SyntheticOdometryOptions o;
  o.distance_scale_error = 0.0;
  o.distance_noise_m_per_sqrt_m = 0.0;
  o.gyro_bias_rad_s = 0.0;
  o.gyro_noise_rad_per_sqrt_s = 0.0;
  return o;
}

std::vector<double> Stamps(int n, double dt, double t0 = 100.0) {
  std::vector<double> t(n);
  for (int k = 0; k < n; ++k) t[k] = t0 + k * dt;
  return t;
}

// Dead reckoning from pose 0 through every scan interval; the largest position and heading
// error against the poses, and whether every increment was kOk.
struct Reckoning {
  double max_position_m = 0.0, max_yaw_rad = 0.0, end_position_m = 0.0;
  int degraded = 0;
};

Reckoning Reckon(const SyntheticOdometry& s, const std::vector<double>& stamps,
                 const std::vector<Pose2>& poses) {
  const MotionModel model(s.odometry, s.imu);
  Reckoning r;
  Pose2 p = poses[0];
  for (size_t k = 1; k < poses.size(); ++k) {
    const MotionIncrement inc = model.Increment(stamps[k - 1], stamps[k]);
    r.degraded += inc.status != MotionStatus::kOk;
    p = ComposePose(p, inc);
    const double e = std::hypot(p.x - poses[k].x, p.y - poses[k].y);
    r.max_position_m = std::max(r.max_position_m, e);
    r.max_yaw_rad = std::max(r.max_yaw_rad, std::fabs(WrapAngle(p.yaw - poses[k].yaw)));
    r.end_position_m = e;
  }
  return r;
}

TEST(SyntheticOdometry, StraightPathIntegratesBack) {
  std::vector<Pose2> poses;
  for (int k = 0; k < 200; ++k)
    poses.push_back({3.0 + 0.8 * k, -2.0 + 0.6 * k, std::atan2(0.6, 0.8)});
  const std::vector<double> t = Stamps(200, 1.0);  // the Freiburg log's placeholder clock
  const PoseDataset ds(t, poses);
  const SyntheticOdometry s = SynthesizeOdometry(ds, NoiseFree());
  EXPECT_EQ(s.steps, 199);
  EXPECT_EQ(s.reversed_steps, 0);
  EXPECT_NEAR(s.path_length_m, 199.0, 1e-9);
  EXPECT_NEAR(s.odometry.back().distance_m, 199.0, 1e-9);
  for (size_t i = 1; i < s.odometry.size(); ++i)
    ASSERT_LE(s.odometry[i].stamp - s.odometry[i - 1].stamp, 0.1 + 1e-12);
  for (size_t i = 1; i < s.imu.size(); ++i)
    ASSERT_LE(s.imu[i].stamp - s.imu[i - 1].stamp, 0.1 + 1e-12);
  const Reckoning r = Reckon(s, t, poses);
  EXPECT_EQ(r.degraded, 0) << "samples close enough for the default max_sample_gap_s";
  EXPECT_LT(r.max_position_m, 1e-6);
  EXPECT_LT(r.max_yaw_rad, 1e-9);
}

TEST(SyntheticOdometry, CircleIntegratesBackAlsoBetweenScans) {
  for (const auto& [w, t0] : {std::pair{0.1, 100.0}, std::pair{-0.25, 1.2e9}}) {  // rad per scan
    const double radius = 10.0, dt = 0.7;
    std::vector<Pose2> poses;
    for (int k = 0; k < 150; ++k) {
      const double a = w * k;  // the heading; centre at (0, radius sign(w))
      const double r = w > 0 ? radius : -radius;
      poses.push_back({r * std::sin(a), r * (1.0 - std::cos(a)), WrapAngle(a)});
    }
    const std::vector<double> t = Stamps(150, dt, t0);  // 1.2e9: UNIX time, 0.24 us resolution
    const SyntheticOdometry s = SynthesizeOdometry(t, poses, NoiseFree());
    SCOPED_TRACE("w " + std::to_string(w) + ", t0 " + std::to_string(t0));
    EXPECT_NEAR(s.path_length_m, 149 * radius * std::fabs(w), 1e-6) << "arc length, not chords";
    EXPECT_LT(s.max_alignment_rad, 1e-9) << "a circle needs no alignment turns";
    const Reckoning r = Reckon(s, t, poses);
    EXPECT_EQ(r.degraded, 0);
    EXPECT_LT(r.max_position_m, 1e-6);
    EXPECT_LT(r.max_yaw_rad, 1e-9);
    // Between scans the path is the arc.
    const MotionModel model(s.odometry, s.imu);
    const double tq = t[10] + 0.37 * dt;
    const MotionIncrement half = model.Increment(t[10], tq);
    const double th = w * (tq - t[10]) / (t[11] - t[10]);
    EXPECT_NEAR(half.dyaw, th, 1e-9);
    EXPECT_NEAR(half.dx, radius * std::sin(std::fabs(th)), 1e-6);
    EXPECT_NEAR(half.dy, (w > 0 ? 1 : -1) * radius * (1.0 - std::cos(th)), 1e-6);
  }
}

TEST(SyntheticOdometry, ReversingAndSidewaysStepsIntegrateBack) {
  // Forward, then backwards with the heading kept, turning on the spot, and SLAM-like sideways
  // jitter; irregular stamps with long gaps. From t = 5 s (measured: 1.8e-6 m at worst), and in
  // UNIX time (7.7e-5 m: at 0.24 us resolution the yaw-rate ramps are 16 units in the last place
  // wide, a few micrometres per step).
  for (const auto& [t_start, tolerance_m] : {std::pair{5.0, 1e-5}, std::pair{1.2e9, 3e-4}}) {
    SCOPED_TRACE("t0 " + std::to_string(t_start));
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    std::vector<Pose2> poses{{0.0, 0.0, 0.3}};
    std::vector<double> t{t_start};
    int backwards = 0;
    for (int k = 1; k < 300; ++k) {
      const Pose2& p = poses.back();
      const bool back = (k / 40) % 3 == 1;  // frames 40..79, 160..199, ... drive backwards
      const double step = k % 50 == 0 ? 0.0 : (back ? -0.6 : 0.9);
      const double dyaw = 0.15 * u(rng);
      const double lateral = step == 0.0 ? 0.0 : 0.2 * u(rng);  // standing: turning on the spot
      const double mid = p.yaw + 0.5 * dyaw;
      poses.push_back({p.x + step * std::cos(mid) - lateral * std::sin(mid),
                       p.y + step * std::sin(mid) + lateral * std::cos(mid),
                       WrapAngle(p.yaw + dyaw)});
      t.push_back(t.back() + 0.3 + 0.7 * (0.5 + 0.5 * u(rng)) + (k % 97 == 0 ? 4.0 : 0.0));
      backwards += step < 0.0;
    }
    const SyntheticOdometry s = SynthesizeOdometry(t, poses, NoiseFree());
    EXPECT_EQ(s.reversed_steps, backwards);
    EXPECT_GT(s.max_alignment_rad, 0.05) << "the sideways jitter needs alignment turns";
    const Reckoning r = Reckon(s, t, poses);
    EXPECT_EQ(r.degraded, 0);
    EXPECT_LT(r.max_position_m, tolerance_m) << "300 steps";
    EXPECT_LT(r.max_yaw_rad, 1e-9);
    // Backwards steps count down on the odometer.
    const MotionModel model(s.odometry, s.imu);
    const MotionIncrement inc = model.Increment(t[45], t[46]);
    EXPECT_LT(inc.distance_m, -0.55);
    EXPECT_GT(inc.distance_m, -0.7);
    EXPECT_LT(inc.dx, -0.5) << "backwards in the frame of the pose";
    const MotionIncrement fwd = model.Increment(t[10], t[11]);
    EXPECT_GT(fwd.distance_m, 0.85);
    EXPECT_LT(fwd.distance_m, 1.0);
  }
}

TEST(SyntheticOdometry, ErrorsHaveTheConfiguredStatistics) {
  const int n = 4001;
  std::vector<Pose2> poses;
  for (int k = 0; k < n; ++k) poses.push_back({1.0 * k, 0.0, 0.0});
  const double dt = 0.5;
  const std::vector<double> t = Stamps(n, dt);
  SyntheticOdometryOptions o;
  o.distance_scale_error = 0.03;
  o.distance_noise_m_per_sqrt_m = 0.02;
  o.gyro_bias_rad_s = -0.5 * kDeg;
  o.gyro_noise_rad_per_sqrt_s = 0.3 * kDeg;
  o.seed = 11;
  const SyntheticOdometry s = SynthesizeOdometry(t, poses, o);
  const MotionModel model(s.odometry, s.imu);
  std::vector<double> ds, dyaw;
  for (int k = 1; k < n; ++k) {
    const MotionIncrement inc = model.Increment(t[k - 1], t[k]);
    ds.push_back(inc.distance_m);
    dyaw.push_back(inc.dyaw);
  }
  auto mean = [](const std::vector<double>& v) {
    return std::accumulate(v.begin(), v.end(), 0.0) / v.size();
  };
  auto sd = [&](const std::vector<double>& v) {
    const double m = mean(v);
    double q = 0.0;
    for (double x : v) q += (x - m) * (x - m);
    return std::sqrt(q / (v.size() - 1));
  };
  // 4000 samples: the mean within ~4 standard errors, the sd within ~10 %.
  EXPECT_NEAR(mean(ds), 1.03, 4 * 0.02 / std::sqrt(4000.0));
  EXPECT_NEAR(sd(ds), 0.02, 0.002);
  EXPECT_NEAR(mean(dyaw), -0.5 * kDeg * dt, 4 * 0.3 * kDeg * std::sqrt(dt) / std::sqrt(4000.0));
  EXPECT_NEAR(sd(dyaw), 0.3 * kDeg * std::sqrt(dt), 0.1 * 0.3 * kDeg * std::sqrt(dt));
  // Over 2000 s the bias turns the heading by 1000 deg: dead reckoning sees it.
  EXPECT_NEAR(model.Increment(t[0], t[n - 1]).dyaw, -0.5 * kDeg * (n - 1) * dt, 0.1);
}

TEST(SyntheticOdometry, DefaultsAreOnePercentAndPointTwoDegreesPerSecond) {
  const SyntheticOdometryOptions o;
  EXPECT_DOUBLE_EQ(o.distance_scale_error, 0.01);
  EXPECT_NEAR(o.gyro_bias_rad_s, 0.2 * kDeg, 1e-15);
  std::vector<Pose2> poses;
  for (int k = 0; k < 101; ++k) poses.push_back({0.0, 1.0 * k, M_PI / 2});
  const std::vector<double> t = Stamps(101, 1.0);
  const SyntheticOdometry s = SynthesizeOdometry(t, poses);
  const MotionIncrement inc = MotionModel(s.odometry, s.imu).Increment(t[0], t[100]);
  EXPECT_NEAR(inc.distance_m, 101.0, 0.1);         // 1 % over 100 m, 5 cm of noise
  EXPECT_NEAR(inc.dyaw, 20.0 * kDeg, 0.5 * kDeg);  // 0.2 deg/s over 100 s
}

TEST(SyntheticOdometry, SameSeedSameStreams) {
  std::vector<Pose2> poses;
  for (int k = 0; k < 50; ++k) poses.push_back({0.5 * k, 0.1 * k * k / 50.0, 0.01 * k});
  const std::vector<double> t = Stamps(50, 1.0);
  SyntheticOdometryOptions o;
  o.seed = 5;
  const SyntheticOdometry a = SynthesizeOdometry(t, poses, o), b = SynthesizeOdometry(t, poses, o);
  o.seed = 6;
  const SyntheticOdometry c = SynthesizeOdometry(t, poses, o);
  ASSERT_EQ(a.odometry.size(), b.odometry.size());
  ASSERT_EQ(a.imu.size(), b.imu.size());
  bool differs = false;
  for (size_t i = 0; i < a.odometry.size(); ++i) {
    EXPECT_EQ(a.odometry[i].distance_m, b.odometry[i].distance_m);
    differs = differs || a.odometry[i].distance_m != c.odometry[i].distance_m;
  }
  for (size_t i = 0; i < a.imu.size(); ++i) EXPECT_EQ(a.imu[i].yaw_rate, b.imu[i].yaw_rate);
  EXPECT_TRUE(differs) << "another seed draws other noise";
}

TEST(SyntheticOdometry, ScansSharingAStampAreMerged) {
  const std::vector<Pose2> poses{{0, 0, 0}, {1, 0, 0}, {1.01, 0, 0}, {2, 0, 0}};
  const std::vector<double> t{0.0, 1.0, 1.0, 2.0};
  const SyntheticOdometry s = SynthesizeOdometry(t, poses, NoiseFree());
  EXPECT_EQ(s.merged_scans, 1);
  EXPECT_EQ(s.steps, 2);
  const MotionModel model(s.odometry, s.imu);
  EXPECT_NEAR(model.Increment(0.0, 2.0).dx, 2.0, 1e-9);
}

TEST(SyntheticOdometry, RefusesBadInput) {
  using testing::ErrorCodeOf;
  const std::vector<Pose2> two{{0, 0, 0}, {1, 0, 0}};
  EXPECT_EQ(ErrorCodeOf([&] {
              SynthesizeOdometry(PoseDataset({0.0, 1.0}, two, false));
            }),
            ErrorCode::kInvalidInput)
      << "a dataset without trusted poses";
  EXPECT_EQ(ErrorCodeOf([&] {
              SynthesizeOdometry(PoseDataset({0.0}, {{0, 0, 0}}));
            }),
            ErrorCode::kInvalidInput)
      << "one scan";
  EXPECT_EQ(ErrorCodeOf([&] { SynthesizeOdometry(PoseDataset({}, {})); }),
            ErrorCode::kInvalidInput);
  EXPECT_EQ(ErrorCodeOf([&] {
              SynthesizeOdometry({1.0, 0.5}, two);
            }),
            ErrorCode::kInvalidInput)
      << "stamps decrease";
  EXPECT_EQ(ErrorCodeOf([&] {
              SynthesizeOdometry({1.0, 1.0}, two);
            }),
            ErrorCode::kInvalidInput)
      << "no time between the scans";
  EXPECT_EQ(ErrorCodeOf([&] {
              SynthesizeOdometry({0.0, 1.0, 2.0}, two);
            }),
            ErrorCode::kInvalidInput);
  EXPECT_EQ(ErrorCodeOf([&] { SynthesizeOdometry({0.0, NAN}, two); }), ErrorCode::kInvalidInput);
  EXPECT_EQ(ErrorCodeOf([&] {
              SynthesizeOdometry({0.0, 1.0}, {{0, 0, 0}, {1, NAN, 0}});
            }),
            ErrorCode::kInvalidInput);
  for (auto bad : std::vector<void (*)(SyntheticOdometryOptions*)>{
           [](SyntheticOdometryOptions* o) { o->distance_scale_error = -1.0; },
           [](SyntheticOdometryOptions* o) { o->distance_noise_m_per_sqrt_m = -0.1; },
           [](SyntheticOdometryOptions* o) { o->gyro_bias_rad_s = INFINITY; },
           [](SyntheticOdometryOptions* o) { o->gyro_noise_rad_per_sqrt_s = -1e-3; },
           [](SyntheticOdometryOptions* o) { o->max_sample_spacing_s = 0.0; }}) {
    SyntheticOdometryOptions o;
    bad(&o);
    EXPECT_EQ(ErrorCodeOf([&] {
                SynthesizeOdometry({0.0, 1.0}, two, o);
              }),
              ErrorCode::kInvalidArgument);
  }
  try {
    SynthesizeOdometry(PoseDataset({0.0, 1.0}, two, false));
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no trusted poses"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace gridloc
