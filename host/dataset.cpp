// OpenDataset and the dataset of the KITTI odometry layout, with the extras of simulated runs
// (rings/, sensor.txt, odometry.csv, imu.csv, gps.csv; see docs/DATASET_LAYOUT.md).
#include "gridloc/dataset.hpp"

#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "gridloc/carmen.hpp"
#include "gridloc/error.hpp"
#include "gridloc/kitti.hpp"

namespace gridloc {

Pose2 ComposePlanar(const Pose2& pose, const Pose2& increment) {
  const double c = std::cos(pose.yaw), s = std::sin(pose.yaw);
  return {pose.x + c * increment.x - s * increment.y, pose.y + s * increment.x + c * increment.y,
          std::remainder(pose.yaw + increment.yaw, 2.0 * M_PI)};
}

Pose2 RelativePlanar(const Pose2& from, const Pose2& to) {
  const double c = std::cos(from.yaw), s = std::sin(from.yaw);
  const double dx = to.x - from.x, dy = to.y - from.y;
  return {c * dx + s * dy, -s * dx + c * dy, std::remainder(to.yaw - from.yaw, 2.0 * M_PI)};
}

namespace {

bool IsFile(const std::string& p) {
  struct stat st;
  return stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

bool IsDir(const std::string& p) {
  struct stat st;
  return stat(p.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

// Rows of a CSV file with a fixed header; every row must have `columns` finite numbers.
std::vector<std::vector<double>> ReadCsv(const std::string& path, const std::string& header) {
  std::ifstream in(path);
  if (!in) throw Error(ErrorCode::kIo, "dataset: cannot open " + path);
  std::string line;
  if (!std::getline(in, line)) throw Error(ErrorCode::kIo, "dataset: " + path + " is empty");
  if (!line.empty() && line.back() == '\r') line.pop_back();
  if (line != header)
    throw Error(ErrorCode::kIo,
                "dataset: " + path + ": expected the header '" + header + "', got '" + line + "'");
  const size_t columns = static_cast<size_t>(std::count(header.begin(), header.end(), ',')) + 1;
  std::vector<std::vector<double>> rows;
  for (int n = 2; std::getline(in, line); ++n) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    std::vector<double> row;
    std::stringstream s(line);
    std::string field;
    while (std::getline(s, field, ',')) {
      char* end = nullptr;
      const double v = std::strtod(field.c_str(), &end);
      if (end == field.c_str() || *end != '\0' || !std::isfinite(v))
        throw Error(ErrorCode::kIo, "dataset: " + path + " line " + std::to_string(n) + ": '" +
                                        field + "' is not a finite number");
      row.push_back(v);
    }
    if (row.size() != columns)
      throw Error(ErrorCode::kIo, "dataset: " + path + " line " + std::to_string(n) + ": " +
                                      std::to_string(row.size()) + " fields, expected " +
                                      std::to_string(columns));
    if (!rows.empty() && row[0] < rows.back()[0])
      throw Error(ErrorCode::kIo,
                  "dataset: " + path + " line " + std::to_string(n) + ": time goes backwards");
    rows.push_back(std::move(row));
  }
  return rows;
}

class KittiLayoutDataset final : public Dataset {
 public:
  explicit KittiLayoutDataset(const std::string& dir) : dir_(dir), seq_(KittiSequence::Open(dir)) {
    weighting_.beams = BeamTable::Hdl64e();  // KITTI's sensor
    weighting_.mount_height = 1.73f;
    const std::string sensor = dir + "/sensor.txt";
    if (IsFile(sensor)) {
      simulated_ = true;
      std::ifstream in(sensor);
      std::string line, key, value;
      while (std::getline(in, line)) {  // `key value ...` (a key may take several values)
        std::istringstream fields(line);
        if (!(fields >> key >> value)) continue;
        if (key == "lidar") {
          weighting_.beams = BeamTable::ByName(value);
        } else if (key == "mount_height") {
          char* end = nullptr;
          const double h = std::strtod(value.c_str(), &end);
          if (*end != '\0' || !(h > 0.0 && h < 10.0))
            throw Error(ErrorCode::kIo,
                        "dataset: " + sensor + ": bad mount_height '" + value + "'");
          weighting_.mount_height = static_cast<float>(h);
        } else if (std::optional<double>* stated = NoiseField(key)) {
          char* end = nullptr;
          const double v = std::strtod(value.c_str(), &end);
          if (*end != '\0' || !(v >= 0.0 && std::isfinite(v)))
            throw Error(ErrorCode::kIo, "dataset: " + sensor + ": " + key + " is '" + value +
                                            "': it takes a finite number >= 0");
          *stated = v;
        }
      }
    }
    if (IsFile(dir + "/odometry.csv"))
      for (const auto& r : ReadCsv(dir + "/odometry.csv", "stamp,distance_m,speed_mps"))
        odometry_.push_back({r[0], r[1], r[2]});
    if (IsFile(dir + "/imu.csv"))
      for (const auto& r : ReadCsv(dir + "/imu.csv", "stamp,yaw_rate"))
        imu_.push_back({r[0], r[1]});
    if (IsFile(dir + "/gps.csv"))
      for (const auto& r : ReadCsv(dir + "/gps.csv", "stamp,x,y,sigma_m"))
        gps_.push_back({r[0], r[1], r[2], r[3]});
  }

  std::string kind() const override { return simulated_ ? "sim" : "kitti"; }
  const std::string& path() const override { return dir_; }
  int size() const override { return seq_.size(); }
  double stamp(int k) const override { return seq_.stamp(k); }

  Scan ReadScan(int k) const override {
    Scan scan = seq_.ReadScan(k);
    char name[32];
    std::snprintf(name, sizeof(name), "/rings/%06d.bin", k);
    const std::string rings = dir_ + name;
    if (IsFile(rings)) {
      std::ifstream in(rings, std::ios::binary | std::ios::ate);
      const std::streamoff bytes = in.tellg();
      if (bytes != static_cast<std::streamoff>(scan.points.size()))
        throw Error(ErrorCode::kIo, "dataset: " + rings + " has " + std::to_string(bytes) +
                                        " rings for " + std::to_string(scan.points.size()) +
                                        " points");
      std::vector<uint8_t> r(scan.points.size());
      in.seekg(0);
      if (!in.read(reinterpret_cast<char*>(r.data()), bytes))
        throw Error(ErrorCode::kIo, "dataset: reading " + rings + " failed");
      scan.ring.assign(r.begin(), r.end());
    }
    return scan;
  }

  bool has_poses() const override { return seq_.has_poses(); }
  Eigen::Isometry3d T_map_sensor(int k) const override {
    if (!seq_.has_poses())
      throw Error(ErrorCode::kInvalidInput, "dataset: " + dir_ + " has no poses.txt");
    return seq_.T_w_velo(k);
  }
  WeightingOptions DefaultWeighting() const override { return weighting_; }
  const std::vector<OdometrySample>& odometry() const override { return odometry_; }
  const std::vector<ImuSample>& imu() const override { return imu_; }
  const std::vector<GpsFix>& gps() const override { return gps_; }
  // imu.csv's rates are the means over the 10 ms before their stamps (docs/DATASET_LAYOUT.md).
  YawRateSamples imu_rates() const override { return YawRateSamples::kIntervalMeans; }
  const SensorNoise& sensor_noise() const override { return noise_; }

 private:
  // The field of noise_ that sensor.txt's `key` states, or nullptr for another key.
  std::optional<double>* NoiseField(const std::string& key) {
    for (const SensorNoiseKey& k : kSensorNoiseKeys)
      if (key == k.key) return &(noise_.*k.field);
    return nullptr;
  }

  std::string dir_;
  KittiSequence seq_;
  bool simulated_ = false;
  WeightingOptions weighting_;
  std::vector<OdometrySample> odometry_;
  std::vector<ImuSample> imu_;
  std::vector<GpsFix> gps_;
  SensorNoise noise_;
};

}  // namespace

std::unique_ptr<Dataset> OpenDataset(const std::string& path) {
  if (IsDir(path)) return std::make_unique<KittiLayoutDataset>(path);
  if (!IsFile(path)) throw Error(ErrorCode::kIo, "dataset: no such file or folder " + path);
  if (IsCarmenLogPath(path)) return OpenCarmenLog(path);
  throw Error(ErrorCode::kIo,
              "dataset: " + path + " is neither a KITTI-layout folder nor a CARMEN log");
}

}  // namespace gridloc
