// Parity of every OpenCL kernel with its CPU twin (label `parity`), on seeded random, generated
// and real KITTI inputs. Integer outputs (range-image keys, cell flags, grid accumulators, cell
// values) must be equal exactly; weights within 1e-6 relative (both sides round division and
// sqrt correctly and contract no multiply-adds, so they are expected to be bit-identical).
#include <gtest/gtest.h>

#include <random>

#include "host/scan_prep.hpp"
#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

class Parity : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto kinds = testing::BackendKinds();
    if (std::find(kinds.begin(), kinds.end(), "opencl") == kinds.end())
      GTEST_SKIP() << "no OpenCL device (set GRIDLOC_REQUIRE_OPENCL=1 to make this a failure)";
    cpu_ = testing::MakeBackend("cpu");
    ocl_ = testing::MakeBackend("opencl");  // throws (fails the test) when kernels do not build
  }

  // gl_range_image_scatter and gl_weight_points on one prepared scan.
  void CheckWeighting(const Scan& scan, const WeightingOptions& o, const std::string& what) {
    SCOPED_TRACE(what);
    const internal::PreparedScan in = internal::PrepareScan(scan, o);
    internal::DenseWeights a, b;
    cpu_->WeightPoints(in, &a);
    ocl_->WeightPoints(in, &b);
    ASSERT_EQ(a.image.size(), b.image.size());
    int64_t key_diff = 0, flag_diff = 0, w_diff = 0, xyz_diff = 0, occupied = 0, weighted = 0;
    for (size_t c = 0; c < a.image.size(); ++c) {
      key_diff += a.image[c] != b.image[c];  // gl_range_image_scatter
      flag_diff += a.flags[c] != b.flags[c];  // gl_weight_points
      occupied += (a.flags[c] & GL_CELL_OCCUPIED) != 0;
      for (int k = 0; k < 3; ++k) xyz_diff += a.xyzw[4 * c + k] != b.xyzw[4 * c + k];
      const float wa = a.xyzw[4 * c + 3], wb = b.xyzw[4 * c + 3];
      weighted += wa > 0.0f;
      w_diff += std::fabs(wa - wb) > 1e-6f * std::max(1.0f, std::fabs(wa));
    }
    EXPECT_EQ(key_diff, 0) << "gl_range_image_scatter keys differ";
    EXPECT_EQ(flag_diff, 0) << "gl_weight_points flags differ";
    EXPECT_EQ(xyz_diff, 0);
    EXPECT_EQ(w_diff, 0) << "gl_weight_points weights differ beyond 1e-6";
    EXPECT_GT(occupied, 0);
    weighted_cells_ += weighted;
  }

  // gl_rasterize_points then gl_finalize_grid on the same cloud and pose.
  void CheckRaster(const WeightedCloud& cloud, const Eigen::Isometry3d& T, const GridGeometry& g,
                   const std::string& what) {
    SCOPED_TRACE(what);
    GlRasterParams p{};
    Eigen::Isometry3d Tg = T;
    Tg.translation() -= Eigen::Vector3d(g.origin_x, g.origin_y, 0.0);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) p.t[4 * r + c] = static_cast<float>(Tg.matrix()(r, c));
    p.inv_resolution = static_cast<float>(1.0 / g.resolution);
    p.width = g.width;
    p.height = g.height;
    p.num_points = static_cast<int>(cloud.points.size());
    std::vector<float> pts;
    for (const auto& q : cloud.points) pts.insert(pts.end(), {q.x, q.y, q.z, q.w});
    Grid a(g), b(g);
    const int64_t da = cpu_->RasterizePoints(p, pts, &a);
    const int64_t db = ocl_->RasterizePoints(p, pts, &b);
    EXPECT_EQ(da, db) << "gl_rasterize_points outside counts differ";
    EXPECT_EQ(a.count(), b.count()) << "gl_rasterize_points counts differ";
    EXPECT_EQ(a.weight_q(), b.weight_q()) << "gl_rasterize_points weight sums differ";
    EXPECT_EQ(a.zmax_q(), b.zmax_q());
    EXPECT_EQ(a.zmin_q(), b.zmin_q());
    GlFinalizeParams f{};
    f.gap_per_m = 65536;
    f.knee = 65536;
    f.min_points = 2;
    f.num_cells = static_cast<int>(g.cells());
    cpu_->FinalizeGrid(f, &a);
    ocl_->FinalizeGrid(f, &b);
    EXPECT_EQ(a.value(), b.value()) << "gl_finalize_grid values differ";
    EXPECT_GT(a.OccupiedCells(), 0);
  }

  std::unique_ptr<internal::Backend> cpu_, ocl_;
  int64_t weighted_cells_ = 0;
};

TEST_F(Parity, WeightingOnRandomScans) {
  for (uint32_t seed = 1; seed <= 6; ++seed) {
    const BeamTable beams = seed % 2 ? BeamTable::Vlp16() : BeamTable::Hdl64e();
    WeightingOptions o = testing::Vlp16Options(1.8);
    o.beams = beams;
    o.azimuth_bins = seed % 3 == 0 ? 512 : 2048;  // small images force many collisions
    CheckWeighting(testing::RandomScan(seed, 30000 + 1000 * seed, beams), o, "random seed " + std::to_string(seed));
  }
}

TEST_F(Parity, WeightingOnGeneratedStreets) {
  for (uint32_t seed = 1; seed <= 4; ++seed) {
    WeightingOptions o = testing::Vlp16Options();
    o.ring_compression = seed != 3;
    o.vertical_surfaces = seed != 4;
    CheckWeighting(testing::Vlp16StreetScan(seed, 3.0 * seed), o, "street seed " + std::to_string(seed));
  }
  EXPECT_GT(weighted_cells_, 1000);
}

TEST_F(Parity, WeightingOnRealKittiScans) {
  const auto seqs = testing::KittiSequences();
  if (seqs.empty()) GTEST_SKIP() << "no KITTI data";
  for (const auto& s : seqs)
    for (int k : {0, 7}) CheckWeighting(testing::KittiScan(s, k), testing::KittiOptions(), "kitti " + s + "/" + std::to_string(k));
  EXPECT_GT(weighted_cells_, 100000);
}

TEST_F(Parity, RasterizeRandomCloudsIncludingCellBorders) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> u(-30.0f, 30.0f), w(0.001f, 4.0f);
  std::uniform_int_distribution<int> k(-300, 300);
  for (int t = 0; t < 4; ++t) {
    WeightedCloud c;
    for (int i = 0; i < 40000; ++i) {
      if (i % 3 == 0) c.points.push_back({0.1f * k(rng), 0.1f * k(rng), 0.1f * k(rng), w(rng)});  // on borders
      else c.points.push_back({u(rng), u(rng), u(rng) * 0.1f, i % 11 == 0 ? 0.0f : w(rng)});
    }
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    if (t > 0) T.linear() = Eigen::AngleAxisd(0.37 * t, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(1000.0 * t, -500.0 * t, 0.5 * t);
    CheckRaster(c, T, GridGeometry::Centered(1000.0 * t, -500.0 * t, 25.0, 0.1), "random " + std::to_string(t));
  }
}

TEST_F(Parity, RasterizeRealKittiWeightedPoints) {
  const auto seqs = testing::KittiSequences();
  if (seqs.empty()) GTEST_SKIP() << "no KITTI data";
  const KittiSequence seq = KittiSequence::Open(testing::KittiDir(seqs.front()));
  const internal::PreparedScan in = internal::PrepareScan(seq.ReadScan(3), testing::KittiOptions());
  internal::DenseWeights dense;
  cpu_->WeightPoints(in, &dense);
  const WeightedCloud cloud = internal::CompactWeights(in, dense);
  const Eigen::Vector3d t = seq.T_w_velo(3).translation();
  CheckRaster(cloud, seq.T_w_velo(3), GridGeometry::Centered(t.x(), t.y(), 60.0, 0.1), "kitti");
}

TEST_F(Parity, FinalizeRandomAccumulators) {
  std::mt19937 rng(3);
  const GridGeometry g = GridGeometry::Centered(0, 0, 20.0, 0.1);
  Grid a(g), b(g);
  std::uniform_int_distribution<int> count(0, 12), z(-40000, 40000);
  std::uniform_int_distribution<int64_t> wq(0, int64_t{65536} * 80);
  for (int64_t c = 0; c < g.cells(); ++c) {
    a.count()[c] = count(rng);
    if (a.count()[c] == 0) continue;
    a.weight_q()[c] = wq(rng);
    const int z0 = z(rng), z1 = z(rng);
    a.zmax_q()[c] = std::max(z0, z1);
    a.zmin_q()[c] = std::min(z0, z1);
  }
  b = a;
  for (int min_points : {1, 3}) {
    GlFinalizeParams f{};
    f.gap_per_m = 65536 / 2;
    f.knee = 65536 * 2;
    f.min_points = min_points;
    f.num_cells = static_cast<int>(g.cells());
    cpu_->FinalizeGrid(f, &a);  // gl_finalize_grid
    ocl_->FinalizeGrid(f, &b);
    EXPECT_EQ(a.value(), b.value());
    EXPECT_GT(a.OccupiedCells(), g.cells() / 2);
  }
}

}  // namespace
}  // namespace gridloc
