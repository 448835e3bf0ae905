// Candidate scoring properties for every backend (Guo §IV-B eqs. 9-10): the true pose scores
// highest, an imposed offset anywhere in the window is recovered (and refined below one step), a
// featureless corridor is uncertain along itself, bad input is refused; and the likelihood field.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <random>

#include "host/scan_match.hpp"
#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

constexpr double kRes = 0.1;

using testing::StreetMap;

SearchParameters Window() {
  SearchParameters s;
  s.linear_window_cells = 10;  // +-1 m
  s.linear_step_cells = 1;
  s.angular_window_rad = 2.0 * M_PI / 180.0;
  s.angular_step_rad = 0.5 * M_PI / 180.0;
  return s;
}

class ScoreCandidates : public ::testing::TestWithParam<std::string> {
 protected:
  Engine engine_ = testing::MakeEngine(GetParam());
};

TEST(LikelihoodField, PeaksOnOccupiedCellsAndFallsOff) {
  Grid grid(GridGeometry::Centered(0.0, 0.0, 2.0, kRes));
  const int64_t c = grid.CellIndex(0.05, 0.05);
  grid.value()[c] = 255;
  const LikelihoodField f = MakeLikelihoodField(grid);
  const int w = grid.geometry().width;
  EXPECT_EQ(f.value[c], LikelihoodField::kLikelihoodMax);
  EXPECT_LT(f.value[c + 1], f.value[c]);
  EXPECT_EQ(f.value[c + 1], f.value[c - 1]);
  EXPECT_EQ(f.value[c + 1], f.value[c + w]);
  EXPECT_LT(f.value[c + w + 1], f.value[c + 1]);
  EXPECT_NEAR(f.value[c + 1], 65535.0 * std::exp(-0.5 / (1.5 * 1.5)), 1.0);
  EXPECT_EQ(f.value[c + 5], 0) << "beyond radius_cells";
  EXPECT_THROW(MakeLikelihoodField(Grid{}), Error);
  LikelihoodOptions bad;
  bad.sigma_cells = 0.0;
  EXPECT_THROW(MakeLikelihoodField(grid, bad), Error);
}

// The field on a random grid equals its definition, the 2D max over the square of
// M(q) g(dx) g(dy) evaluated cell by cell (the same float products), borders included.
TEST(LikelihoodField, EqualsTheMaxOverTheSquareCellByCell) {
  GridGeometry geo;
  geo.resolution = kRes;
  geo.width = 37;
  geo.height = 300;  // more than two of the implementation's blocks of 128 rows
  Grid grid(geo);
  std::mt19937 rng(4);
  std::uniform_int_distribution<int> v(0, 255), sparse(0, 9);
  for (uint8_t& m : grid.value()) m = sparse(rng) == 0 ? static_cast<uint8_t>(v(rng)) : 0;
  for (int r : {0, 2, 4}) {
    LikelihoodOptions o;
    o.radius_cells = r;
    const LikelihoodField f = MakeLikelihoodField(grid, o);
    std::vector<float> g(r + 1);
    for (int d = 0; d <= r; ++d)
      g[d] = static_cast<float>(std::exp(-0.5 * d * d / (o.sigma_cells * o.sigma_cells)));
    int wrong = 0;
    for (int y = 0; y < geo.height; ++y)
      for (int x = 0; x < geo.width; ++x) {
        float best = 0.0f;
        for (int dy = -r; dy <= r; ++dy)
          for (int dx = -r; dx <= r; ++dx) {
            const int qx = x + dx, qy = y + dy;
            if (qx < 0 || qy < 0 || qx >= geo.width || qy >= geo.height) continue;
            const float m = static_cast<float>(grid.value()[qy * geo.width + qx]);
            best = std::max(best, (m * g[std::abs(dx)]) * g[std::abs(dy)]);
          }
        const float q = std::min(std::rint(best * (65535.0f / 255.0f)), 65535.0f);
        wrong += f.value[y * geo.width + x] != static_cast<uint16_t>(q);
      }
    EXPECT_EQ(wrong, 0) << "radius " << r;
    // Written into a reused field (a larger array full of other values, another geometry): the
    // same field, at this geometry.
    LikelihoodField reused;
    reused.geometry.width = reused.geometry.height = 999;
    reused.value.assign(static_cast<size_t>(geo.cells()) + 1234, 777);
    MakeLikelihoodField(geo, grid.value(), o, &reused);
    EXPECT_EQ(reused.geometry.width, geo.width);
    EXPECT_EQ(reused.geometry.height, geo.height);
    EXPECT_EQ(reused.value, f.value) << "radius " << r;
  }
}

// Built a slice of rows at a time (MakeLikelihoodFieldRows: slices of 1 row, of a block's
// start and end, a slice over the last rows, none), in any order and into an array of other
// values, the field is the whole build's bit for bit; rows outside the grid are refused.
TEST(LikelihoodField, SlicesOfRowsMakeTheSameField) {
  GridGeometry geo;
  geo.resolution = kRes;
  geo.width = 53;
  geo.height = 301;
  Grid grid(geo);
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> v(0, 255), sparse(0, 7);
  for (uint8_t& m : grid.value()) m = sparse(rng) == 0 ? static_cast<uint8_t>(v(rng)) : 0;
  const LikelihoodOptions o;
  const LikelihoodField whole = MakeLikelihoodField(grid, o);
  const std::vector<std::pair<int, int>> slices = {{250, 301}, {0, 1},    {1, 76},   {76, 76},
                                                   {129, 250}, {76, 128}, {128, 129}};
  LikelihoodField sliced;
  sliced.value.assign(static_cast<size_t>(geo.cells()), 4321);
  int64_t covered = 0;
  for (const auto& [y0, y1] : slices) {
    MakeLikelihoodFieldRows(geo, grid.value(), o, y0, y1, &sliced);
    covered += y1 - y0;
  }
  ASSERT_EQ(covered, geo.height);
  EXPECT_EQ(sliced.geometry.height, geo.height);
  EXPECT_EQ(sliced.value, whole.value);
  // A slice writes its own rows only.
  LikelihoodField part;
  part.value.assign(static_cast<size_t>(geo.cells()), 4321);
  MakeLikelihoodFieldRows(geo, grid.value(), o, 100, 200, &part);
  for (int y : {99, 100, 199, 200}) {
    const auto row = [&](const LikelihoodField& f) {
      return std::vector<uint16_t>(f.value.begin() + y * geo.width,
                                   f.value.begin() + (y + 1) * geo.width);
    };
    if (y >= 100 && y < 200)
      EXPECT_EQ(row(part), row(whole)) << "row " << y;
    else
      EXPECT_EQ(row(part), std::vector<uint16_t>(geo.width, 4321)) << "row " << y;
  }
  for (const auto& [y0, y1] : std::vector<std::pair<int, int>>{{-1, 5}, {7, 6}, {0, 302}})
    EXPECT_THROW(MakeLikelihoodFieldRows(geo, grid.value(), o, y0, y1, &part), Error)
        << y0 << " .. " << y1;
}

TEST_P(ScoreCandidates, TruePoseScoresHighestOnRandomStreets) {
  for (uint32_t seed : {3u, 8u}) {
    const Scene scene = Scene::Street(seed);
    const LikelihoodField field = MakeLikelihoodField(StreetMap(engine_, scene, 100 * seed));
    const double x = -6.0 + 3.0 * seed;
    const WeightedCloud cloud =
        engine_.WeightPoints(SimulateScan(scene, LidarModel{}, testing::StreetPose(x), 7 * seed),
                             testing::Vlp16Options());
    const ScanMatchResult r = engine_.ScoreCandidates(cloud, field, {x, -1.5, 0.0}, Window());
    SCOPED_TRACE("seed " + std::to_string(seed));
    EXPECT_EQ(r.candidates, 9 * 21 * 21);
    EXPECT_EQ(r.best_index, (4 * 21 + 10) * 21 + 10) << "the prediction is the true pose";
    EXPECT_NEAR(r.best_pose.x, x, 1e-9);
    EXPECT_GT(r.best_measurement, 0.3);
    EXPECT_GT(r.max_score, r.mean_score);
    EXPECT_LT(r.peak_ratio, 1.0);
  }
}

TEST_P(ScoreCandidates, RecoversAnImposedOffsetAnywhereInTheWindow) {
  const Scene scene = Scene::Street(5);
  const LikelihoodField field = MakeLikelihoodField(StreetMap(engine_, scene, 500));
  const WeightedCloud cloud = engine_.WeightPoints(
      SimulateScan(scene, LidarModel{}, testing::StreetPose(2.0), 77), testing::Vlp16Options());
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> lin(-0.9, 0.9), ang(-1.8, 1.8);
  const SearchParameters s = Window();
  double refined_err = 0.0;
  for (int t = 0; t < 5; ++t) {
    const double ox = lin(rng), oy = lin(rng), oth = ang(rng) * M_PI / 180.0;
    const Pose2 prediction{2.0 + ox, -1.5 + oy, oth};
    const ScanMatchResult r = engine_.ScoreCandidates(cloud, field, prediction, s);
    SCOPED_TRACE("offset " + std::to_string(ox) + " " + std::to_string(oy) + " " +
                 std::to_string(oth));
    EXPECT_LE(std::fabs(r.best_pose.x - 2.0), kRes + 1e-6);
    EXPECT_LE(std::fabs(r.best_pose.y + 1.5), kRes + 1e-6);
    EXPECT_LE(std::fabs(r.best_pose.yaw), s.angular_step_rad + 1e-9);
    EXPECT_LT(std::fabs(r.refined_pose.x - 2.0), 0.5 * kRes);
    EXPECT_LT(std::fabs(r.refined_pose.y + 1.5), 0.5 * kRes);
    EXPECT_LT(std::fabs(r.refined_pose.yaw), 0.5 * s.angular_step_rad);
    refined_err = std::max(
        {refined_err, std::fabs(r.refined_pose.x - 2.0), std::fabs(r.refined_pose.y + 1.5)});
  }
  RecordProperty("max_refined_error_m", std::to_string(refined_err));
}

TEST_P(ScoreCandidates, MotionPriorPullsTowardsThePrediction) {
  const Scene scene = Scene::Street(5);
  const LikelihoodField field = MakeLikelihoodField(StreetMap(engine_, scene, 500));
  const WeightedCloud cloud = engine_.WeightPoints(
      SimulateScan(scene, LidarModel{}, testing::StreetPose(2.0), 78), testing::Vlp16Options());
  const Pose2 prediction{2.5, -1.5, 0.0};
  const ScanMatchResult free = engine_.ScoreCandidates(cloud, field, prediction, Window());
  MotionPrior tight;
  tight.sigma_xy = 0.02;
  tight.sigma_yaw = 0.001;
  const ScanMatchResult held = engine_.ScoreCandidates(cloud, field, prediction, Window(), tight);
  EXPECT_NEAR(free.best_pose.x, 2.0, kRes + 1e-6);
  EXPECT_NEAR(held.best_pose.x, 2.5, kRes + 1e-6) << "a tight prior keeps the prediction";
  EXPECT_LE(held.best_score, held.best_measurement);
}

TEST_P(ScoreCandidates, CorridorIsUncertainAlongItself) {
  Scene corridor;
  corridor.boxes.push_back({{-400.0, 4.0, 0.0}, {400.0, 4.5, 6.0}});
  corridor.boxes.push_back({{-400.0, -7.5, 0.0}, {400.0, -7.0, 6.0}});
  const LikelihoodField field = MakeLikelihoodField(StreetMap(engine_, corridor, 900));
  const WeightedCloud cloud = engine_.WeightPoints(
      SimulateScan(corridor, LidarModel{}, testing::StreetPose(0.0), 901), testing::Vlp16Options());
  const ScanMatchResult r = engine_.ScoreCandidates(cloud, field, {0.0, -1.5, 0.0}, Window());
  EXPECT_NEAR(r.best_pose.y, -1.5, kRes + 1e-6);
  EXPECT_GT(r.covariance(0, 0), 10.0 * r.covariance(1, 1))
      << "along the corridor " << r.covariance(0, 0) << " across " << r.covariance(1, 1);
  EXPECT_GT(r.peak_ratio, 0.0);
}

// Branch and bound over the field's max pyramid returns what scoring every candidate returns: the
// same best candidate and posterior, the same second distinct peak (when above its floor), the
// same refinement and covariance; on random scenes and a street scan, with and without a motion
// prior, at several depths; a budget below the search's need stops it without a match.
TEST_P(ScoreCandidates, BranchAndBoundEqualsScoringEveryCandidate) {
  struct Case {
    LikelihoodField field;
    WeightedCloud cloud;
    Pose2 prediction;
  };
  std::vector<Case> cases;
  for (uint32_t seed = 1; seed <= 2; ++seed) {
    cases.push_back({testing::RandomField(seed, 50.0 * seed, 12.0, kRes),
                     testing::RandomWeightedCloud(seed, 400, 8.0f),
                     {50.0 * seed + 0.33, -0.21, 0.1 * seed}});
  }
  const Scene scene = Scene::Street(5);
  cases.push_back(
      {MakeLikelihoodField(StreetMap(engine_, scene, 500)),
       engine_.WeightPoints(SimulateScan(scene, LidarModel{}, testing::StreetPose(2.0), 79),
                            testing::Vlp16Options()),
       {2.0 + 0.83, -1.5 - 0.47, 1.2 * M_PI / 180.0}});
  SearchParameters s = Window();
  s.linear_window_cells = 15;  // +-1.5 m: not a multiple of any block size
  MotionPrior prior;
  prior.sigma_xy = 0.5;
  prior.sigma_yaw = 0.02;
  for (size_t i = 0; i < cases.size(); ++i)
    for (const MotionPrior& p : {MotionPrior{}, prior})
      for (const auto& [depth, floor] :
           {std::pair{1, 0.5}, std::pair{3, 0.95}, std::pair{4, 0.5}}) {
        const Case& c = cases[i];
        SCOPED_TRACE("case " + std::to_string(i) + " depth " + std::to_string(depth) +
                     (std::isinf(p.sigma_xy) ? " no prior" : " prior"));
        const ScanMatchResult ex = engine_.ScoreCandidates(c.cloud, c.field, c.prediction, s, p);
        const LikelihoodPyramid pyr = MakeLikelihoodPyramid(c.field, depth);
        WindowSearchOptions o;
        o.batch = 5 + depth;
        o.second_floor = floor;
        const ScanMatchResult bb = engine_.SearchCandidates(c.cloud, pyr, c.prediction, s, p, o);
        ASSERT_FALSE(bb.budget_exceeded);
        EXPECT_EQ(bb.candidates, ex.candidates);
        EXPECT_EQ(bb.best_index, ex.best_index);
        EXPECT_EQ(bb.best_raw, ex.best_raw);
        EXPECT_EQ(bb.best_score, ex.best_score);
        EXPECT_EQ(bb.best_measurement, ex.best_measurement);
        if (ex.second_peak >= o.second_floor * ex.best_score) {
          EXPECT_EQ(bb.second_index, ex.second_index);
          EXPECT_EQ(bb.second_peak, ex.second_peak);
          EXPECT_EQ(bb.peak_ratio, ex.peak_ratio);
        } else {
          EXPECT_EQ(bb.second_index, -1);
          EXPECT_EQ(bb.peak_ratio, 0.0);
        }
        EXPECT_EQ(bb.best_pose.x, ex.best_pose.x);
        EXPECT_EQ(bb.best_pose.y, ex.best_pose.y);
        EXPECT_EQ(bb.best_pose.yaw, ex.best_pose.yaw);
        EXPECT_EQ(bb.refined_pose.x, ex.refined_pose.x);
        EXPECT_EQ(bb.refined_pose.y, ex.refined_pose.y);
        EXPECT_EQ(bb.refined_pose.yaw, ex.refined_pose.yaw);
        EXPECT_TRUE(bb.covariance == ex.covariance) << bb.covariance << "\n" << ex.covariance;
        EXPECT_EQ(bb.effective_points, ex.effective_points);
        if (i == 2) {
          EXPECT_LT(bb.nodes_scored, ex.candidates / (floor > 0.9 ? 4 : 1)) << "street";
        }
        if (i == 2 && std::isinf(p.sigma_xy)) {
          EXPECT_LE(std::fabs(bb.best_pose.x - 2.0), kRes + 1e-6) << "the true pose";
          EXPECT_LE(std::fabs(bb.best_pose.y + 1.5), kRes + 1e-6);
        }
        o.max_nodes = bb.nodes_scored / 4;
        const ScanMatchResult cut = engine_.SearchCandidates(c.cloud, pyr, c.prediction, s, p, o);
        EXPECT_TRUE(cut.budget_exceeded);
        EXPECT_EQ(cut.best_index, -1);
      }
  const Case& c = cases[2];
  SearchParameters coarse = s;
  coarse.linear_step_cells = 2;
  EXPECT_THROW(
      engine_.SearchCandidates(c.cloud, MakeLikelihoodPyramid(c.field, 2), c.prediction, coarse),
      Error);
  EXPECT_THROW(
      engine_.SearchCandidates(c.cloud, MakeLikelihoodPyramid(c.field, 0), c.prediction, s), Error);
  EXPECT_THROW(engine_.SearchCandidates(c.cloud, LikelihoodPyramid{}, c.prediction, s), Error);
  const LikelihoodPyramid pyr = MakeLikelihoodPyramid(c.field, 2);
  EXPECT_THROW(engine_.SearchCandidates(WeightedCloud{}, pyr, c.prediction, s), Error);
  WeightedCloud nan = c.cloud;
  nan.points[3].y = std::nanf("");
  EXPECT_THROW(engine_.SearchCandidates(nan, pyr, c.prediction, s), Error);
  EXPECT_THROW(engine_.SearchCandidates(c.cloud, pyr, {std::nan(""), 0.0, 0.0}, s), Error);
  MotionPrior bad;
  bad.sigma_yaw = std::nan("");
  EXPECT_THROW(engine_.SearchCandidates(c.cloud, pyr, c.prediction, s, bad), Error);
  WindowSearchOptions no_batch;
  no_batch.batch = 0;
  EXPECT_THROW(engine_.SearchCandidates(c.cloud, pyr, c.prediction, s, {}, no_batch), Error);
}

TEST_P(ScoreCandidates, RefusesBadInput) {
  Grid grid(GridGeometry::Centered(0.0, 0.0, 5.0, kRes));
  grid.value()[grid.CellIndex(1.0, 0.0)] = 200;
  const LikelihoodField field = MakeLikelihoodField(grid);
  WeightedCloud cloud;
  cloud.points = {{1.0f, 0.0f, 0.0f, 1.0f}};
  EXPECT_NO_THROW(engine_.ScoreCandidates(cloud, field, {}, Window()));
  EXPECT_THROW(engine_.ScoreCandidates(WeightedCloud{}, field, {}, Window()), Error);
  WeightedCloud zero;
  zero.points = {{1.0f, 0.0f, 0.0f, 0.0f}};
  EXPECT_THROW(engine_.ScoreCandidates(zero, field, {}, Window()), Error);
  WeightedCloud nan = cloud;
  nan.points[0].x = std::nanf("");
  EXPECT_THROW(engine_.ScoreCandidates(nan, field, {}, Window()), Error);
  SearchParameters s = Window();
  s.linear_step_cells = 0;
  EXPECT_THROW(engine_.ScoreCandidates(cloud, field, {}, s), Error);
  s = Window();
  s.angular_step_rad = 0.0;
  EXPECT_THROW(engine_.ScoreCandidates(cloud, field, {}, s), Error);
  EXPECT_THROW(engine_.ScoreCandidates(cloud, field, {std::nan(""), 0.0, 0.0}, Window()), Error);
  EXPECT_THROW(engine_.ScoreCandidates(cloud, field, {0.0, 0.0, std::nan("")}, Window()), Error);
  MotionPrior p;
  p.sigma_xy = std::nan("");
  EXPECT_THROW(engine_.ScoreCandidates(cloud, field, {}, Window(), p), Error);
  EXPECT_THROW(engine_.ScoreCandidates(cloud, LikelihoodField{}, {}, Window()), Error);
}

// The scoring's point merge (the ml tracker's and the pose initialization's inputs): per cell the
// weighted centroid and the summed weight, sorted by cell, as a tree map of the cells computes
// them; the scan's order does not matter; points out of range or without weight are dropped and
// non-finite ones refused.
TEST(MergePoints, WeightedCentroidsPerCellSortedByCell) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> coord(-30.0f, 30.0f), weight(0.0f, 2.0f);
  WeightedCloud cloud;
  for (int i = 0; i < 20000; ++i)
    cloud.points.push_back({coord(rng), coord(rng), coord(rng), i % 7 == 0 ? 0.0f : weight(rng)});
  const double cell = 0.4, range = 25.0;
  std::map<std::pair<int64_t, int64_t>, std::array<double, 3>> expected;
  for (const WeightedPoint& p : cloud.points) {
    if (!(p.w > 0.0f) ||
        static_cast<double>(p.x) * p.x + static_cast<double>(p.y) * p.y > range * range)
      continue;
    auto& c = expected[{static_cast<int64_t>(std::floor(p.x / cell)),
                        static_cast<int64_t>(std::floor(p.y / cell))}];
    c[0] += static_cast<double>(p.w) * p.x;
    c[1] += static_cast<double>(p.w) * p.y;
    c[2] += p.w;
  }
  const WeightedCloud merged = internal::MergePoints(cloud, cell, range, "test");
  ASSERT_EQ(merged.points.size(), expected.size());
  ASSERT_GT(expected.size(), 5000u);  // cells with several points and cells with one
  size_t i = 0;
  for (const auto& [key, c] : expected) {
    const WeightedPoint& q = merged.points[i++];
    EXPECT_EQ(q.x, static_cast<float>(c[0] / c[2]));
    EXPECT_EQ(q.y, static_cast<float>(c[1] / c[2]));
    EXPECT_EQ(q.z, 0.0f);
    EXPECT_EQ(q.w, static_cast<float>(c[2]));
  }
  // Reversed, the cells are the same (their sums in another order: equal to rounding).
  WeightedCloud reversed = cloud;
  std::reverse(reversed.points.begin(), reversed.points.end());
  const WeightedCloud again = internal::MergePoints(reversed, cell, range, "test");
  ASSERT_EQ(again.points.size(), merged.points.size());
  for (size_t k = 0; k < again.points.size(); ++k) {
    EXPECT_NEAR(again.points[k].x, merged.points[k].x, 1e-5);
    EXPECT_NEAR(again.points[k].w, merged.points[k].w, 1e-3);
  }
  // cell_m 0 keeps every point in range, in the scan's order.
  const WeightedCloud kept = internal::MergePoints(cloud, 0.0, range, "test");
  size_t in_range = 0;
  for (const WeightedPoint& p : cloud.points)
    if (p.w > 0.0f &&
        static_cast<double>(p.x) * p.x + static_cast<double>(p.y) * p.y <= range * range) {
      ASSERT_LT(in_range, kept.points.size());
      EXPECT_EQ(kept.points[in_range].x, p.x);
      EXPECT_EQ(kept.points[in_range].w, p.w);
      ++in_range;
    }
  EXPECT_EQ(kept.points.size(), in_range);
  EXPECT_TRUE(internal::MergePoints(WeightedCloud{}, cell, range, "test").points.empty());
  cloud.points[123].y = std::nanf("");
  EXPECT_THROW(internal::MergePoints(cloud, cell, range, "test"), Error);
}

INSTANTIATE_TEST_SUITE_P(Backends, ScoreCandidates, ::testing::ValuesIn(testing::BackendKinds()),
                         [](const auto& info) { return info.param; });

}  // namespace
}  // namespace gridloc
