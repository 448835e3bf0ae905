// LiDAR odometry (Rohde §IV-B) on the real KITTI scans: the 9 consecutive pairs of each of the 5
// sequences in ../shared/data/kitti, registered by LidarOdometry (0.3 m images of the weighted
// points within 30 m, Fourier-Mellin), against the ground-truth increment T_w_velo(k)^-1
// T_w_velo(k + 1) projected on the sensor's plane. Prints the per-pair and per-sequence errors;
// asserts the medians measured, with margin.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

TEST(KittiOdometry, ConsecutivePairsOfEverySequence) {
  const auto seqs = testing::KittiSequences();
  if (seqs.empty()) GTEST_SKIP() << "no KITTI data in " << testing::DataDir();
  const Engine engine;
  std::printf("backend %s\n", engine.backend_name().c_str());
  std::vector<double> all_t, all_r;
  int degraded = 0;
  for (const std::string& s : seqs) {
    const KittiSequence seq = KittiSequence::Open(testing::KittiDir(s));
    ASSERT_TRUE(seq.has_poses());
    LidarOdometry odo(engine, testing::KittiOptions());
    std::vector<double> et, er;
    double min_peak = 1.0;
    for (int k = 0; k < seq.size(); ++k) {
      const OdometryStep step = odo.Process(seq.ReadScan(k));
      if (step.first) continue;
      const Eigen::Isometry3d rel = seq.T_w_velo(k - 1).inverse() * seq.T_w_velo(k);
      const double yaw = std::atan2(rel(1, 0), rel(0, 0));
      const Pose2& got = step.registered;
      et.push_back(std::hypot(got.x - rel.translation().x(), got.y - rel.translation().y()));
      er.push_back(std::fabs(std::remainder(got.yaw - yaw, 2 * M_PI)) * 180 / M_PI);
      min_peak = std::min(min_peak, step.registration.peak);
      degraded += step.degraded;
      std::printf("  %s %d->%d: truth (%.3f, %.3f, %.3f deg) error %.3f m %.3f deg peak %.3f\n",
                  s.c_str(), k - 1, k, rel.translation().x(), rel.translation().y(),
                  yaw * 180 / M_PI, et.back(), er.back(), step.registration.peak);
    }
    std::printf(
        "sequence %s: %zu pairs, translation error median %.3f m max %.3f m, rotation error "
        "median %.3f deg max %.3f deg, lowest peak %.3f\n",
        s.c_str(), et.size(), Median(et), *std::max_element(et.begin(), et.end()), Median(er),
        *std::max_element(er.begin(), er.end()), min_peak);
    // Measured (PoCL and CPU): medians 0.007 to 0.020 m and 0.024 to 0.26 deg (00 has a steady
    // 0.26 deg: its pairs pitch and roll more, which the planar projection of the truth ignores).
    EXPECT_LT(Median(et), 0.03) << s;
    EXPECT_LT(Median(er), 0.4) << s;
    EXPECT_GT(min_peak, odo.options().min_peak) << s;
    all_t.insert(all_t.end(), et.begin(), et.end());
    all_r.insert(all_r.end(), er.begin(), er.end());
  }
  // Scans of different sequences: no overlap, the registration must be rejected.
  for (size_t i = 1; i < seqs.size(); ++i) {
    LidarOdometry odo(engine, testing::KittiOptions());
    odo.Process(testing::KittiScan(seqs[i - 1], 0));
    const OdometryStep step = odo.Process(testing::KittiScan(seqs[i], 0));
    std::printf("unrelated scans %s / %s: peak %.3f, %s\n", seqs[i - 1].c_str(), seqs[i].c_str(),
                step.registration.peak, step.degraded ? step.reason.c_str() : "accepted");
    EXPECT_TRUE(step.degraded);
    EXPECT_LT(step.registration.peak, odo.options().min_peak);
  }
  std::printf(
      "all %zu pairs: translation error median %.3f m, rotation error median %.3f deg, "
      "%d degraded\n",
      all_t.size(), Median(all_t), Median(all_r), degraded);
  // Measured: 0.011 m and 0.068 deg over the 45 pairs, none rejected (0.014 m and 0.067 deg
  // with the images unweighted and bilinear: LidarOdometryOptions range_exponent and splat_sigma
  // 0).
  EXPECT_LT(Median(all_t), 0.025);
  EXPECT_LT(Median(all_r), 0.12);
  EXPECT_EQ(degraded, 0);
}

}  // namespace
}  // namespace gridloc
