// Trajectory evaluation: synthetic errors recovered exactly (lateral offset on a curve, yaw error,
// time shift), counts, unmatched frames, the JSON report and its contract keys, bad inputs, plot.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <string>

#include "gridloc/error.hpp"
#include "gridloc/evaluation.hpp"

namespace gridloc {
namespace {

constexpr double kPi = 3.14159265358979323846;

StampedPose Pose(double t, double x, double y, double yaw) {
  StampedPose p;
  p.stamp = t;
  p.T = Eigen::Isometry3d::Identity();
  p.T.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  p.T.translation() = Eigen::Vector3d(x, y, 1.8);
  return p;
}

// A circle of radius 50 m driven counter-clockwise at 10 m/s, 10 Hz, `n` poses.
Trajectory Circle(int n, double t0 = 0.0) {
  Trajectory t;
  for (int k = 0; k < n; ++k) {
    const double a = 0.02 * k;  // 10 m/s * 0.1 s / 50 m
    t.push_back(Pose(t0 + 0.1 * k, 50.0 * std::sin(a), 50.0 - 50.0 * std::cos(a), a));
  }
  return t;
}

// Moves every pose by (lon, lat) in its own heading frame and turns it by dyaw.
Trajectory Offset(const Trajectory& in, double lon, double lat, double dyaw) {
  Trajectory out;
  for (const auto& p : in) {
    const double yaw = std::atan2(p.T.linear()(1, 0), p.T.linear()(0, 0));
    const double x = p.T.translation().x() + std::cos(yaw) * lon - std::sin(yaw) * lat;
    const double y = p.T.translation().y() + std::sin(yaw) * lon + std::cos(yaw) * lat;
    out.push_back(Pose(p.stamp, x, y, yaw + dyaw));
  }
  return out;
}

TEST(Evaluation, ConstantLateralOffsetOnCurve) {
  const Trajectory truth = Circle(200);
  const EvaluationResult r = Evaluate(Offset(truth, 0.0, 0.2, 0.0), truth);
  EXPECT_EQ(r.frames.size(), 200u);
  EXPECT_TRUE(r.unmatched.empty());
  EXPECT_NEAR(r.lateral_mean_m, 0.2, 1e-9);
  EXPECT_NEAR(r.lateral_signed_mean_m, 0.2, 1e-9);
  EXPECT_NEAR(r.lateral_std_m, 0.0, 1e-9);
  EXPECT_NEAR(r.longitudinal_mean_m, 0.0, 1e-9);
  EXPECT_NEAR(r.translation_mean_m, 0.2, 1e-9);
  EXPECT_NEAR(r.translation_median_m, 0.2, 1e-9);
  EXPECT_NEAR(r.translation_rmse_m, 0.2, 1e-9);
  EXPECT_NEAR(r.rotation_mean_deg, 0.0, 1e-9);
  EXPECT_EQ(r.frames_over_0_5m, 0);
  EXPECT_NEAR(r.path_length_m, 199.0 * 2 * 50.0 * std::sin(0.01), 1e-6);

  const EvaluationResult right = Evaluate(Offset(truth, 0.0, -0.2, 0.0), truth);
  EXPECT_NEAR(right.lateral_mean_m, 0.2, 1e-9);  // absolute
  EXPECT_NEAR(right.lateral_signed_mean_m, -0.2, 1e-9);
}

TEST(Evaluation, LongitudinalAndYawErrors) {
  const Trajectory truth = Circle(100);
  const double dyaw = 1.5 * kPi / 180.0;
  const EvaluationResult r = Evaluate(Offset(truth, -0.3, 0.0, dyaw), truth);
  EXPECT_NEAR(r.longitudinal_mean_m, 0.3, 1e-9);
  EXPECT_NEAR(r.longitudinal_signed_mean_m, -0.3, 1e-9);
  EXPECT_NEAR(r.lateral_mean_m, 0.0, 1e-9);
  EXPECT_NEAR(r.rotation_mean_deg, 1.5, 1e-9);
  EXPECT_NEAR(r.rotation_signed_mean_deg, 1.5, 1e-9);
  EXPECT_NEAR(r.rotation_std_deg, 0.0, 1e-9);

  // Yaw errors across the +-180 deg seam wrap to the short way round.
  Trajectory t2, e2;
  for (int k = 0; k < 10; ++k) {
    t2.push_back(Pose(k, k, 0, kPi - 0.01));
    e2.push_back(Pose(k, k, 0, -kPi + 0.01));
  }
  EXPECT_NEAR(Evaluate(e2, t2).rotation_signed_mean_deg, 0.02 * 180.0 / kPi, 1e-9);
}

TEST(Evaluation, TimeShiftHandledByAssociation) {
  // Straight line at 10 m/s: interpolating the truth at shifted stamps is exact.
  Trajectory truth, est;
  for (int k = 0; k < 50; ++k) {
    truth.push_back(Pose(0.1 * k, 1.0 * k, 2.0, 0.3));
    const double t = 0.1 * k + 0.05;
    est.push_back(Pose(t, 10.0 * t, 2.0, 0.3));
  }
  const EvaluationResult r = Evaluate(est, truth);
  EXPECT_EQ(r.frames.size(), 49u);  // the last one lies beyond the truth by 0.05 s
  ASSERT_EQ(r.unmatched.size(), 1u);
  EXPECT_EQ(r.unmatched[0], 49);
  EXPECT_NEAR(r.translation_max_m, 0.0, 1e-9);

  // Nearest association within 0.02 s finds nothing 0.05 s away: no overlap.
  EvaluationOptions nearest;
  nearest.association = EvaluationOptions::Association::kNearest;
  EXPECT_THROW(Evaluate(est, truth, nearest), Error);
  // With a larger tolerance the nearest stamp is used and its offset reported.
  nearest.tolerance_s = 0.06;
  const EvaluationResult n = Evaluate(est, truth, nearest);
  EXPECT_EQ(n.frames.size(), 50u);
  EXPECT_NEAR(n.frames[0].time_offset_s, -0.05, 1e-9);
  EXPECT_NEAR(n.translation_mean_m, 0.5, 1e-9);
}

TEST(Evaluation, CountsAndUnmatchedFrames) {
  const Trajectory truth = Circle(20);
  Trajectory est = Offset(truth, 0.0, 0.0, 0.0);
  for (int k = 0; k < 5; ++k) est[k] = Offset({truth[k]}, 0.6, 0.0, 0.0)[0];
  est.push_back(Pose(100.0, 0, 0, 0));  // far beyond the truth
  const EvaluationResult r = Evaluate(est, truth);
  EXPECT_EQ(r.frames_over_0_5m, 5);
  EXPECT_EQ(r.estimate_poses, 21);
  ASSERT_EQ(r.unmatched.size(), 1u);
  EXPECT_DOUBLE_EQ(r.unmatched_stamps[0], 100.0);
  EXPECT_NEAR(r.translation_mean_m, 0.6 * 5 / 20, 1e-9);
  EXPECT_NEAR(r.translation_median_m, 0.0, 1e-9);

  // A truth gap longer than max_gap_s is not interpolated over.
  Trajectory gappy = truth;
  gappy.erase(gappy.begin() + 5, gappy.begin() + 15);  // 0.4 .. 1.5 s: 1.1 s gap
  const EvaluationResult g = Evaluate(truth, gappy);
  EXPECT_EQ(g.unmatched.size(), 10u);
}

TEST(Evaluation, BadInputsRefused) {
  const Trajectory truth = Circle(10);
  EXPECT_THROW(Evaluate({}, truth), Error);
  EXPECT_THROW(Evaluate(truth, {}), Error);
  try {
    Evaluate(Circle(10, 1000.0), truth);
    FAIL() << "no overlap accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidInput);
  }
  Trajectory backwards = truth;
  std::swap(backwards[2], backwards[3]);
  EXPECT_THROW(Evaluate(truth, backwards), Error);
  Trajectory nan = truth;
  nan[1].T.translation().x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(Evaluate(nan, truth), Error);
  EvaluationOptions o;
  o.tolerance_s = -1.0;
  EXPECT_THROW(Evaluate(truth, truth, o), Error);
}

std::string TempPath(const std::string& name) {
  return (std::filesystem::path(::testing::TempDir()) / ("gridloc_eval_" + name)).string();
}

std::string Slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

TEST(Evaluation, ReportHasContractKeysAndParsesBack) {
  const Trajectory truth = Circle(50);
  const EvaluationResult r = Evaluate(Offset(truth, 0.0, 0.2, 0.0), truth);
  JsonReport j;
  AddEvaluationKeys(r, &j);
  j.Set("note", "a \"quoted\"\nline");
  j.Set("nan", std::numeric_limits<double>::quiet_NaN());
  const std::string path = TempPath("report.json");
  j.Write(path);
  const std::string s = Slurp(path);
  ASSERT_EQ(s, j.ToString());
  for (const char* key :
       {"frames", "translation_mean_m", "translation_std_m", "translation_median_m",
        "translation_rmse_m", "rotation_mean_deg", "lateral_mean_m", "lateral_std_m",
        "longitudinal_mean_m", "longitudinal_std_m", "frames_over_0_5m", "unmatched_frames",
        "lateral_signed_mean_m"})
    EXPECT_NE(s.find("\"" + std::string(key) + "\": "), std::string::npos) << key;
  EXPECT_NE(s.find("\"frames\": 50,"), std::string::npos);
  EXPECT_NE(s.find("\"frames_over_0_5m\": 0,"), std::string::npos);
  EXPECT_NE(s.find("\"nan\": null"), std::string::npos);
  EXPECT_NE(s.find("\"note\": \"a \\\"quoted\\\"\\nline\""), std::string::npos);
  EXPECT_EQ(s.find("nan,"), std::string::npos);
  // The lateral mean reads back to the same double.
  const auto at = s.find("\"lateral_mean_m\": ") + 18;
  EXPECT_EQ(std::stod(s.substr(at, s.find(',', at) - at)), r.lateral_mean_m);
  // Structure: one object, balanced, every entry separated.
  EXPECT_EQ(s.front(), '{');
  EXPECT_EQ(s.substr(s.size() - 2), "}\n");
  EXPECT_EQ(JsonNumber(0.1), "0.1");
  EXPECT_EQ(JsonNumber(-std::numeric_limits<double>::infinity()), "null");
  EXPECT_EQ(JsonNumber(1e300), "1e+300");
  EXPECT_THROW(j.Write("/nonexistent-dir/x.json"), Error);
}

// Width and height from a PNG's IHDR chunk.
bool PngSize(const std::string& bytes, uint32_t* w, uint32_t* h) {
  if (bytes.size() < 24 || bytes.compare(1, 3, "PNG") != 0 || bytes.compare(12, 4, "IHDR") != 0)
    return false;
  const auto be = [&](size_t o) {
    uint32_t v = 0;
    for (size_t i = 0; i < 4; ++i) v = (v << 8) | static_cast<uint8_t>(bytes[o + i]);
    return v;
  };
  *w = be(16);
  *h = be(20);
  return true;
}

TEST(Evaluation, ErrorPlotWritten) {
  const Trajectory truth = Circle(120);
  const EvaluationResult r = Evaluate(Offset(truth, 0.1, -0.25, 0.01), truth);
  const std::string path = TempPath("plot.png");
  std::filesystem::remove(path);
  ErrorPlotOptions o;
  o.width = 900;
  o.panel_height = 200;
  WriteErrorPlot(r, path, o);
  uint32_t w = 0, h = 0;
  ASSERT_TRUE(PngSize(Slurp(path), &w, &h));
  EXPECT_EQ(w, 900u);
  EXPECT_EQ(h, 800u);
  o.x_is_distance = false;
  WriteErrorPlot(r, path, o);
  EXPECT_THROW(WriteErrorPlot(EvaluationResult{}, path, o), Error);
  o.width = 10;
  EXPECT_THROW(WriteErrorPlot(r, path, o), Error);
  EXPECT_THROW(WriteErrorPlot(r, "/nonexistent-dir/p.png", {}), Error);
}

}  // namespace
}  // namespace gridloc
