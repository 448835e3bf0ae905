// Branch-and-bound initialization (Guo §IV-A) on every backend: the pyramid levels are exact
// block maxima, the search returns the exhaustive argmax, a street is found from a GPS fix metres
// off with an unknown heading, an ambiguous corridor and a half-turn-symmetric scene are refused,
// and bad input is an error.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

constexpr double kRes = 0.1;

using testing::StreetMap;

class PoseInit : public ::testing::TestWithParam<std::string> {
 protected:
  Engine engine_ = testing::MakeEngine(GetParam());
};

TEST(LikelihoodPyramid, LevelsAreExactBlockMaxima) {
  std::mt19937 rng(3);
  Grid grid(GridGeometry{0.0, 0.0, kRes, 37, 23});
  std::uniform_int_distribution<int> m(0, 255);
  for (auto& v : grid.value()) v = static_cast<uint8_t>(m(rng) > 200 ? m(rng) : 0);
  const LikelihoodField f = MakeLikelihoodField(grid);
  const LikelihoodPyramid pyr = MakeLikelihoodPyramid(f, 4);
  ASSERT_EQ(pyr.depth(), 4);
  EXPECT_EQ(pyr.levels[0].value, f.value);
  for (int h = 1; h <= 4; ++h) {
    const LikelihoodLevel& lv = pyr.levels[h];
    ASSERT_EQ(lv.pad, (1 << h) - 1);
    ASSERT_EQ(lv.width, 37 + lv.pad);
    ASSERT_EQ(lv.height, 23 + lv.pad);
    int64_t wrong = 0;
    for (int Y = 0; Y < lv.height; ++Y)
      for (int X = 0; X < lv.width; ++X) {
        uint16_t want = 0;
        for (int y = Y - lv.pad; y <= Y; ++y)
          for (int x = X - lv.pad; x <= X; ++x)
            if (x >= 0 && y >= 0 && x < 37 && y < 23) want = std::max(want, f.value[y * 37 + x]);
        wrong += lv.value[static_cast<int64_t>(Y) * lv.width + X] != want;
      }
    EXPECT_EQ(wrong, 0) << "level " << h;
  }
  EXPECT_THROW(MakeLikelihoodPyramid(f, 13), Error);
  // Coarsening keeps the max of each block (the last, partial blocks included).
  const LikelihoodField c = CoarsenField(f, 4);
  ASSERT_EQ(c.geometry.width, 10);
  ASSERT_EQ(c.geometry.height, 6);
  EXPECT_DOUBLE_EQ(c.geometry.resolution, 4 * kRes);
  int64_t wrong = 0;
  for (int y = 0; y < 6; ++y)
    for (int x = 0; x < 10; ++x) {
      uint16_t want = 0;
      for (int fy = 4 * y; fy < std::min(23, 4 * y + 4); ++fy)
        for (int fx = 4 * x; fx < std::min(37, 4 * x + 4); ++fx)
          want = std::max(want, f.value[fy * 37 + fx]);
      wrong += c.value[y * 10 + x] != want;
    }
  EXPECT_EQ(wrong, 0);
  EXPECT_THROW(CoarsenField(f, 0), Error);
  EXPECT_THROW(MakeLikelihoodPyramid(LikelihoodField{}, 2), Error);
}

// The search is exact: on random fields and clouds it returns the argmax of the exhaustive
// window search over the same headings and offsets (ties to the lowest index), at any depth.
TEST_P(PoseInit, EqualsTheExhaustiveArgmaxOnRandomScenes) {
  for (uint32_t seed = 1; seed <= 3; ++seed) {
    const LikelihoodField field = testing::RandomField(seed, 100.0 * seed, 12.0, kRes);
    const WeightedCloud cloud = testing::RandomWeightedCloud(seed, 400, 8.0f);
    const Pose2 center{100.0 * seed + 0.3, -0.2, 0.1 * seed};
    SearchParameters s;
    s.linear_window_cells = 13 + 4 * seed;  // not a multiple of any block size
    s.angular_step_rad = 0.02;
    s.angular_window_rad = 0.1;
    const ScanMatchResult ex = engine_.ScoreCandidates(cloud, field, center, s);
    PoseInitOptions o;
    o.linear_window_m = s.linear_window_cells * kRes;
    o.angular_window_rad = s.angular_window_rad;
    o.angular_step_rad = s.angular_step_rad;
    o.point_cell_m = 0.0;  // no merging: the same points as the exhaustive search
    o.coarsen = 1;         // and the same field
    o.max_range_m = 100.0;
    o.min_score = 0.01;
    o.depth = static_cast<int>(seed) + 1;
    o.batch = 7;
    const PoseInitResult r = InitializePose(engine_, cloud, field, center, o);
    SCOPED_TRACE("seed " + std::to_string(seed));
    ASSERT_TRUE(r.found);
    EXPECT_NEAR(r.pose.x, ex.best_pose.x, 1e-9);
    EXPECT_NEAR(r.pose.y, ex.best_pose.y, 1e-9);
    EXPECT_NEAR(r.pose.yaw, WrapAngle(ex.best_pose.yaw), 1e-9);
    EXPECT_DOUBLE_EQ(r.score, ex.best_measurement);
    EXPECT_EQ(r.exhaustive, ex.candidates);
  }
}

TEST_P(PoseInit, FindsTheStreetPoseFromAFixMetresOffWithAnyHeading) {
  const Scene scene = Scene::Street(5);
  const LikelihoodField field = MakeLikelihoodField(StreetMap(engine_, scene, 500));
  for (const auto& [x, yaw, fx, fy] :
       {std::array<double, 4>{3.0, 0.0, 6.0, -4.0}, std::array<double, 4>{-5.0, M_PI, -7.5, 2.5}}) {
    // yaw = pi: driving the other way along the street.
    const Eigen::Isometry3d T = testing::PlanarPose(x, -1.5, yaw, 1.8);
    const WeightedCloud cloud =
        engine_.WeightPoints(SimulateScan(scene, LidarModel{}, T, 91), testing::Vlp16Options());
    PoseInitOptions o;
    o.linear_window_m = 10.0;
    const PoseInitResult r =
        InitializePose(engine_, cloud, field, {x + fx, -1.5 + fy, 2.0 /* wrong */}, o);
    SCOPED_TRACE("x " + std::to_string(x) + " yaw " + std::to_string(yaw));
    ASSERT_TRUE(r.accepted) << r.reason;
    // Good to a coarse cell (0.2 m) and heading step (0.38 deg).
    EXPECT_LT(std::hypot(r.pose.x - x, r.pose.y + 1.5), 0.25);
    EXPECT_LT(std::fabs(WrapAngle(r.pose.yaw - yaw)), 0.75 * M_PI / 180.0);
    EXPECT_LT(r.peak_ratio, o.max_peak_ratio);
    EXPECT_LT(r.leaves_scored, r.exhaustive / 100) << "bounds prune most of the window";
    RecordProperty("nodes_scored", std::to_string(r.nodes_scored));
    // The same search on a budget it cannot finish in refuses instead of answering.
    PoseInitOptions tight = o;
    tight.max_nodes = r.nodes_scored / 4;
    const PoseInitResult cut =
        InitializePose(engine_, cloud, field, {x + fx, -1.5 + fy, 2.0}, tight);
    EXPECT_TRUE(cut.budget_exceeded);
    EXPECT_FALSE(cut.accepted);
    EXPECT_NE(cut.reason.find("budget"), std::string::npos) << cut.reason;
  }
}

// A straight corridor of identical facades at a fixed period: every period along it, and the
// half turn, is an equally good mode. Initialization must say so instead of picking one.
TEST_P(PoseInit, RefusesAnAmbiguousCorridorOfIdenticalFacades) {
  Scene corridor;
  for (int k = -20; k <= 20; ++k) {
    const double x = 12.0 * k;
    corridor.boxes.push_back({{x - 5.0, 5.0, 0.0}, {x + 5.0, 12.0, 9.0}});
    corridor.boxes.push_back({{x - 5.0, -12.0, 0.0}, {x + 5.0, -5.0, 9.0}});
  }
  const LikelihoodField field = MakeLikelihoodField(StreetMap(engine_, corridor, 800, -36, 36));
  const Eigen::Isometry3d T = testing::PlanarPose(1.0, 0.0, 0.0, 1.8);
  const WeightedCloud cloud =
      engine_.WeightPoints(SimulateScan(corridor, LidarModel{}, T, 3), testing::Vlp16Options());
  PoseInitOptions o;
  o.linear_window_m = 15.0;
  const PoseInitResult r = InitializePose(engine_, cloud, field, {4.0, 2.0, 0.0}, o);
  EXPECT_TRUE(r.found) << "the best is a good match, just not a unique one";
  EXPECT_FALSE(r.accepted);
  EXPECT_GT(r.peak_ratio, o.max_peak_ratio);
  EXPECT_NE(r.reason.find("ambiguous"), std::string::npos) << r.reason;
}

TEST_P(PoseInit, ReportsNoMatchAwayFromTheMappedStreet) {
  const Scene scene = Scene::Street(5);
  const LikelihoodField field = MakeLikelihoodField(StreetMap(engine_, scene, 500));
  Scene other = Scene::Street(77);  // another street, not in the map
  const WeightedCloud cloud = engine_.WeightPoints(
      SimulateScan(other, LidarModel{}, testing::StreetPose(0.0), 5), testing::Vlp16Options());
  PoseInitOptions o;
  o.linear_window_m = 8.0;
  const PoseInitResult r = InitializePose(engine_, cloud, field, {0.0, -1.5, 0.0}, o);
  EXPECT_FALSE(r.accepted) << "score " << r.score << " ratio " << r.peak_ratio;
}

TEST_P(PoseInit, RefusesBadInput) {
  Grid grid(GridGeometry::Centered(0.0, 0.0, 5.0, kRes));
  grid.value()[grid.CellIndex(1.0, 0.0)] = 200;
  const LikelihoodField field = MakeLikelihoodField(grid);
  WeightedCloud cloud;
  cloud.points = {{1.0f, 0.0f, 0.0f, 1.0f}};
  PoseInitOptions o;
  o.linear_window_m = 1.0;
  EXPECT_NO_THROW(InitializePose(engine_, cloud, field, {}, o));
  EXPECT_EQ(testing::ErrorCodeOf([&] { InitializePose(engine_, WeightedCloud{}, field, {}, o); }),
            ErrorCode::kInvalidInput);
  WeightedCloud far;
  far.points = {{100.0f, 0.0f, 0.0f, 1.0f}};
  EXPECT_EQ(testing::ErrorCodeOf([&] { InitializePose(engine_, far, field, {}, o); }),
            ErrorCode::kInvalidInput)
      << "nothing within max_range_m";
  WeightedCloud nan = cloud;
  nan.points[0].y = std::nanf("");
  EXPECT_EQ(testing::ErrorCodeOf([&] { InitializePose(engine_, nan, field, {}, o); }),
            ErrorCode::kInvalidInput);
  EXPECT_EQ(testing::ErrorCodeOf([&] {
              InitializePose(engine_, cloud, field, {std::nan(""), 0.0, 0.0}, o);
            }),
            ErrorCode::kInvalidArgument);
  for (auto bad :
       {+[](PoseInitOptions* p) { p->depth = -1; }, +[](PoseInitOptions* p) { p->min_score = 0.0; },
        +[](PoseInitOptions* p) { p->max_peak_ratio = 1.5; },
        +[](PoseInitOptions* p) { p->linear_window_m = -1.0; },
        +[](PoseInitOptions* p) { p->batch = 0; }, +[](PoseInitOptions* p) { p->coarsen = 0; },
        +[](PoseInitOptions* p) { p->max_nodes = 0; },
        +[](PoseInitOptions* p) { p->min_points = 0; },
        +[](PoseInitOptions* p) { p->max_range_m = 0.0; }}) {
    PoseInitOptions b = o;
    bad(&b);
    EXPECT_EQ(testing::ErrorCodeOf([&] { InitializePose(engine_, cloud, field, {}, b); }),
              ErrorCode::kInvalidArgument);
  }
  EXPECT_EQ(testing::ErrorCodeOf([&] { InitializePose(engine_, cloud, LikelihoodField{}, {}, o); }),
            ErrorCode::kInvalidArgument);
}

INSTANTIATE_TEST_SUITE_P(Backends, PoseInit, ::testing::ValuesIn(testing::BackendKinds()),
                         [](const auto& info) { return info.param; });

}  // namespace
}  // namespace gridloc
