// Reader of the KITTI odometry layout.
#include "gridloc/kitti.hpp"

#include <dirent.h>
#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "gridloc/error.hpp"

namespace gridloc {
namespace {

bool IsDir(const std::string& p) {
  struct stat st;
  return stat(p.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

std::vector<std::string> ReadLines(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(ErrorCode::kIo, "kitti: cannot open " + path);
  std::vector<std::string> lines;
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.find_first_not_of(" \t") == std::string::npos) continue;
    lines.push_back(line);
  }
  return lines;
}

}  // namespace

Eigen::Isometry3d KittiSequence::ParsePose12(const std::string& text, const std::string& where) {
  std::istringstream s(text);
  double v[12];
  for (int i = 0; i < 12; ++i)
    if (!(s >> v[i]) || !std::isfinite(v[i]))
      throw Error(ErrorCode::kIo,
                  "kitti: " + where + ": expected 12 finite numbers (3x4 row-major)");
  std::string extra;
  if (s >> extra) throw Error(ErrorCode::kIo, "kitti: " + where + ": more than 12 numbers");
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = v[4 * r + c];
  const Eigen::Matrix3d R = m.topLeftCorner<3, 3>();
  if ((R * R.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-3 ||
      R.determinant() < 0.0)
    throw Error(ErrorCode::kIo, "kitti: " + where + ": the rotation part is not a rotation");
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.matrix() = m;
  return T;
}

KittiSequence KittiSequence::Open(const std::string& dir) {
  KittiSequence seq;
  seq.dir_ = dir;
  if (!IsDir(dir)) throw Error(ErrorCode::kIo, "kitti: no such folder " + dir);
  const std::string velo = dir + "/velodyne";
  DIR* d = opendir(velo.c_str());
  if (d == nullptr) throw Error(ErrorCode::kIo, "kitti: no velodyne/ folder in " + dir);
  while (dirent* e = readdir(d)) {
    const std::string n = e->d_name;
    if (n.size() > 4 && n.compare(n.size() - 4, 4, ".bin") == 0)
      seq.scan_files_.push_back(velo + "/" + n);
  }
  closedir(d);
  std::sort(seq.scan_files_.begin(), seq.scan_files_.end());
  if (seq.scan_files_.empty()) throw Error(ErrorCode::kIo, "kitti: no .bin scans in " + velo);

  // calib.txt: the "Tr:" line is the Velodyne -> cam0 transform.
  bool have_tr = false;
  for (const std::string& line : ReadLines(dir + "/calib.txt")) {
    if (line.rfind("Tr:", 0) == 0) {
      seq.tr_ = ParsePose12(line.substr(3), dir + "/calib.txt Tr");
      have_tr = true;
    }
  }
  if (!have_tr) throw Error(ErrorCode::kIo, "kitti: " + dir + "/calib.txt has no Tr: line");

  const std::vector<std::string> times = ReadLines(dir + "/times.txt");
  for (size_t i = 0; i < times.size(); ++i) {
    char* end = nullptr;
    const double t = std::strtod(times[i].c_str(), &end);
    if (end == times[i].c_str() || !std::isfinite(t))
      throw Error(ErrorCode::kIo,
                  "kitti: times.txt line " + std::to_string(i + 1) + " is not a number");
    if (!seq.times_.empty() && t < seq.times_.back())
      throw Error(ErrorCode::kIo,
                  "kitti: times.txt goes backwards at line " + std::to_string(i + 1));
    seq.times_.push_back(t);
  }
  if (seq.times_.size() < seq.scan_files_.size())
    throw Error(ErrorCode::kIo, "kitti: times.txt has " + std::to_string(seq.times_.size()) +
                                    " stamps for " + std::to_string(seq.scan_files_.size()) +
                                    " scans");

  std::ifstream probe(dir + "/poses.txt");
  if (probe) {
    const std::vector<std::string> lines = ReadLines(dir + "/poses.txt");
    if (lines.size() < seq.scan_files_.size())
      throw Error(ErrorCode::kIo, "kitti: poses.txt has " + std::to_string(lines.size()) +
                                      " poses for " + std::to_string(seq.scan_files_.size()) +
                                      " scans");
    const Eigen::Isometry3d tr_inv = seq.tr_.inverse();
    for (size_t k = 0; k < seq.scan_files_.size(); ++k) {
      const Eigen::Isometry3d P =
          ParsePose12(lines[k], dir + "/poses.txt line " + std::to_string(k + 1));
      seq.poses_velo_.push_back(tr_inv * P * seq.tr_);  // T_w_velo = inv(Tr) * P * Tr
    }
  }
  return seq;
}

Scan KittiSequence::ReadBin(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) throw Error(ErrorCode::kIo, "kitti: cannot open " + path);
  const std::streamoff bytes = in.tellg();
  if (bytes % 16 != 0)
    throw Error(ErrorCode::kIo, "kitti: " + path + " has " + std::to_string(bytes) +
                                    " bytes, not a whole number of 16-byte records (truncated?)");
  Scan scan;
  scan.points.resize(static_cast<size_t>(bytes / 16));
  in.seekg(0);
  if (!in.read(reinterpret_cast<char*>(scan.points.data()), bytes))
    throw Error(ErrorCode::kIo, "kitti: reading " + path + " failed");
  return scan;
}

Scan KittiSequence::ReadScan(int k) const {
  if (k < 0 || k >= size())
    throw Error(ErrorCode::kInvalidArgument, "kitti: scan " + std::to_string(k) + " out of range");
  Scan scan = ReadBin(scan_files_[k]);
  scan.stamp = times_[k];
  return scan;
}

}  // namespace gridloc
