// Leave-one-out map matching on the real KITTI scans (../shared/data/kitti; issue 4's real-data
// target): per sequence and held-out scan, the 0.1 m grid of the other nine scans with their
// poses, then the held-out scan localized from its pose perturbed by up to 2 m and 5 degrees —
// branch and bound over +-2.5 m and +-6 degrees, refined by candidate scoring — and compared with
// its true pose. Prints the error per sequence.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

constexpr double kDeg = M_PI / 180.0;

double Yaw(const Eigen::Isometry3d& T) { return std::atan2(T.linear()(1, 0), T.linear()(0, 0)); }

TEST(KittiLocalize, LeaveOneOutFromAPerturbedPose) {
  const auto seqs = testing::KittiSequences();
  if (seqs.empty()) GTEST_SKIP() << "no KITTI data in " << testing::DataDir();
  const Engine engine(EngineOptions{"cpu", "", ""});
  const WeightingOptions o = testing::KittiOptions();
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::vector<double> all;
  int refused = 0, total = 0;
  for (const std::string& name : seqs) {
    const KittiSequence seq = KittiSequence::Open(testing::KittiDir(name));
    std::vector<WeightedCloud> clouds;
    for (int k = 0; k < seq.size(); ++k) clouds.push_back(engine.WeightPoints(seq.ReadScan(k), o));
    std::vector<double> err, err_deg;
    for (int out = 0; out < seq.size(); ++out) {
      const Eigen::Isometry3d T = seq.T_w_velo(out);
      Grid grid(GridGeometry::Centered(T.translation().x(), T.translation().y(), 60.0, 0.1));
      for (int k = 0; k < seq.size(); ++k)
        if (k != out) engine.Rasterize(clouds[k], seq.T_w_velo(k), &grid);
      engine.Finalize(&grid);
      const LikelihoodField field = MakeLikelihoodField(grid);
      // Up to 2 m in a random direction and up to 5 degrees.
      const double d = 2.0 * std::sqrt(std::fabs(unit(rng))), a = M_PI * unit(rng);
      const Pose2 truth{T.translation().x(), T.translation().y(), Yaw(T)};
      const Pose2 start{truth.x + d * std::cos(a), truth.y + d * std::sin(a),
                        truth.yaw + 5.0 * kDeg * unit(rng)};
      PoseInitOptions io;
      io.linear_window_m = 2.5;
      io.angular_window_rad = 6.0 * kDeg;
      io.max_range_m = 40.0;
      const PoseInitResult r = InitializePose(engine, clouds[out], field, start, io);
      ++total;
      if (!r.accepted) {
        ++refused;
        std::printf("kitti %s scan %d: refused (%s)\n", name.c_str(), out, r.reason.c_str());
        continue;
      }
      SearchParameters s;
      s.linear_window_cells = 3;
      s.angular_window_rad = 1.0 * kDeg;
      s.angular_step_rad = 0.1 * kDeg;
      const ScanMatchResult m = engine.ScoreCandidates(clouds[out], field, r.pose, s);
      const double e = std::hypot(m.refined_pose.x - truth.x, m.refined_pose.y - truth.y);
      err.push_back(e);
      err_deg.push_back(std::fabs(WrapAngle(m.refined_pose.yaw - truth.yaw)) / kDeg);
      all.push_back(e);
      EXPECT_LT(e, 0.3) << "sequence " << name << " scan " << out << " from " << d << " m off";
    }
    std::vector<double> sorted = err;
    std::sort(sorted.begin(), sorted.end());
    double mean = 0.0, mean_deg = 0.0;
    for (size_t i = 0; i < err.size(); ++i)
      mean += err[i] / err.size(), mean_deg += err_deg[i] / err.size();
    std::printf(
        "kitti %s leave-one-out: %zu of %d localized, translation error median %.3f mean %.3f "
        "max %.3f m, rotation error mean %.3f deg\n",
        name.c_str(), err.size(), seq.size(), sorted.empty() ? 0.0 : sorted[sorted.size() / 2],
        mean, sorted.empty() ? 0.0 : sorted.back(), mean_deg);
    RecordProperty("median_m_" + name,
                   std::to_string(sorted.empty() ? 0.0 : sorted[sorted.size() / 2]));
  }
  std::sort(all.begin(), all.end());
  ASSERT_FALSE(all.empty());
  const double median = all[all.size() / 2];
  std::printf(
      "kitti leave-one-out, all sequences: %zu of %d localized, median %.3f m, max %.3f m\n",
      all.size(), total, median, all.back());
  EXPECT_LE(refused, total / 10);
  EXPECT_LT(median, 0.10);
}

}  // namespace
}  // namespace gridloc
