// Trajectories: timestamped poses, read and written as TUM files (`t x y z qx qy qz qw`, one
// line per pose) or KITTI pose files (row-major 3x4 per line).
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <vector>

namespace gridloc {

struct StampedPose {
  double stamp = 0.0;                                   // seconds
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();  // pose in the map frame
};
using Trajectory = std::vector<StampedPose, Eigen::aligned_allocator<StampedPose>>;

// Throws Error(kIo) naming the line for malformed lines, non-unit quaternions or time going
// backwards; '#' lines are comments.
Trajectory ReadTum(const std::string& path);
void WriteTum(const Trajectory& trajectory, const std::string& path);
void WriteKittiPoses(const Trajectory& trajectory, const std::string& path);

}  // namespace gridloc
