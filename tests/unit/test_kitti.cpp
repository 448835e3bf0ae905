// KITTI reader: real sequences, the cam0 -> Velodyne pose conversion, and refusal of bad files.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cstdio>
#include <fstream>
#include <functional>

#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

std::string TempDir(const std::string& name) {
  const std::string d = ::testing::TempDir() + "gridloc_kitti_" + name;
  std::system(("rm -rf '" + d + "' && mkdir -p '" + d + "/velodyne'").c_str());
  return d;
}

void Write(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

const char* kCalib =
    "P0: 7.18e+02 0 6.07e+02 0 0 7.18e+02 1.85e+02 0 0 0 1 0\n"
    "Tr: 4.276802385584e-04 -9.999672484946e-01 -8.084491683471e-03 -1.198459927713e-02 "
    "-7.210626507497e-03 8.081198471645e-03 -9.999413164504e-01 -5.403984729748e-02 "
    "9.999738645903e-01 4.859485810390e-04 -7.206933692422e-03 -2.921968648686e-01\n";

// A tiny but valid sequence with `n` scans of 3 points.
std::string MakeSequence(const std::string& name, int n) {
  const std::string d = TempDir(name);
  Write(d + "/calib.txt", kCalib);
  std::string times, poses;
  for (int k = 0; k < n; ++k) {
    times += std::to_string(0.1 * k) + "\n";
    poses += "1 0 0 0 0 1 0 0 0 0 1 " + std::to_string(0.8 * k) + "\n";
    const float pts[12] = {1, 2, 3, 0.5f, 4, 5, 6, 0.1f, -7, 8, -9, 0.2f};
    char file[64];
    std::snprintf(file, sizeof(file), "/velodyne/%06d.bin", k);
    std::ofstream(d + file, std::ios::binary)
        .write(reinterpret_cast<const char*>(pts), sizeof(pts));
  }
  Write(d + "/times.txt", times);
  Write(d + "/poses.txt", poses);
  return d;
}

TEST(Kitti, RealSequencesOpenWithPosesInTheVelodyneFrame) {
  const auto seqs = testing::KittiSequences();
  if (seqs.empty()) GTEST_SKIP() << "no KITTI data in " << testing::DataDir();
  for (const auto& s : seqs) {
    const KittiSequence seq = KittiSequence::Open(testing::KittiDir(s));
    ASSERT_EQ(seq.size(), 10) << s;
    ASSERT_TRUE(seq.has_poses());
    // P(0) is the identity, so T_w_velo(0) = inv(Tr) Tr = identity.
    EXPECT_LT((seq.T_w_velo(0).matrix() - Eigen::Matrix4d::Identity()).cwiseAbs().maxCoeff(), 1e-6)
        << s;
    // The car drives forward along the Velodyne x axis (x fwd, y left, z up), not along z as cam0.
    const Eigen::Vector3d d = seq.T_w_velo(9).translation() - seq.T_w_velo(0).translation();
    EXPECT_GT(d.norm(), 4.0) << s;
    EXPECT_LT(std::fabs(d.z()), 0.25 * d.norm()) << s;
    const Scan scan = seq.ReadScan(0);
    EXPECT_GT(scan.points.size(), 100000u) << s;
    EXPECT_TRUE(scan.ring.empty());
    EXPECT_DOUBLE_EQ(scan.stamp, seq.stamp(0));
  }
}

TEST(Kitti, ConvertsCam0PosesWithTheCalibration) {
  const std::string d = MakeSequence("conv", 2);
  const KittiSequence seq = KittiSequence::Open(d);
  // cam0 moved 0.8 m along its z axis (forward) -> Velodyne moved ~0.8 m along its x axis.
  const Eigen::Vector3d t = seq.T_w_velo(1).translation();
  EXPECT_NEAR(t.x(), 0.8, 0.01);
  EXPECT_NEAR(t.y(), 0.0, 0.02);
  EXPECT_NEAR(t.z(), 0.0, 0.02);
  const Eigen::Isometry3d expect = seq.Tr_cam0_velo().inverse() *
                                   KittiSequence::ParsePose12("1 0 0 0 0 1 0 0 0 0 1 0.8", "t") *
                                   seq.Tr_cam0_velo();
  EXPECT_LT((seq.T_w_velo(1).matrix() - expect.matrix()).cwiseAbs().maxCoeff(), 1e-9);
  const Scan s = seq.ReadScan(1);
  ASSERT_EQ(s.points.size(), 3u);
  EXPECT_FLOAT_EQ(s.points[2].z, -9.0f);
}

TEST(Kitti, RefusesBadFilesWithClearErrors) {
  EXPECT_EQ(testing::ErrorCodeOf([] { KittiSequence::Open("/nonexistent/kitti"); }),
            ErrorCode::kIo);
  {
    const std::string d = MakeSequence("trunc", 2);
    std::ofstream(d + "/velodyne/000001.bin", std::ios::binary | std::ios::app).write("xyz", 3);
    const KittiSequence seq = KittiSequence::Open(d);
    try {
      seq.ReadScan(1);
      FAIL() << "truncated scan accepted";
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kIo);
      EXPECT_NE(std::string(e.what()).find("16-byte"), std::string::npos) << e.what();
    }
  }
  {
    const std::string d = MakeSequence("badpose", 2);
    Write(d + "/poses.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 nan 0 0 0 1 0\n");
    EXPECT_EQ(testing::ErrorCodeOf([&] { KittiSequence::Open(d); }), ErrorCode::kIo);
  }
  {
    const std::string d = MakeSequence("shortpose", 3);
    Write(d + "/poses.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n");
    EXPECT_EQ(testing::ErrorCodeOf([&] { KittiSequence::Open(d); }), ErrorCode::kIo);
  }
  {
    const std::string d = MakeSequence("notrot", 1);
    Write(d + "/poses.txt", "2 0 0 0 0 1 0 0 0 0 1 0\n");
    EXPECT_EQ(testing::ErrorCodeOf([&] { KittiSequence::Open(d); }), ErrorCode::kIo);
  }
  {
    const std::string d = MakeSequence("nocalib", 1);
    Write(d + "/calib.txt", "P0: 1 2 3\n");
    EXPECT_EQ(testing::ErrorCodeOf([&] { KittiSequence::Open(d); }), ErrorCode::kIo);
  }
  {
    const std::string d = MakeSequence("backwards", 2);
    Write(d + "/times.txt", "0.5\n0.1\n");
    EXPECT_EQ(testing::ErrorCodeOf([&] { KittiSequence::Open(d); }), ErrorCode::kIo);
  }
  {
    const std::string d = MakeSequence("empty", 1);
    std::remove((d + "/velodyne/000000.bin").c_str());
    EXPECT_EQ(testing::ErrorCodeOf([&] { KittiSequence::Open(d); }), ErrorCode::kIo);
  }
}

}  // namespace
}  // namespace gridloc
