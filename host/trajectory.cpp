// TUM and KITTI trajectory files.
#include "gridloc/trajectory.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "gridloc/error.hpp"

namespace gridloc {

Trajectory ReadTum(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(ErrorCode::kIo, "trajectory: cannot open " + path);
  Trajectory out;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (line.empty() || line[0] == '#' || line.find_first_not_of(" \t\r") == std::string::npos)
      continue;
    std::istringstream s(line);
    double v[8];
    for (double& x : v)
      if (!(s >> x) || !std::isfinite(x))
        throw Error(ErrorCode::kIo, "trajectory: " + path + " line " + std::to_string(n) +
                                        ": expected 8 numbers 't x y z qx qy qz qw'");
    Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);
    if (std::fabs(q.norm() - 1.0) > 1e-3)
      throw Error(ErrorCode::kIo,
                  "trajectory: " + path + " line " + std::to_string(n) + ": quaternion not unit");
    if (!out.empty() && v[0] < out.back().stamp)
      throw Error(ErrorCode::kIo,
                  "trajectory: " + path + " line " + std::to_string(n) + ": time goes backwards");
    StampedPose p;
    p.stamp = v[0];
    p.T.linear() = q.normalized().toRotationMatrix();
    p.T.translation() = Eigen::Vector3d(v[1], v[2], v[3]);
    out.push_back(p);
  }
  return out;
}

void WriteTum(const Trajectory& trajectory, const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) throw Error(ErrorCode::kIo, "trajectory: cannot write " + path);
  for (const auto& p : trajectory) {
    const Eigen::Quaterniond q(p.T.rotation());
    const Eigen::Vector3d t = p.T.translation();
    std::fprintf(f, "%.6f %.6f %.6f %.6f %.9f %.9f %.9f %.9f\n", p.stamp, t.x(), t.y(), t.z(),
                 q.x(), q.y(), q.z(), q.w());
  }
  if (std::fclose(f) != 0) throw Error(ErrorCode::kIo, "trajectory: writing " + path + " failed");
}

void WriteKittiPoses(const Trajectory& trajectory, const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) throw Error(ErrorCode::kIo, "trajectory: cannot write " + path);
  for (const auto& p : trajectory) {
    const Eigen::Matrix4d m = p.T.matrix();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) std::fprintf(f, "%.9g%c", m(r, c), r == 2 && c == 3 ? '\n' : ' ');
  }
  if (std::fclose(f) != 0) throw Error(ErrorCode::kIo, "trajectory: writing " + path + " failed");
}

}  // namespace gridloc
