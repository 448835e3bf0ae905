// Weighting and rasterization of the real KITTI scans (../shared/data/kitti): building facades
// and curbs appear as occupied cells, the road surface the car drove on stays free, and few
// weighted points lie on the ground plane. Prints the measured figures.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cstdio>

#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

// Least-squares ground plane z = a x + b y + c of one scan, refined twice on its inliers.
Eigen::Vector3d FitGround(const Scan& scan, double h) {
  Eigen::Vector3d abc(0.0, 0.0, -h);
  for (double band : {0.3, 0.1, 0.05}) {
    Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
    Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
    for (const auto& p : scan.points) {
      const double r = std::hypot(p.x, p.y);
      if (r < 3.0 || r > 25.0) continue;
      const double pred = abc[0] * p.x + abc[1] * p.y + abc[2];
      if (std::fabs(p.z - pred) > band) continue;
      const Eigen::Vector3d v(p.x, p.y, 1.0);
      A += v * v.transpose();
      rhs += v * p.z;
    }
    abc = A.ldlt().solve(rhs);
  }
  return abc;
}

struct SequenceFigures {
  double ground_share_count = 0, ground_share_weight = 0;
  int64_t facade_cells = 0, curb_cells = 0, corridor_cells = 0, corridor_occupied = 0, occupied = 0;
};

SequenceFigures Measure(const Engine& engine, const std::string& seq_name) {
  const KittiSequence seq = KittiSequence::Open(testing::KittiDir(seq_name));
  const WeightingOptions o = testing::KittiOptions();
  std::vector<Eigen::Vector2d> path;
  for (int k = 0; k < seq.size(); ++k) path.push_back(seq.T_w_velo(k).translation().head<2>());
  const Eigen::Vector2d mid = 0.5 * (path.front() + path.back());
  Grid grid(GridGeometry::Centered(mid.x(), mid.y(), 70.0, 0.1));
  SequenceFigures f;
  int64_t weighted = 0, on_ground = 0;
  double weight = 0.0, ground_weight = 0.0;
  for (int k = 0; k < seq.size(); ++k) {
    const Scan scan = seq.ReadScan(k);
    const WeightedCloud cloud = engine.WeightPoints(scan, o);
    const Eigen::Vector3d g = FitGround(scan, o.mount_height);
    for (const auto& p : cloud.points) {
      const bool ground = std::fabs(p.z - (g[0] * p.x + g[1] * p.y + g[2])) < 0.05;
      on_ground += ground;
      ground_weight += ground ? p.w : 0.0;
      weight += p.w;
    }
    weighted += static_cast<int64_t>(cloud.points.size());
    engine.Rasterize(cloud, seq.T_w_velo(k), &grid);
  }
  engine.Finalize(&grid);
  f.ground_share_count = static_cast<double>(on_ground) / weighted;
  f.ground_share_weight = ground_weight / weight;

  // Ground height under the car: sensor height minus the mounting height.
  double ground_z = 0.0;
  for (int k = 0; k < seq.size(); ++k)
    ground_z += seq.T_w_velo(k).translation().z() - o.mount_height;
  ground_z /= seq.size();
  const GridGeometry& gg = grid.geometry();
  for (int iy = 0; iy < gg.height; ++iy) {
    for (int ix = 0; ix < gg.width; ++ix) {
      const int64_t c = static_cast<int64_t>(iy) * gg.width + ix;
      const Eigen::Vector2d q(gg.origin_x + (ix + 0.5) * gg.resolution,
                              gg.origin_y + (iy + 0.5) * gg.resolution);
      const bool occ = grid.value()[c] > 0;
      const double d = testing::DistanceToPath(path, q);
      if (d < 1.0) {  // the lane the car drove: road surface
        ++f.corridor_cells;
        f.corridor_occupied += occ;
      }
      if (!occ) continue;
      ++f.occupied;
      if (grid.HeightGap(c) >= 2.0) ++f.facade_cells;
      const double top = grid.zmax_q()[c] / Grid::kHeightScale - ground_z;
      if (d > 2.0 && d < 12.0 && top > 0.05 && top < 0.35 && grid.HeightGap(c) < 0.3)
        ++f.curb_cells;
    }
  }
  return f;
}

TEST(KittiGrid, FacadesAndCurbsOccupiedRoadFree) {
  const auto seqs = testing::KittiSequences();
  if (seqs.empty()) GTEST_SKIP() << "no KITTI data in " << testing::DataDir();
  const Engine engine;
  std::printf("backend %s\n", engine.backend_name().c_str());
  int64_t facades = 0, curbs = 0;
  for (const auto& s : seqs) {
    const SequenceFigures f = Measure(engine, s);
    std::printf(
        "kitti %s: weighted points on the ground plane %.1f%% (%.1f%% of weight); occupied %lld, "
        "facade cells (gap >= 2 m) %lld, curb-like cells %lld, drive corridor %lld cells of which "
        "%lld occupied (%.2f%%)\n",
        s.c_str(), 100 * f.ground_share_count, 100 * f.ground_share_weight,
        static_cast<long long>(f.occupied), static_cast<long long>(f.facade_cells),
        static_cast<long long>(f.curb_cells), static_cast<long long>(f.corridor_cells),
        static_cast<long long>(f.corridor_occupied),
        100.0 * f.corridor_occupied / f.corridor_cells);
    RecordProperty("ground_share_" + s, std::to_string(f.ground_share_count));
    EXPECT_LT(f.ground_share_count, 0.10) << s;
    EXPECT_LT(f.ground_share_weight, 0.03) << s;
    EXPECT_GT(f.corridor_cells, 500) << s;
    EXPECT_LT(static_cast<double>(f.corridor_occupied) / f.corridor_cells, 0.01)
        << s << ": the road is not free";
    EXPECT_GT(f.curb_cells, 50) << s;
    facades += f.facade_cells;
    curbs += f.curb_cells;
  }
  EXPECT_GT(facades, 2000);
  EXPECT_GT(curbs, 500);
}

}  // namespace
}  // namespace gridloc
