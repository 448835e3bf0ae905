// Reader of the KITTI odometry layout: velodyne/NNNNNN.bin, poses.txt (cam0), calib.txt (Tr),
// times.txt. Poses are converted to the Velodyne frame: T_w_velo(k) = inv(Tr) * P(k) * Tr.
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "gridloc/types.hpp"

namespace gridloc {

class KittiSequence {
 public:
  // Reads calib.txt, times.txt and (when present) poses.txt, and lists the scans. Throws
  // Error(kIo) for a missing folder or file, a malformed line, or counts that disagree.
  static KittiSequence Open(const std::string& dir);

  const std::string& dir() const { return dir_; }
  int size() const { return static_cast<int>(scan_files_.size()); }
  bool has_poses() const { return !poses_velo_.empty(); }
  double stamp(int k) const { return times_.at(k); }
  // Pose of the Velodyne at scan k in the frame of the Velodyne at scan 0.
  const Eigen::Isometry3d& T_w_velo(int k) const { return poses_velo_.at(k); }
  const Eigen::Isometry3d& Tr_cam0_velo() const { return tr_; }
  // Reads scan k (float32 x y z reflectance records). Throws Error(kIo) for a missing file or a
  // size that is not a whole number of records.
  Scan ReadScan(int k) const;

  // Reads a KITTI .bin file on its own.
  static Scan ReadBin(const std::string& path);
  // Parses a 3x4 row-major matrix of 12 numbers. Throws Error(kIo) with `where` otherwise.
  static Eigen::Isometry3d ParsePose12(const std::string& text, const std::string& where);

 private:
  std::string dir_;
  std::vector<std::string> scan_files_;
  std::vector<double> times_;
  std::vector<Eigen::Isometry3d, Eigen::aligned_allocator<Eigen::Isometry3d>> poses_velo_;
  Eigen::Isometry3d tr_ = Eigen::Isometry3d::Identity();
};

}  // namespace gridloc
