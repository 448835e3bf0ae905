// Datasets (KITTI layout with the extras of simulated runs), TUM trajectories and map rendering.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

void Write(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

// A KITTI-layout folder with identity calibration, 3 scans of 4 points and the sim extras.
std::string MakeSimFolder(const std::string& name) {
  const std::string d = ::testing::TempDir() + "gridloc_ds_" + name;
  std::system(("rm -rf '" + d + "' && mkdir -p '" + d + "/velodyne' '" + d + "/rings'").c_str());
  Write(d + "/calib.txt", "Tr: 1 0 0 0 0 1 0 0 0 0 1 0\n");
  Write(d + "/times.txt", "0.0\n0.1\n0.2\n");
  Write(d + "/poses.txt",
        "1 0 0 10 0 1 0 20 0 0 1 1.8\n1 0 0 11 0 1 0 20 0 0 1 1.8\n1 0 0 12 0 1 0 20 0 0 1 1.8\n");
  Write(d + "/sensor.txt", "lidar vlp16\nmount_height 1.9\nscenario tiny\n");
  Write(d + "/odometry.csv", "stamp,distance_m,speed_mps\n0.0,0.0,7.5\n0.01,0.075,7.5\n");
  Write(d + "/imu.csv", "stamp,yaw_rate\n0.0,0.01\n0.01,0.02\n");
  Write(d + "/gps.csv", "stamp,x,y,sigma_m\n0.0,13.0,15.0,10.0\n");
  for (int k = 0; k < 3; ++k) {
    const float pts[16] = {5, 0, -1.8f, 0, 0, 5, -1.8f, 0, -5, 0, 0, 0, 0, -5, 1, 0};
    const uint8_t rings[4] = {0, 1, 7, 15};
    char f[64];
    std::snprintf(f, sizeof(f), "/velodyne/%06d.bin", k);
    std::ofstream(d + f, std::ios::binary).write(reinterpret_cast<const char*>(pts), sizeof(pts));
    std::snprintf(f, sizeof(f), "/rings/%06d.bin", k);
    std::ofstream(d + f, std::ios::binary)
        .write(reinterpret_cast<const char*>(rings), sizeof(rings));
  }
  return d;
}

TEST(Dataset, OpensSimulatedRunsWithRingsAndSensors) {
  const auto ds = OpenDataset(MakeSimFolder("ok"));
  EXPECT_EQ(ds->kind(), "sim");
  ASSERT_EQ(ds->size(), 3);
  EXPECT_TRUE(ds->has_poses());
  EXPECT_NEAR(ds->T_map_sensor(2).translation().x(), 12.0, 1e-12);
  const Scan s = ds->ReadScan(1);
  ASSERT_EQ(s.ring.size(), 4u);
  EXPECT_EQ(s.ring[3], 15);
  const WeightingOptions w = ds->DefaultWeighting();
  EXPECT_EQ(w.beams.size(), 16);
  EXPECT_FLOAT_EQ(w.mount_height, 1.9f);
  ASSERT_EQ(ds->odometry().size(), 2u);
  EXPECT_DOUBLE_EQ(ds->odometry()[1].distance_m, 0.075);
  ASSERT_EQ(ds->imu().size(), 2u);
  EXPECT_EQ(ds->imu_rates(), YawRateSamples::kIntervalMeans);  // imu.csv's convention
  ASSERT_EQ(ds->gps().size(), 1u);
  EXPECT_DOUBLE_EQ(ds->gps()[0].sigma_m, 10.0);
}

// sensor.txt's noise keys become the dataset's SensorNoise, each key on its own (after a key of
// many values: elevation_deg had shifted every later key into a value), and UseStatedNoise puts
// each one stated in place of the motion model's and the localizer's defaults, with the IMU
// rates as the dataset says they are.
TEST(Dataset, TakesTheNoiseItsSensorFileStates) {
  const std::string d = MakeSimFolder("noise");
  Write(d + "/sensor.txt",
        "lidar vlp16\nelevation_deg -15 -13 -11\ngyro_noise_density 0.0005\n"
        "gyro_bias_walk 3e-05\nodometry_scale_sigma 0.004\nlateral_sigma_per_m 0\nframe map\n");
  const auto ds = OpenDataset(d);
  const SensorNoise& n = ds->sensor_noise();
  EXPECT_EQ(n.gyro_noise_density, 0.0005);
  EXPECT_EQ(n.gyro_bias_walk, 3e-05);
  EXPECT_EQ(n.odometry_scale_sigma, 0.004);
  EXPECT_EQ(n.lateral_sigma_per_m, 0.0);
  EXPECT_FALSE(n.gyro_bias_sigma.has_value());
  EXPECT_TRUE(StatesAny(n));
  const MotionNoise defaults;
  MotionModelOptions motion;
  LocalizerOptions localizer;
  UseStatedNoise(*ds, &motion, &localizer);
  EXPECT_DOUBLE_EQ(motion.noise.yaw_noise_var_per_s, 0.0005 * 0.0005);
  EXPECT_EQ(motion.noise.distance_scale_sigma, 0.004);
  EXPECT_EQ(motion.noise.lateral_sigma_per_m, 0.0);
  EXPECT_EQ(motion.noise.yaw_rate_bias_sigma, defaults.yaw_rate_bias_sigma);  // not stated
  EXPECT_EQ(motion.noise.distance_noise_var_per_m, defaults.distance_noise_var_per_m);
  EXPECT_EQ(localizer.gyro_bias_walk, 3e-05);
  EXPECT_EQ(localizer.odometry_scale_walk, LocalizerOptions().odometry_scale_walk);
  EXPECT_EQ(motion.yaw_rate_samples, YawRateSamples::kIntervalMeans);  // the layout's imu.csv
  // A log that states nothing: none.
  const SensorNoise none = OpenDataset(MakeSimFolder("no_noise"))->sensor_noise();
  for (const SensorNoiseKey& k : kSensorNoiseKeys)
    EXPECT_FALSE((none.*k.field).has_value()) << k.key;
  EXPECT_FALSE(StatesAny(none));  // (`localize --stated-noise auto` keeps the defaults)
}

TEST(Dataset, RealKittiIsAKittiDataset) {
  if (testing::KittiSequences().empty()) GTEST_SKIP() << "no KITTI data";
  const auto ds = OpenDataset(testing::KittiDir("00"));
  EXPECT_EQ(ds->kind(), "kitti");
  EXPECT_EQ(ds->DefaultWeighting().beams.size(), 64);
  EXPECT_TRUE(ds->ReadScan(0).ring.empty());
  EXPECT_TRUE(ds->odometry().empty());
}

TEST(Dataset, RefusesBrokenExtras) {
  auto code = [](const std::string& dir) {
    try {
      OpenDataset(dir)->ReadScan(0);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  {
    const std::string d = MakeSimFolder("rings");
    std::ofstream(d + "/rings/000000.bin", std::ios::binary | std::ios::app).write("x", 1);
    EXPECT_NE(code(d).find("rings for 4 points"), std::string::npos) << code(d);
  }
  {
    const std::string d = MakeSimFolder("csv");
    Write(d + "/imu.csv", "stamp,yaw_rate\n0.0,0.01\n0.01,abc\n");
    EXPECT_NE(code(d).find("line 3"), std::string::npos) << code(d);
  }
  {
    const std::string d = MakeSimFolder("header");
    Write(d + "/gps.csv", "t,x,y\n0,1,2\n");
    EXPECT_NE(code(d).find("header"), std::string::npos) << code(d);
  }
  {
    const std::string d = MakeSimFolder("backwards");
    Write(d + "/odometry.csv", "stamp,distance_m,speed_mps\n1.0,0,0\n0.5,1,1\n");
    EXPECT_NE(code(d).find("backwards"), std::string::npos) << code(d);
  }
  {
    const std::string d = MakeSimFolder("lidar");
    Write(d + "/sensor.txt", "lidar hdl32\n");
    EXPECT_NE(code(d).find("hdl32"), std::string::npos) << code(d);
  }
  for (const char* bad : {"gyro_noise_density -1e-4", "gyro_bias_sigma nan",
                          "odometry_noise_var_per_m 1e-5x", "yaw_sigma_per_m inf"}) {
    const std::string d = MakeSimFolder("noise_bad");
    Write(d + "/sensor.txt", std::string("lidar vlp16\n") + bad + "\n");
    EXPECT_NE(code(d).find("a finite number >= 0"), std::string::npos) << bad << ": " << code(d);
  }
  EXPECT_NE(code("/nonexistent/dataset").find("no such"), std::string::npos);
}

TEST(Trajectory, TumRoundTripAndErrors) {
  Trajectory t;
  for (int k = 0; k < 5; ++k) {
    StampedPose p;
    p.stamp = 0.1 * k;
    p.T.linear() = Eigen::AngleAxisd(0.3 * k, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    p.T.translation() = Eigen::Vector3d(k, -2.0 * k, 1.8);
    t.push_back(p);
  }
  const std::string path = ::testing::TempDir() + "gridloc_traj.tum";
  WriteTum(t, path);
  const Trajectory r = ReadTum(path);
  ASSERT_EQ(r.size(), t.size());
  for (size_t k = 0; k < t.size(); ++k) {
    EXPECT_NEAR(r[k].stamp, t[k].stamp, 1e-6);
    EXPECT_LT((r[k].T.matrix() - t[k].T.matrix()).cwiseAbs().maxCoeff(), 1e-6);
  }
  Write(path, "# comment\n0 1 2 3 0 0 0 1\n1 1 2 3 0 0 0\n");
  try {
    ReadTum(path);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("line 3"), std::string::npos) << e.what();
  }
  Write(path, "1 0 0 0 0 0 0 1\n0 0 0 0 0 0 0 1\n");
  EXPECT_THROW(ReadTum(path), Error);
  Write(path, "1 0 0 0 0 0 0 2\n");
  EXPECT_THROW(ReadTum(path), Error);
}

TEST(Render, DrawsTheGridAndTrajectoriesInTheirColours) {
  Grid grid(GridGeometry::Centered(0.0, 0.0, 10.0, 0.1));
  grid.value()[grid.CellIndex(-5.0, 5.0)] = 255;  // one dark cell in the upper left
  Trajectory truth, estimate;
  for (int k = 0; k <= 10; ++k) {
    StampedPose p;
    p.T.translation() = Eigen::Vector3d(-8.0 + 1.6 * k, -3.0, 0.0);
    truth.push_back(p);
    p.T.translation() = Eigen::Vector3d(-8.0 + 1.6 * k, 3.0, 0.0);
    estimate.push_back(p);
  }
  const std::string path = ::testing::TempDir() + "gridloc_render.png";
  WriteGridPng(grid, path, {{&truth, 0, 0, 255, 1}, {&estimate, 255, 0, 0, 1}});
  const cv::Mat img = cv::imread(path, cv::IMREAD_COLOR);
  ASSERT_EQ(img.cols, 200);
  ASSERT_EQ(img.rows, 200);
  // +y up: y = +5 m is row 50, y = -3 m is row 130, y = +3 m is row 70.
  EXPECT_EQ(img.at<cv::Vec3b>(49, 50), cv::Vec3b(0, 0, 0));
  EXPECT_EQ(img.at<cv::Vec3b>(130, 100), cv::Vec3b(255, 0, 0));  // truth blue (BGR)
  EXPECT_EQ(img.at<cv::Vec3b>(70, 100), cv::Vec3b(0, 0, 255));   // estimate red
  EXPECT_EQ(img.at<cv::Vec3b>(100, 100), cv::Vec3b(255, 255, 255));
  // A large grid is reduced, keeping thin structure visible.
  Grid big(GridGeometry::Centered(0.0, 0.0, 100.0, 0.1));
  big.value()[big.CellIndex(0.05, 0.05)] = 200;
  WriteGridPng(big, path, {}, RenderOptions{500});
  const cv::Mat small = cv::imread(path, cv::IMREAD_GRAYSCALE);
  EXPECT_EQ(small.cols, 500);
  double lo;
  cv::minMaxLoc(small, &lo);
  EXPECT_EQ(lo, 55.0);
  EXPECT_THROW(WriteGridPng(grid, "/nonexistent/dir/x.png"), Error);
}

}  // namespace
}  // namespace gridloc
