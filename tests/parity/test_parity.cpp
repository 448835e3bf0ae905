// Parity of every OpenCL kernel with its CPU twin (label `parity`), on seeded random, generated
// and real KITTI inputs. Integer outputs (range-image keys, cell flags, grid accumulators, cell
// values, rotated candidate cells, integer candidate scores and the argmax) must be equal exactly;
// weights within 1e-6 relative (both sides round division and sqrt correctly and contract no
// multiply-adds, so they are expected to be bit-identical).
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <random>

#include "fallback-cpu/cpu_kernels.hpp"
#include "host/scan_match.hpp"
#include "host/scan_prep.hpp"
#include "host/spectral_prep.hpp"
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
    // The same device through the copying path that discrete GPUs take (PoCL shares host memory
    // and otherwise works on the grid in place).
    setenv("GRIDLOC_OPENCL_COPY", "1", 1);
    ocl_copy_ = testing::MakeBackend("opencl");
    unsetenv("GRIDLOC_OPENCL_COPY");
    // The scoring kernel GPUs get (local-memory tiles, 2D range), forced on this device.
    setenv("GRIDLOC_SCORE_TILED", "1", 1);
    ocl_tiled_ = testing::MakeBackend("opencl");
    unsetenv("GRIDLOC_SCORE_TILED");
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
      key_diff += a.image[c] != b.image[c];   // gl_range_image_scatter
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

  // gl_rasterize_points then gl_finalize_grid on the same cloud and pose, into grids that already
  // hold `before` (so cells outside the cloud's window must come back unchanged).
  void CheckRaster(const WeightedCloud& cloud, const Eigen::Isometry3d& T, const GridGeometry& g,
                   const std::string& what, const WeightedCloud& before = {},
                   const MapGeoreference* lattice = nullptr) {
    SCOPED_TRACE(what);
    const float* pts = reinterpret_cast<const float*>(cloud.points.data());
    const int64_t n = static_cast<int64_t>(cloud.points.size());
    const GlRasterParams p =
        lattice ? internal::MakeLatticeRasterParams(g, lattice->origin_x, lattice->origin_y,
                                                    lattice->tile_cells, T, n)
                : internal::MakeRasterParams(g, T, n);
    const internal::GridWindow window = internal::PointsWindow(p, pts, p.num_points);
    Grid a(g);
    if (!before.points.empty()) {
      const GlRasterParams pb =
          internal::MakeRasterParams(g, T, static_cast<int64_t>(before.points.size()));
      cpu_->RasterizePoints(pb, reinterpret_cast<const float*>(before.points.data()),
                            internal::GridWindow::Full(g), &a);
    }
    Grid b = a, c = a;
    const int64_t da = cpu_->RasterizePoints(p, pts, window, &a);
    const int64_t db = ocl_->RasterizePoints(p, pts, window, &b);
    const int64_t dc = ocl_copy_->RasterizePoints(p, pts, window, &c);
    for (const Grid* o : {&b, &c}) {
      SCOPED_TRACE(o == &b ? "in place" : "copying window");
      EXPECT_EQ(da, o == &b ? db : dc) << "gl_rasterize_points outside counts differ";
      EXPECT_EQ(a.count(), o->count()) << "gl_rasterize_points counts differ";
      EXPECT_EQ(a.weight_q(), o->weight_q()) << "gl_rasterize_points weight sums differ";
      EXPECT_EQ(a.zmax_q(), o->zmax_q());
      EXPECT_EQ(a.zmin_q(), o->zmin_q());
    }
    const GlFinalizeParams f = internal::MakeFinalizeParams(a);
    cpu_->FinalizeGrid(f, &a);
    ocl_->FinalizeGrid(f, &b);
    ocl_copy_->FinalizeGrid(f, &c);
    EXPECT_EQ(a.value(), b.value()) << "gl_finalize_grid values differ";
    EXPECT_EQ(a.value(), c.value()) << "gl_finalize_grid values differ (copying)";
    EXPECT_GT(a.OccupiedCells(), 0);
  }

  // gl_rotate_points and gl_score_candidates on one cloud, field, prediction and window (in place
  // and through the copying path): rotated cells and integer scores equal, hence the argmax too.
  void CheckScoring(const WeightedCloud& cloud, const LikelihoodField& field, const Pose2& pred,
                    const SearchParameters& s, const std::string& what) {
    SCOPED_TRACE(what);
    const internal::PreparedMatch in = internal::PrepareMatch(cloud, field, pred, s);
    internal::CandidateScores a, b, c, d;
    a.keep_cells = b.keep_cells = c.keep_cells = true;
    cpu_->ScoreCandidates(in, field, &a);
    ocl_->ScoreCandidates(in, field, &b);
    ocl_copy_->ScoreCandidates(in, field, &c);
    ocl_tiled_->ScoreCandidates(in, field, &d);
    EXPECT_EQ(a.scores, d.scores) << "gl_score_candidates_tiled scores differ";
    EXPECT_EQ(a.cells, b.cells) << "gl_rotate_points cells differ";
    EXPECT_EQ(a.cells, c.cells) << "gl_rotate_points cells differ (copying)";
    EXPECT_EQ(a.scores, b.scores) << "gl_score_candidates scores differ";
    EXPECT_EQ(a.scores, c.scores) << "gl_score_candidates scores differ (copying)";
    const ScanMatchResult ra = internal::SummarizeMatch(in, a.scores, field, pred, s, {});
    const ScanMatchResult rb = internal::SummarizeMatch(in, b.scores, field, pred, s, {});
    EXPECT_EQ(ra.best_index, rb.best_index);
    int64_t nonzero = 0;
    for (int64_t v : a.scores) nonzero += v > 0;
    EXPECT_GT(nonzero, static_cast<int64_t>(a.scores.size()) / 2);
  }

  std::unique_ptr<internal::Backend> cpu_, ocl_, ocl_copy_, ocl_tiled_;
  int64_t weighted_cells_ = 0;
};

TEST_F(Parity, WeightingOnRandomScans) {
  for (uint32_t seed = 1; seed <= 6; ++seed) {
    const BeamTable beams = seed % 2 ? BeamTable::Vlp16() : BeamTable::Hdl64e();
    WeightingOptions o = testing::Vlp16Options(1.8);
    o.beams = beams;
    o.azimuth_bins = seed % 3 == 0 ? 512 : 2048;  // small images force many collisions
    CheckWeighting(testing::RandomScan(seed, 30000 + 1000 * seed, beams), o,
                   "random seed " + std::to_string(seed));
  }
}

TEST_F(Parity, WeightingOfPlanarScansAllVertical) {
  for (uint32_t seed = 1; seed <= 3; ++seed) {
    WeightingOptions o;
    o.beams = BeamTable::Planar();
    o.ring_compression = o.vertical_surfaces = false;
    o.all_points_vertical = true;
    o.azimuth_bins = 1440;
    CheckWeighting(testing::RandomScan(seed, 2000, o.beams), o,
                   "planar seed " + std::to_string(seed));
  }
  EXPECT_GT(weighted_cells_, 1000);
}

TEST_F(Parity, WeightingOnGeneratedStreets) {
  for (uint32_t seed = 1; seed <= 4; ++seed) {
    WeightingOptions o = testing::Vlp16Options();
    o.ring_compression = seed != 3;
    o.vertical_surfaces = seed != 4;
    CheckWeighting(testing::Vlp16StreetScan(seed, 3.0 * seed), o,
                   "street seed " + std::to_string(seed));
  }
  EXPECT_GT(weighted_cells_, 1000);
}

TEST_F(Parity, WeightingOnRealKittiScans) {
  const auto seqs = testing::KittiSequences();
  if (seqs.empty()) GTEST_SKIP() << "no KITTI data";
  for (const auto& s : seqs)
    for (int k : {0, 7})
      CheckWeighting(testing::KittiScan(s, k), testing::KittiOptions(),
                     "kitti " + s + "/" + std::to_string(k));
  EXPECT_GT(weighted_cells_, 100000);
}

TEST_F(Parity, RasterizeRandomCloudsIncludingCellBorders) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> u(-30.0f, 30.0f), w(0.001f, 4.0f);
  std::uniform_int_distribution<int> k(-300, 300);
  for (int t = 0; t < 4; ++t) {
    WeightedCloud c;
    for (int i = 0; i < 40000; ++i) {
      if (i % 3 == 0)
        c.points.push_back({0.1f * k(rng), 0.1f * k(rng), 0.1f * k(rng), w(rng)});  // on borders
      else
        c.points.push_back({u(rng), u(rng), u(rng) * 0.1f, i % 11 == 0 ? 0.0f : w(rng)});
    }
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    if (t > 0)
      T.linear() = Eigen::AngleAxisd(0.37 * t, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(1000.0 * t, -500.0 * t, 0.5 * t);
    CheckRaster(c, T, GridGeometry::Centered(1000.0 * t, -500.0 * t, 25.0, 0.1),
                "random " + std::to_string(t));
  }
}

TEST_F(Parity, RasterizeIntoAWindowOfAFilledGrid) {
  std::mt19937 rng(21);
  std::uniform_real_distribution<float> u(-8.0f, 8.0f), w(0.01f, 2.0f), wide(-90.0f, 90.0f);
  WeightedCloud small, everywhere;
  for (int i = 0; i < 20000; ++i) small.points.push_back({u(rng), u(rng), u(rng) * 0.2f, w(rng)});
  for (int i = 0; i < 50000; ++i)
    everywhere.points.push_back({wide(rng), wide(rng), u(rng), w(rng)});
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(-60.0, 40.0, 0.0);  // the small cloud near a corner
  CheckRaster(small, T, GridGeometry::Centered(0.0, 0.0, 100.0, 0.1), "window", everywhere);
  const GlRasterParams p =
      internal::MakeRasterParams(GridGeometry::Centered(0.0, 0.0, 100.0, 0.1), T, 20000);
  const internal::GridWindow win =
      internal::PointsWindow(p, reinterpret_cast<const float*>(small.points.data()), 20000);
  EXPECT_LT(static_cast<int64_t>(win.w) * win.h, 2000 * 2000 / 20)
      << "the window should be a small part of the grid";
}

TEST_F(Parity, RasterizeIntoALatticeTile) {
  std::mt19937 rng(33);
  std::uniform_real_distribution<float> u(-40.0f, 40.0f), w(0.01f, 2.0f);
  WeightedCloud c;
  for (int i = 0; i < 30000; ++i) c.points.push_back({u(rng), u(rng), u(rng) * 0.05f, w(rng)});
  MapGeoreference geo;
  geo.origin_x = 350000.0;  // far from zero, like UTM coordinates
  geo.origin_y = 5400000.0;
  geo.tile_cells = 300;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(-1.1, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(geo.origin_x + 61.3, geo.origin_y + 29.9, 1.8);
  for (const TileKey key : {TileKey{2, 1}, TileKey{1, 0}, TileKey{3, 0}}) {
    GridGeometry g;
    g.resolution = geo.resolution;
    g.width = g.height = geo.tile_cells;
    g.origin_x = geo.origin_x + key.tx * geo.tile_cells * geo.resolution;
    g.origin_y = geo.origin_y + key.ty * geo.tile_cells * geo.resolution;
    CheckRaster(c, T, g, "tile " + std::to_string(key.tx), {}, &geo);
  }
}

TEST_F(Parity, RasterizeRealKittiWeightedPoints) {
  const auto seqs = testing::KittiSequences();
  if (seqs.empty()) GTEST_SKIP() << "no KITTI data";
  const KittiSequence seq = KittiSequence::Open(testing::KittiDir(seqs.front()));
  const auto weighted = [&](int k) {
    const internal::PreparedScan in =
        internal::PrepareScan(seq.ReadScan(k), testing::KittiOptions());
    internal::DenseWeights dense;
    cpu_->WeightPoints(in, &dense);
    return internal::CompactWeights(in, dense);
  };
  const WeightedCloud before = weighted(0), cloud = weighted(3);
  const Eigen::Vector3d t = seq.T_w_velo(3).translation();
  CheckRaster(cloud, seq.T_w_velo(3), GridGeometry::Centered(t.x(), t.y(), 60.0, 0.1), "kitti",
              before);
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
  Grid c = a;
  for (int min_points : {1, 3}) {
    GlFinalizeParams f{};
    f.gap_per_m = 65536 / 2;
    f.knee = 65536 * 2;
    f.min_points = min_points;
    f.num_cells = static_cast<int>(g.cells());
    cpu_->FinalizeGrid(f, &a);  // gl_finalize_grid
    ocl_->FinalizeGrid(f, &b);
    ocl_copy_->FinalizeGrid(f, &c);
    EXPECT_EQ(a.value(), b.value());
    EXPECT_EQ(a.value(), c.value());
    EXPECT_GT(a.OccupiedCells(), g.cells() / 2);
  }
}

TEST_F(Parity, ScoreCandidatesOnRandomCloudsAndGrids) {
  for (uint32_t seed = 1; seed <= 4; ++seed) {
    std::mt19937 rng(seed);
    const GridGeometry g = GridGeometry::Centered(500.0 * seed, -300.0, 40.0, 0.1);
    Grid grid(g);
    std::uniform_int_distribution<int> cell(0, static_cast<int>(g.cells()) - 1), m(1, 255);
    for (int i = 0; i < 40000; ++i) grid.value()[cell(rng)] = static_cast<uint8_t>(m(rng));
    const LikelihoodField field = MakeLikelihoodField(grid);
    // Points on cell borders too (multiples of 0.05 m) to exercise the floor.
    WeightedCloud cloud = testing::RandomWeightedCloud(seed, 6000, 35.0f);
    std::uniform_int_distribution<int> k(-600, 600);
    for (int i = 0; i < 2000; ++i)
      cloud.points.push_back({0.05f * k(rng), 0.05f * k(rng), 0.0f, 1.0f});
    SearchParameters s;
    s.linear_window_cells = 8 + seed;
    s.linear_step_cells = 1 + seed % 2;
    s.angular_window_rad = 0.05;
    s.angular_step_rad = 0.01 * seed;
    CheckScoring(cloud, field, {500.0 * seed + 0.37 * seed, -300.0 - 0.21, 0.3 * seed}, s,
                 "random seed " + std::to_string(seed));
  }
}

TEST_F(Parity, ScoreCandidatesRealKittiScanAgainstOtherScans) {
  const auto seqs = testing::KittiSequences();
  if (seqs.empty()) GTEST_SKIP() << "no KITTI data";
  const KittiSequence seq = KittiSequence::Open(testing::KittiDir(seqs.front()));
  const int n = std::min(seq.size(), 10);
  ASSERT_GE(n, 3);
  const int probe = n / 2;
  const auto weighted = [&](int k) {
    const internal::PreparedScan in =
        internal::PrepareScan(seq.ReadScan(k), testing::KittiOptions());
    internal::DenseWeights dense;
    cpu_->WeightPoints(in, &dense);
    return internal::CompactWeights(in, dense);
  };
  const Eigen::Isometry3d T = seq.T_w_velo(probe);
  Grid grid(GridGeometry::Centered(T.translation().x(), T.translation().y(), 70.0, 0.1));
  for (int k = 0; k < n; ++k) {
    if (k == probe) continue;
    const WeightedCloud c = weighted(k);
    cpu_->RasterizePoints(internal::MakeRasterParams(grid.geometry(), seq.T_w_velo(k),
                                                     static_cast<int64_t>(c.points.size())),
                          reinterpret_cast<const float*>(c.points.data()),
                          internal::GridWindow::Full(grid.geometry()), &grid);
  }
  cpu_->FinalizeGrid(internal::MakeFinalizeParams(grid), &grid);
  const LikelihoodField field = MakeLikelihoodField(grid);
  const double yaw = std::atan2(T.linear()(1, 0), T.linear()(0, 0));
  SearchParameters s;
  s.linear_window_cells = 10;
  s.angular_window_rad = 0.03;
  s.angular_step_rad = 0.005;
  CheckScoring(weighted(probe), field,
               {T.translation().x() + 0.33, T.translation().y() - 0.21, yaw + 0.01}, s, "kitti");
}

// gl_score_candidate_list on every level of a likelihood pyramid (branch and bound), with
// candidates whose blocks start outside the field and inside its padding; level 0 also equals
// gl_score_candidates on the same offsets.
TEST_F(Parity, ScoreCandidateListOnEveryPyramidLevel) {
  std::mt19937 rng(21);
  const GridGeometry g = GridGeometry::Centered(-2000.0, 700.0, 20.0, 0.1);
  Grid grid(g);
  std::uniform_int_distribution<int> cell(0, static_cast<int>(g.cells()) - 1), m(1, 255);
  for (int i = 0; i < 8000; ++i) grid.value()[cell(rng)] = static_cast<uint8_t>(m(rng));
  const LikelihoodField field = MakeLikelihoodField(grid);
  const LikelihoodPyramid pyr = MakeLikelihoodPyramid(field, 5);
  const WeightedCloud cloud = testing::RandomWeightedCloud(5, 3000, 18.0f);
  SearchParameters s;
  s.linear_window_cells = 6;
  s.angular_window_rad = 0.02;
  s.angular_step_rad = 0.01;
  const Pose2 pred{-2000.0 + 0.31, 700.0 - 0.17, 0.4};
  const internal::PreparedMatch in = internal::PrepareMatch(cloud, field, pred, s);
  for (auto* b : {cpu_.get(), ocl_.get(), ocl_copy_.get()}) b->BeginCandidateSearch(in, pyr);
  std::uniform_int_distribution<int> a(0, in.params.num_angles - 1), o(-260, 260);
  for (int h = 0; h <= pyr.depth(); ++h) {
    SCOPED_TRACE("level " + std::to_string(h));
    std::vector<int32_t> list;
    for (int k = 0; k < 2000; ++k) list.insert(list.end(), {a(rng), o(rng), o(rng), 0});
    std::vector<int64_t> sa, sb, sc;
    cpu_->ScoreCandidateList(h, list, &sa);
    ocl_->ScoreCandidateList(h, list, &sb);
    ocl_copy_->ScoreCandidateList(h, list, &sc);
    EXPECT_EQ(sa, sb) << "gl_score_candidate_list scores differ";
    EXPECT_EQ(sa, sc) << "gl_score_candidate_list scores differ (copying)";
    EXPECT_GT(std::count_if(sa.begin(), sa.end(), [](int64_t v) { return v > 0; }), 1000);
  }
  // Level 0 against the window kernel: candidate c = (a, jy, jx) has offset (jx - 6, jy - 6).
  std::vector<int32_t> list;
  const GlScoreParams& p = in.params;
  for (int aa = 0; aa < p.num_angles; ++aa)
    for (int jy = 0; jy < p.ny; ++jy)
      for (int jx = 0; jx < p.nx; ++jx)
        list.insert(list.end(), {aa, jx - p.half_x, jy - p.half_y, 0});
  std::vector<int64_t> listed;
  ocl_->ScoreCandidateList(0, list, &listed);
  internal::CandidateScores window;
  cpu_->ScoreCandidates(in, field, &window);
  EXPECT_EQ(listed, window.scores);
}

// The spectral kernels (kernels/spectral.cl) against their twins (fallback-cpu/spectral.cpp), on
// two pairs of real KITTI scan images and rotated, re-windowed pairs (0.3 rad, and small
// rotations, which the twin samples in runs of contiguous loads), under SPOMF with the
// low-pass and the upsampled DFT and under plain POMF with the paraboloid. Each kernel is fed
// the device's own input of that stage, so errors do not compound; the device runs its default
// FFT (VkFFT when built with it) and gridloc's Stockham kernel gl_fft_rows (GRIDLOC_FFT=stockham),
// both against the FFTW twin gl_fft_2d. The tolerances: the per-item
// kernels (pack, cross power, peak rows, peak window, upsampled DFT, magnitude, polar) share
// their helpers and round identically: equal. The FFT (Stockham radix-2/4 on the device, FFTW
// on the CPU): max |difference| <= 2e-6 of the largest magnitude (float rounding over log2 n
// stages; the DC bin of an image dominates).
// End to end (compounded): the same integer peaks, sub-pixel peaks within 1e-3 px, peak values
// within 1e-4, PSRs within 1e-3 relative, polar images within 1e-4 of their RMS.
float MaxAbsDiff(const std::vector<float>& a, const std::vector<float>& b) {
  EXPECT_EQ(a.size(), b.size());
  float d = 0.0f;
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) d = std::max(d, std::fabs(a[i] - b[i]));
  return d;
}

float MaxAbs(const std::vector<float>& a) {
  float m = 0.0f;
  for (float v : a) m = std::max(m, std::fabs(v));
  return m;
}

double Rms(const std::vector<float>& a) {
  double s = 0.0;
  for (float v : a) s += static_cast<double>(v) * v;
  return std::sqrt(s / std::max<size_t>(a.size(), 1));
}

// The CPU twins' samples of one upsampled-DFT level (gl_dft_upsample_rows, then _cols).
std::vector<float> TwinUpsampled(const GlUpsampleParams& up, const std::vector<float>& cross_power,
                                 const std::vector<float>& kx, const std::vector<float>& ky) {
  std::vector<float> t(2 * static_cast<size_t>(up.num_pairs) * up.count_y * up.samples),
      out(static_cast<size_t>(up.num_pairs) * up.samples * up.samples);
  cpu::gl_dft_upsample_rows(up, cross_power.data(), kx.data(), t.data());
  cpu::gl_dft_upsample_cols(up, t.data(), ky.data(), out.data());
  return out;
}

TEST_F(Parity, SpectralKernelsOnRealKittiImages) {
  const auto seqs = testing::KittiSequences();
  if (seqs.empty()) GTEST_SKIP() << "no KITTI data";
  const KittiSequence seq = KittiSequence::Open(testing::KittiDir(seqs.front()));
  const int w = 512, h = 256;
  GridGeometry g;
  g.resolution = 0.1;
  g.width = w;
  g.height = h;
  g.origin_x = -(w / 2 + 0.5) * g.resolution;
  g.origin_y = -(h / 2 + 0.5) * g.resolution;
  // Scans 0 and 2 in the frame of scan 0, as the reference images; scan 2 shifted as moving.
  std::vector<float> refs, movs;
  for (int k : {0, 2}) {
    const internal::PreparedScan in =
        internal::PrepareScan(seq.ReadScan(k), testing::KittiOptions());
    internal::DenseWeights dense;
    cpu_->WeightPoints(in, &dense);
    const Eigen::Isometry3d T = seq.T_w_velo(k);
    const Pose2 pose{T.translation().x(), T.translation().y(),
                     std::atan2(T.linear()(1, 0), T.linear()(0, 0))};
    const Image img = ImageFromCloud(internal::CompactWeights(in, dense), pose, g);
    refs.insert(refs.end(), img.data.begin(), img.data.end());
    const Image moved = ImageFromCloud(internal::CompactWeights(in, dense),
                                       {pose.x + 0.37, pose.y - 0.81, pose.yaw}, g);
    movs.insert(movs.end(), moved.data.begin(), moved.data.end());
  }
  const std::vector<internal::PairSpec> pairs = {
      {0, 0, false, 0.0, 0.0, 0.0},
      {1, 1, false, 0.0, 3.7, -8.1},
      {0, 1, true, 0.3, 2.5, -1.25},
      {1, 1, true, 0.008, 0.0, 0.0},  // long runs in the twin
      {0, 1, true, -0.012, 1.0, 2.0}};
  setenv("GRIDLOC_FFT", "stockham", 1);
  const std::unique_ptr<internal::Backend> stockham = testing::MakeBackend("opencl");
  unsetenv("GRIDLOC_FFT");
  PhaseCorrelationOptions pomf;
  pomf.cross_power = CrossPower::kPomf;
  pomf.subpixel = SubPixel::kParaboloid;
  pomf.lowpass_sigma = 0.0;
  pomf.max_shift = 40;  // gl_peak_rows' bounded search
  for (const PhaseCorrelationOptions& o : {PhaseCorrelationOptions{}, pomf}) {
    SCOPED_TRACE(o.cross_power == CrossPower::kPomf ? "POMF, paraboloid, max_shift 40"
                                                    : "SPOMF, upsampled");
    const internal::SpectralInput in =
        internal::PrepareSpectral(w, h, refs.data(), 2, movs.data(), 2, pairs, o, true, true);
    const GlSpectralParams& p = in.params;
    // A single call's pair (the second scans'): its two slots share a plane, which it has to
    // itself.
    const size_t plane = static_cast<size_t>(w) * h;
    const internal::PairSpec single_pair{0, 0, false, 0.0, 3.7, -8.1};
    const internal::SpectralInput single = internal::PrepareSpectral(
        w, h, refs.data() + plane, 1, movs.data() + plane, 1, {single_pair}, o, true, true);
    ASSERT_EQ(single.pairs, (std::vector<int32_t>{0, 1}));
    // The low-passed SPOMF runs on decimated surfaces, the unfiltered POMF on every pixel.
    EXPECT_EQ(p.decimate, o.lowpass_sigma > 0.0 ? 1 : 0);
    internal::SpectralOutput a, a_fast;
    a.keep_stages = true;
    cpu_->PhaseCorrelate(in, &a);
    // Without kept stages a decimated batch transforms only the band's columns on the CPU
    // (gl_fft_2d_band): the same peaks to the FFT's rounding.
    cpu_->PhaseCorrelate(in, &a_fast);
    ASSERT_EQ(a_fast.peaks.size(), a.peaks.size());
    for (size_t i = 0; i < a.peaks.size(); ++i) {
      EXPECT_NEAR(a_fast.peaks[i].sub_x, a.peaks[i].sub_x, 1e-4);
      EXPECT_NEAR(a_fast.peaks[i].sub_y, a.peaks[i].sub_y, 1e-4);
      EXPECT_NEAR(a_fast.peaks[i].psr, a.peaks[i].psr, 1e-4 * a.peaks[i].psr);
    }
    if (o.subpixel == SubPixel::kUpsampledDft) {
      // A single pair's upsampled DFT, folded to the band's rows 0 .. band_y (UpsampleTables),
      // gives the samples of the full sums: those of the same pair twice in one plane (Q + i Q,
      // whose real part's DFT is Q's), every row summed, on the same grid.
      const internal::SpectralInput twice =
          internal::PrepareSpectral(w, h, refs.data() + plane, 1, movs.data() + plane, 1,
                                    {single_pair, single_pair}, o, true, true);
      const auto upsampled = [&](const internal::SpectralInput& batch, GlUpsampleParams* up) {
        internal::SpectralOutput c;
        c.keep_stages = true;
        cpu_->PhaseCorrelate(batch, &c);
        const std::vector<double> cx(batch.params.num_pairs, 3.7), cy(batch.params.num_pairs, -8.1);
        std::vector<float> kx, ky;
        internal::UpsampleTables(batch, cx, cy, GL_UPSAMPLE_FINE_SAMPLES, 0.05, up, &kx, &ky);
        std::vector<float> out = TwinUpsampled(*up, c.cross_power, kx, ky);
        out.resize(static_cast<size_t>(up->samples) * up->samples);  // the first pair's
        return out;
      };
      GlUpsampleParams folded, full;
      const std::vector<float> a1 = upsampled(single, &folded), a2 = upsampled(twice, &full);
      EXPECT_EQ(folded.count_y, folded.band_y + 1) << "a single pair's rows are not folded";
      EXPECT_EQ(full.count_y, 2 * full.band_y + 1);
      EXPECT_LE(MaxAbsDiff(a1, a2), 1e-5 * MaxAbs(a2)) << "the folded sums differ";
    }
    // The device FFT (VkFFT when built with it) and gridloc's own Stockham kernels.
    for (internal::Backend* device : {ocl_.get(), stockham.get()}) {
      SCOPED_TRACE(device == ocl_.get() ? "default device FFT" : "GRIDLOC_FFT=stockham");
      internal::SpectralOutput b;
      b.keep_stages = true;
      device->PhaseCorrelate(in, &b);
      std::vector<float> twin(b.spectrum.size());

      EXPECT_EQ(a.packed, b.packed) << "gl_spectral_pack differs";
      cpu::gl_fft_2d(w, h, gl_spectrum_planes(&p), -1, 1.0f, b.packed.data(), twin.data());
      const double fwd = MaxAbsDiff(twin, b.spectrum) / MaxAbs(twin);
      EXPECT_LE(fwd, 2e-6) << "forward FFT";
      twin.resize(b.cross_power.size());
      cpu::gl_cross_power(p, b.spectrum.data(), in.pairs.data(), in.lowpass_x.data(),
                          in.lowpass_y.data(), twin.data());
      EXPECT_EQ(twin, b.cross_power) << "gl_cross_power differs";
      internal::SpectralOutput b1;
      b1.keep_stages = true;
      device->PhaseCorrelate(single, &b1);
      std::vector<float> twin1(b1.cross_power.size());
      cpu::gl_cross_power(single.params, b1.spectrum.data(), single.pairs.data(),
                          single.lowpass_x.data(), single.lowpass_y.data(), twin1.data());
      EXPECT_EQ(twin1, b1.cross_power) << "gl_cross_power of a single pair differs";
      cpu::gl_fft_2d(gl_surface_width(&p), gl_surface_height(&p), gl_correlation_planes(&p), +1,
                     p.scale, b.cross_power.data(), twin.data());
      const double inv = MaxAbsDiff(twin, b.correlation) / MaxAbs(twin);
      EXPECT_LE(inv, 2e-6) << "inverse FFT";
      // The CPU backend's inverse of this batch, whose fifth pair has no partner in its plane:
      // that plane's Hermitian cross power by the real DFT (gl_fft_2d_real), the complex DFT's
      // values and no imaginary parts; below the real DFT's size (the decimated surfaces here),
      // the complex DFT's own.
      ASSERT_EQ(p.num_pairs % 2, 1);
      const int sw = gl_surface_width(&p), sh = gl_surface_height(&p);
      std::vector<float> real_dft(twin.size());
      cpu::gl_fft_2d_real(sw, sh, gl_correlation_planes(&p), p.band_x, p.scale,
                          b.cross_power.data(), real_dft.data());
      if (int64_t{sw} * sh >= cpu::kRealDftMinPixels) {
        EXPECT_LE(MaxAbsDiff(real_dft, twin) / MaxAbs(twin), 1e-6) << "gl_fft_2d_real";
        const size_t last = 2 * static_cast<size_t>(gl_correlation_planes(&p) - 1) * sw * sh;
        for (size_t i = last + 1; i < real_dft.size(); i += 2) ASSERT_EQ(real_dft[i], 0.0f);
      } else {
        EXPECT_EQ(real_dft, twin) << "gl_fft_2d_real below its size";
      }
      std::printf(
          "%s vs FFTW on the same input, max |difference| / max |value|: forward "
          "%.2e, inverse %.2e\n",
          device == ocl_.get() ? "device FFT" : "Stockham FFT", fwd, inv);
      std::vector<float> stats(b.row_stats.size()), window(b.window.size());
      std::vector<int32_t> arg(b.row_arg.size());
      cpu::gl_peak_rows(p, b.correlation.data(), stats.data(), arg.data());
      EXPECT_EQ(stats, b.row_stats) << "gl_peak_rows statistics differ";
      EXPECT_EQ(arg, b.row_arg) << "gl_peak_rows argmax differs";
      cpu::gl_gather_peak(p, b.correlation.data(), b.window_at.data(), b.window_radius,
                          window.data());
      EXPECT_EQ(window, b.window) << "gl_gather_peak differs";
      if (o.subpixel == SubPixel::kUpsampledDft) {
        EXPECT_EQ(TwinUpsampled(b.upsample_params, b.cross_power, b.upsample_kx, b.upsample_ky),
                  b.upsampled)
            << "gl_dft_upsample_rows/cols differ";
        // A single pair's, over the band's rows 0 .. band_y only (UpsampleTables).
        EXPECT_EQ(b1.upsample_params.count_y, b1.upsample_params.band_y + 1);
        EXPECT_EQ(TwinUpsampled(b1.upsample_params, b1.cross_power, b1.upsample_kx, b1.upsample_ky),
                  b1.upsampled)
            << "a single pair's gl_dft_upsample_rows/cols differ";
      }

      ASSERT_EQ(a.peaks.size(), b.peaks.size());
      double sub_diff = 0.0;
      for (size_t i = 0; i < a.peaks.size(); ++i) {
        SCOPED_TRACE("pair " + std::to_string(i));
        sub_diff = std::max({sub_diff, std::fabs(a.peaks[i].sub_x - b.peaks[i].sub_x),
                             std::fabs(a.peaks[i].sub_y - b.peaks[i].sub_y)});
        EXPECT_EQ(a.peaks[i].x, b.peaks[i].x);
        EXPECT_EQ(a.peaks[i].y, b.peaks[i].y);
        EXPECT_NEAR(a.peaks[i].sub_x, b.peaks[i].sub_x, 1e-3);
        EXPECT_NEAR(a.peaks[i].sub_y, b.peaks[i].sub_y, 1e-3);
        EXPECT_NEAR(a.peaks[i].sub_value, b.peaks[i].sub_value, 1e-4);
        EXPECT_NEAR(a.peaks[i].psr, b.peaks[i].psr, 1e-3 * a.peaks[i].psr);
        EXPECT_GT(a.peaks[i].psr, 10.0) << "a real match";
      }
      std::printf("end to end, cpu vs opencl: largest sub-pixel peak difference %.2e px\n",
                  sub_diff);
      // The imposed shift of the first two pairs (same scan moved 0.37, -0.81 m = 3.7, -8.1 px;
      // one pass, no re-centred window: a sanity check, tests/integration measures accuracy).
      EXPECT_NEAR(internal::ToPhaseCorrelation(b.peaks[0], w, h).dx, 3.7, 0.2);
      EXPECT_NEAR(internal::ToPhaseCorrelation(b.peaks[1], w, h).dy, -8.1, 0.2);

      // Polar magnitude spectra of the same batch.
      const internal::PolarRequest r = internal::PreparePolar(in, 256, 128, 0.02);
      internal::PolarOutput pa, pb;
      pa.keep_stages = pb.keep_stages = true;
      cpu_->PolarSpectra(in, r, &pa);
      device->PolarSpectra(in, r, &pb);
      std::vector<float> mag(pb.magnitude.size()), polar(pb.polar.size());
      cpu::gl_magnitude_spectra(p, b.spectrum.data(), in.pairs.data(), r.hx.data(), r.hy.data(),
                                mag.data());
      EXPECT_EQ(mag, pb.magnitude) << "gl_magnitude_spectra differs";
      cpu::gl_polar_resample(r.params, pb.magnitude.data(), r.trig.data(), polar.data());
      EXPECT_EQ(polar, pb.polar) << "gl_polar_resample differs";
      EXPECT_LE(MaxAbsDiff(pa.polar, pb.polar), 1e-4 * Rms(pa.polar)) << "polar end to end";
    }
  }
}

}  // namespace
}  // namespace gridloc
