// Point weighting properties on generated scenes, for every backend: flat ground gets no weight,
// walls get high weight, a 0.15 m curb at 10 m is found, every point is accounted for, and bad
// input is refused with gridloc::Error.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

class Weighting : public ::testing::TestWithParam<std::string> {
 protected:
  Engine engine_ = testing::MakeEngine(GetParam());
};

Scan Sweep(const Scene& scene, const BeamTable& beams, double height, uint32_t seed,
           double noise = 0.01) {
  LidarModel lidar;
  lidar.beams = beams;
  lidar.range_noise = noise;
  lidar.azimuth_steps = beams.size() > 16 ? 2000 : 1875;
  return SimulateScan(scene, lidar, testing::StreetPose(0.0, 0.0, height), seed);
}

void ExpectAccounted(const WeightedCloud& c) {
  const WeightingStats& s = c.stats;
  EXPECT_EQ(s.input_points,
            s.invalid_points + s.out_of_range + s.unassigned + s.collisions + s.cells_occupied);
  EXPECT_EQ(s.weighted_points, static_cast<int64_t>(c.points.size()));
  EXPECT_LE(s.weighted_points, s.ring_features + s.vertical_features);
  for (const auto& p : c.points) EXPECT_GT(p.w, 0.0f);
}

TEST_P(Weighting, FlatGroundGetsNoWeight) {
  const Scene flat;  // ground plane only
  for (const BeamTable& beams : {BeamTable::Vlp16(), BeamTable::Hdl64e()}) {
    for (uint32_t seed : {1u, 2u, 3u}) {
      WeightingOptions o = testing::Vlp16Options(1.8);
      o.beams = beams;
      const WeightedCloud c = engine_.WeightPoints(Sweep(flat, beams, 1.8, seed), o);
      ExpectAccounted(c);
      EXPECT_GT(c.stats.cells_occupied, 10000) << beams.name;
      EXPECT_EQ(c.stats.weighted_points, 0) << beams.name << " seed " << seed;
    }
  }
}

TEST_P(Weighting, VerticalWallGetsHighWeight) {
  Scene s;
  s.boxes.push_back({{10.0, -20.0, 0.0}, {12.0, 20.0, 6.0}});  // a facade 10 m ahead
  const WeightedCloud c =
      engine_.WeightPoints(Sweep(s, BeamTable::Vlp16(), 1.8, 7), testing::Vlp16Options(1.8));
  ExpectAccounted(c);
  int on_wall = 0, off_wall = 0;
  double wall_weight = 0.0;
  for (const auto& p : c.points) {
    if (std::fabs(p.x - 10.0f) < 0.1f && std::fabs(p.y) < 15.0f) {
      ++on_wall;
      wall_weight += p.w;
    } else if (p.x < 9.7f) {
      ++off_wall;  // the road in front of the wall (points at its foot belong to the wall's cells)
    }
  }
  // Every firing that hits the wall face with a beam below it on the wall or the ground.
  EXPECT_GT(on_wall, 2000);
  EXPECT_GT(wall_weight / on_wall, 0.9);
  EXPECT_EQ(off_wall, 0);
  EXPECT_GT(c.stats.ring_features, 1000);
  EXPECT_GT(c.stats.vertical_features, 1000);
}

TEST_P(Weighting, CurbOf15CmIsDetectedAt10m) {
  Scene s;
  s.boxes.push_back({{-40.0, 10.0, 0.0}, {40.0, 13.0, 0.15}});  // sidewalk, curb line at y = 10
  for (uint32_t seed : {11u, 12u}) {
    WeightingOptions o = testing::Vlp16Options(1.8);
    o.vertical_surfaces = false;  // the curb is Guo's ring-compression feature
    const WeightedCloud c = engine_.WeightPoints(Sweep(s, BeamTable::Vlp16(), 1.8, seed), o);
    ExpectAccounted(c);
    int behind_curb = 0, elsewhere = 0;
    for (const auto& p : c.points) {
      if (p.y > 9.95f && p.y < 11.5f && std::fabs(p.x) < 15.0f)
        ++behind_curb;
      else if (!(p.y > 9.95f && p.y < 13.05f))
        ++elsewhere;
    }
    EXPECT_GE(behind_curb, 30) << "seed " << seed;
    EXPECT_EQ(elsewhere, 0) << "weighted points off the sidewalk";
  }
}

TEST_P(Weighting, ExtractorsAreSelectableAndCombine) {
  const Scan scan = testing::Vlp16StreetScan(3);
  WeightingOptions ring = testing::Vlp16Options(), vert = ring, both = ring;
  ring.vertical_surfaces = false;
  vert.ring_compression = false;
  const WeightedCloud cr = engine_.WeightPoints(scan, ring);
  const WeightedCloud cv = engine_.WeightPoints(scan, vert);
  const WeightedCloud cb = engine_.WeightPoints(scan, both);
  EXPECT_EQ(cr.stats.vertical_features, 0);
  EXPECT_EQ(cv.stats.ring_features, 0);
  EXPECT_GT(cr.stats.ring_features, 500);
  EXPECT_GT(cv.stats.vertical_features, 500);
  EXPECT_EQ(cb.stats.ring_features, cr.stats.ring_features);
  EXPECT_EQ(cb.stats.vertical_features, cv.stats.vertical_features);
  EXPECT_GE(cb.stats.weighted_points, std::max(cr.stats.weighted_points, cv.stats.weighted_points));
  ExpectAccounted(cb);
}

TEST_P(Weighting, BeamsFromElevationMatchTheRingField) {
  // Noise-free VLP-16 points lie exactly on their beam's cone: deriving the beam from the
  // elevation must give the same rows, hence the same weighted cloud, as the ring field.
  Scene scene = Scene::Street(4);
  LidarModel lidar;
  lidar.range_noise = 0.0;
  Scan scan = SimulateScan(scene, lidar, testing::StreetPose(0.0), 5);
  const WeightedCloud a = engine_.WeightPoints(scan, testing::Vlp16Options());
  scan.ring.clear();
  const WeightedCloud b = engine_.WeightPoints(scan, testing::Vlp16Options());
  EXPECT_EQ(a.stats.ring_source, RingSource::kRingField);
  EXPECT_EQ(b.stats.ring_source, RingSource::kElevation);
  ASSERT_EQ(a.points.size(), b.points.size());
  for (size_t i = 0; i < a.points.size(); ++i) {
    EXPECT_EQ(a.points[i].x, b.points[i].x);
    EXPECT_EQ(a.points[i].w, b.points[i].w);
  }
}

TEST_P(Weighting, KittiRingsComeFromTheAzimuthWrap) {
  if (testing::KittiSequences().empty()) GTEST_SKIP() << "no KITTI data";
  const WeightedCloud c =
      engine_.WeightPoints(testing::KittiScan("02", 0), testing::KittiOptions());
  EXPECT_EQ(c.stats.ring_source, RingSource::kAzimuthWrap);
  EXPECT_EQ(c.stats.rows, 64);
  ExpectAccounted(c);
}

ErrorCode CodeOf(const Engine& e, const Scan& s, const WeightingOptions& o) {
  return testing::ErrorCodeOf([&] { e.WeightPoints(s, o); });
}

TEST_P(Weighting, RefusesInvalidInput) {
  const WeightingOptions o = testing::Vlp16Options();
  const Scan good = testing::Vlp16StreetScan(2);
  EXPECT_EQ(CodeOf(engine_, Scan{}, o), ErrorCode::kInvalidInput);  // empty scan
  for (float bad :
       {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity()}) {
    Scan s = good;
    s.points[100].y = bad;
    EXPECT_EQ(CodeOf(engine_, s, o), ErrorCode::kInvalidInput);
    WeightingOptions skip = o;
    skip.skip_invalid_points = true;
    const WeightedCloud c = engine_.WeightPoints(s, skip);
    EXPECT_EQ(c.stats.invalid_points, 1);
    ExpectAccounted(c);
  }
  Scan wrong_ring = good;
  wrong_ring.ring[5] = 16;  // a 16-beam table has rings 0..15
  EXPECT_EQ(CodeOf(engine_, wrong_ring, o), ErrorCode::kInvalidInput);
  Scan short_ring = good;
  short_ring.ring.pop_back();
  EXPECT_EQ(CodeOf(engine_, short_ring, o), ErrorCode::kInvalidInput);
  WeightingOptions bad = o;
  bad.beams.elevation_deg.clear();
  EXPECT_EQ(CodeOf(engine_, good, bad), ErrorCode::kInvalidArgument);
  bad = o;
  bad.alpha = 0.8f;  // alpha >= beta
  EXPECT_EQ(CodeOf(engine_, good, bad), ErrorCode::kInvalidArgument);
  bad = o;
  bad.ring_beams = {3, 40};
  EXPECT_EQ(CodeOf(engine_, good, bad), ErrorCode::kInvalidArgument);
  bad = o;
  bad.ring_source = RingSource::kAzimuthWrap;  // firing order, not ring by ring: wrong ring count
  Scan no_ring = good;
  no_ring.ring.clear();
  EXPECT_EQ(CodeOf(engine_, no_ring, bad), ErrorCode::kInvalidInput);
  bad = o;
  bad.mount_height = 0.0f;
  EXPECT_EQ(CodeOf(engine_, good, bad), ErrorCode::kInvalidArgument);
}

INSTANTIATE_TEST_SUITE_P(Backends, Weighting, ::testing::ValuesIn(testing::BackendKinds()),
                         [](const auto& info) { return info.param; });

}  // namespace
}  // namespace gridloc

namespace gridloc {
namespace {

// The range-image column starts from a polynomial atan2; it must stay within a small fraction
// of a column (2 pi / 2048 = 3.1e-3 rad) of the true angle, and the exact border correction must
// give the true column.
TEST(RangeImage, FastAtan2AndColumnsAreExact) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<float> u(-50.0f, 50.0f);
  const int bins = 2048;
  std::vector<float> border(2 * (bins + 1));
  for (int b = 0; b <= bins; ++b) {
    border[2 * b] = static_cast<float>(std::cos(-M_PI + 2.0 * M_PI * b / bins));
    border[2 * b + 1] = static_cast<float>(std::sin(-M_PI + 2.0 * M_PI * b / bins));
  }
  double worst = 0.0;
  int wrong = 0;
  for (int i = 0; i < 200000; ++i) {
    const float x = u(rng), y = i % 97 == 0 ? 0.0f : u(rng);
    worst = std::max(worst, std::fabs(static_cast<double>(gl_fast_atan2(y, x)) -
                                      std::atan2(static_cast<double>(y), x)));
    const double a = std::atan2(static_cast<double>(y), static_cast<double>(x));
    const int exact =
        std::min(bins - 1, static_cast<int>(std::floor((a + M_PI) * bins / (2.0 * M_PI))));
    const int col = gl_azimuth_column(x, y, bins, border.data());
    // Points within float rounding of a border may go either way, the same way on every device.
    const double to_border = std::fabs(std::remainder(a + M_PI, 2.0 * M_PI / bins));
    if (col != exact && to_border > 1e-5) ++wrong;
  }
  EXPECT_LT(worst, 2e-5);
  EXPECT_EQ(wrong, 0);
  EXPECT_EQ(gl_azimuth_column(0.0f, 0.0f, bins, border.data()), -1);
}

}  // namespace
}  // namespace gridloc
