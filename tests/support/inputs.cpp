// Shared test and benchmark inputs.
#include "tests/support/inputs.hpp"

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <random>

namespace gridloc::testing {

std::string DataDir() {
  if (const char* v = std::getenv("GRIDLOC_DATA_DIR")) return v;
  return GRIDLOC_TEST_DATA_DIR;
}

std::string KittiDir(const std::string& seq) { return DataDir() + "/kitti/" + seq; }

std::vector<std::string> KittiSequences() {
  std::vector<std::string> out;
  for (const char* s : {"00", "02", "04", "06", "08"}) {
    struct stat st;
    if (stat((KittiDir(s) + "/velodyne").c_str(), &st) == 0) out.push_back(s);
  }
  return out;
}

Scan KittiScan(const std::string& seq, int k) {
  return KittiSequence::Open(KittiDir(seq)).ReadScan(k);
}

WeightingOptions KittiOptions() {
  WeightingOptions o;
  o.beams = BeamTable::Hdl64e();
  o.mount_height = 1.73f;
  return o;
}

Eigen::Isometry3d StreetPose(double x, double y, double height) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(x, y, height);
  return T;
}

Scan Vlp16StreetScan(uint32_t seed, double x) {
  LidarModel lidar;
  lidar.beams = BeamTable::Vlp16();
  return SimulateScan(Scene::Street(seed), lidar, StreetPose(x), seed + 1000);
}

WeightingOptions Vlp16Options(double height) {
  WeightingOptions o;
  o.beams = BeamTable::Vlp16();
  o.mount_height = static_cast<float>(height);
  return o;
}

Scan RandomScan(uint32_t seed, int n, const BeamTable& beams) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::uniform_int_distribution<int> ring(0, beams.size() - 1);
  Scan s;
  s.points.reserve(n);
  for (int i = 0; i < n; ++i) {
    PointXYZI p;
    if (i > 0 && i % 17 == 0) {
      p = s.points[i - 1];  // same cell as its predecessor, nearer or farther
      const float f = 1.0f + 0.01f * u(rng);
      p.x *= f;
      p.y *= f;
      p.z *= f;
    } else {
      const float r = 0.5f + 40.0f * (0.5f + 0.5f * u(rng));  // some under min_range
      const float a = 3.14159265f * u(rng);
      p.x = r * std::cos(a);
      p.y = r * std::sin(a);
      p.z = -2.0f + 4.0f * (0.5f + 0.5f * u(rng));
    }
    p.intensity = 0.5f;
    s.points.push_back(p);
    s.ring.push_back(static_cast<uint16_t>(i > 0 && i % 17 == 0 ? s.ring.back() : ring(rng)));
  }
  return s;
}

WeightedCloud RandomWeightedCloud(uint32_t seed, int n, float extent) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-extent, extent), w(0.01f, 3.0f), z(-2.0f, 5.0f);
  WeightedCloud c;
  for (int i = 0; i < n; ++i) c.points.push_back({u(rng), u(rng), z(rng), w(rng)});
  return c;
}

LikelihoodField RandomField(uint32_t seed, double cx, double half_m, double resolution) {
  std::mt19937 rng(seed);
  const GridGeometry g = GridGeometry::Centered(cx, 0.0, half_m, resolution);
  Grid grid(g);
  std::uniform_int_distribution<int> cell(0, static_cast<int>(g.cells()) - 1), m(1, 255);
  for (int64_t i = 0; i < g.cells() / 19; ++i)
    grid.value()[cell(rng)] = static_cast<uint8_t>(m(rng));
  return MakeLikelihoodField(grid);
}

Eigen::Isometry3d PlanarPose(double x, double y, double yaw, double z) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

double DistanceToPath(const std::vector<Eigen::Vector2d>& path, const Eigen::Vector2d& q) {
  if (path.size() == 1) return (path[0] - q).norm();
  double best = 1e300;
  for (size_t i = 0; i + 1 < path.size(); ++i) {
    const Eigen::Vector2d d = path[i + 1] - path[i];
    const double t = std::clamp((q - path[i]).dot(d) / std::max(d.squaredNorm(), 1e-12), 0.0, 1.0);
    best = std::min(best, (path[i] + t * d - q).norm());
  }
  return best;
}

ErrorCode ErrorCodeOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.code();
  }
  ADD_FAILURE() << "no gridloc::Error thrown";
  return ErrorCode::kUnavailable;
}

bool OpenClRequired() {
  const char* v = std::getenv("GRIDLOC_REQUIRE_OPENCL");
  return v != nullptr && std::string(v) == "1";
}

std::vector<std::string> BackendKinds() {
  // Only looks for a usable device (no kernel build here: this runs at test discovery); a device
  // whose kernels then fail to build fails the tests, it does not skip them.
  std::vector<std::string> kinds = {"cpu"};
  bool usable = false;
  for (const DeviceInfo& d : ListDevices()) usable = usable || d.usable;
  if (usable || OpenClRequired()) kinds.push_back("opencl");
  return kinds;
}

std::unique_ptr<internal::Backend> MakeBackend(const std::string& kind) {
  if (kind == "cpu") return internal::MakeCpuBackend();
  return internal::MakeOpenClBackend("");
}

// Routing "device": an "opencl" engine runs every stage on the device, PoCL included.
Engine MakeEngine(const std::string& kind) { return Engine(EngineOptions{kind, "", "device"}); }

Grid StreetMap(const Engine& engine, const Scene& scene, uint32_t seed, double x0, double x1) {
  Grid grid(GridGeometry::Centered(0.5 * (x0 + x1), -1.5, 0.5 * (x1 - x0) + 40.0, 0.1));
  const LidarModel lidar;
  for (double x = x0; x <= x1 + 1e-9; x += 4.0) {
    const Eigen::Isometry3d T = StreetPose(x);
    engine.Rasterize(engine.WeightPoints(SimulateScan(scene, lidar, T, seed++), Vlp16Options()), T,
                     &grid);
  }
  engine.Finalize(&grid);
  return grid;
}

}  // namespace gridloc::testing
