// Urban simulator (tiny scenario): byte-identical output for a seed and any thread count, the
// parked-car change share, GPS/odometry/IMU error models, route speeds and turns, LiDAR rings,
// ranges and facade hits, the KITTI layout, and refusal of bad options.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "gridloc/error.hpp"
#include "gridloc/kitti.hpp"
#include "gridloc/simulator.hpp"
#include "host/sim/city.hpp"
#include "host/sim/lidar.hpp"
#include "host/sim/random.hpp"
#include "host/sim/route.hpp"
#include "host/sim/scenario.hpp"
#include "host/sim/world.hpp"
#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

namespace fs = std::filesystem;
constexpr double kPi = 3.14159265358979323846;

// A folder of this process (ctest runs the tests as parallel processes).
std::string FreshDir(const std::string& name) {
  const std::string d =
      ::testing::TempDir() + "gridloc_sim_" + std::to_string(getpid()) + "_" + name;
  fs::remove_all(d);
  return d;
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Numeric CSV with a header line.
struct Csv {
  std::string header;
  std::vector<std::vector<double>> rows;
};
Csv ReadCsv(const std::string& path) {
  Csv csv;
  std::ifstream in(path);
  std::getline(in, csv.header);
  std::string line;
  while (std::getline(in, line)) {
    std::vector<double> row;
    std::stringstream s(line);
    std::string cell;
    while (std::getline(s, cell, ',')) row.push_back(std::strtod(cell.c_str(), nullptr));
    csv.rows.push_back(row);
  }
  return csv;
}

// Every file under `dir`, relative, sorted.
std::vector<std::string> ListFiles(const std::string& dir) {
  std::vector<std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) files.push_back(fs::relative(e.path(), dir).string());
  std::sort(files.begin(), files.end());
  return files;
}

std::vector<float> ReadFloats(const std::string& path) {
  const std::string b = ReadFile(path);
  std::vector<float> v(b.size() / sizeof(float));
  std::memcpy(v.data(), b.data(), v.size() * sizeof(float));
  return v;
}

SimulatorOptions Tiny(uint32_t seed) {
  SimulatorOptions o;
  o.scenario = "tiny";
  o.seed = seed;
  return o;
}

// One tiny simulation (seed 1, default options) shared by the tests.
class Simulator : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new std::string(FreshDir("seed1"));
    summary_ = new SimulationSummary(Simulate(Tiny(1), *dir_));
  }
  static void TearDownTestSuite() {
    std::error_code ec;
    if (dir_ != nullptr) fs::remove_all(*dir_, ec);
    delete dir_;
    delete summary_;
    dir_ = nullptr;
    summary_ = nullptr;
  }
  void SetUp() override { ASSERT_NE(summary_, nullptr) << "the shared simulation failed"; }
  static std::string Run(const char* run) { return *dir_ + "/" + run; }
  static std::string* dir_;
  static SimulationSummary* summary_;
};
std::string* Simulator::dir_ = nullptr;
SimulationSummary* Simulator::summary_ = nullptr;

TEST_F(Simulator, WritesBothRunsInTheKittiLayout) {
  const SimulationSummary& s = *summary_;
  EXPECT_GE(s.district_width_m, 1000.0);
  EXPECT_GE(s.district_height_m, 1000.0);
  EXPECT_GT(s.intersections, 50);
  EXPECT_GT(s.objects.at("buildings"), 500);
  EXPECT_GT(s.objects.at("trees"), 200);
  EXPECT_GT(s.objects.at("poles"), 200);
  for (const SimulationRunSummary* r : {&s.mapping, &s.localization}) {
    EXPECT_NEAR(r->duration_s, 10.0, 0.05) << r->run;
    EXPECT_EQ(r->scans, 101) << r->run;  // 10 Hz, both ends
    EXPECT_GT(r->points, r->scans * 15000) << r->run;
    const std::string d = Run(r->run.c_str());
    for (const char* f : {"times.txt", "poses.txt", "calib.txt", "sensor.txt", "odometry.csv",
                          "imu.csv", "gps.csv", "truth.csv", "objects.csv"})
      EXPECT_TRUE(fs::is_regular_file(d + "/" + f)) << d << "/" << f;
    EXPECT_TRUE(fs::is_regular_file(d + "/velodyne/000100.bin"));
    EXPECT_TRUE(fs::is_regular_file(d + "/rings/000100.bin"));
    EXPECT_FALSE(fs::exists(d + "/velodyne/000101.bin"));
    // The project's KITTI reader takes it as is; calib Tr is the identity.
    const KittiSequence seq = KittiSequence::Open(d);
    ASSERT_EQ(seq.size(), r->scans);
    ASSERT_TRUE(seq.has_poses());
    EXPECT_NEAR(seq.T_w_velo(0).translation().z(), 1.8, 1e-9);
    EXPECT_NEAR(seq.stamp(100), 10.0, 1e-9);
    EXPECT_EQ(seq.ReadScan(7).points.size() * 16, fs::file_size(d + "/velodyne/000007.bin"));
    const std::string sensor = ReadFile(d + "/sensor.txt");
    EXPECT_NE(sensor.find("lidar vlp16\n"), std::string::npos);
    EXPECT_NE(sensor.find("mount_height 1.8\n"), std::string::npos);
    EXPECT_NE(sensor.find("scenario tiny\n"), std::string::npos);
    EXPECT_NE(sensor.find("seed 1\n"), std::string::npos);
    EXPECT_NE(sensor.find("run " + r->run + "\n"), std::string::npos);
    // The noise it states is the simulated sensors' own (SimulatorOptions' defaults here; the
    // values as %.9g writes them).
    const SimulatorOptions defaults;
    const SensorNoise n = OpenDataset(d)->sensor_noise();
    const double deg = M_PI / 180.0;
    EXPECT_NEAR(n.gyro_noise_density.value_or(-1), defaults.imu_noise_deg_s * deg * 0.1, 1e-10);
    EXPECT_NEAR(n.gyro_bias_sigma.value_or(-1), defaults.imu_bias_deg_s * deg, 1e-10);
    EXPECT_NEAR(n.odometry_scale_sigma.value_or(-1), defaults.odometry_scale_error, 1e-10);
    // (the relative noise of 10 ms steps, per metre at the run's top speed: 15-40 km/h here)
    EXPECT_GT(n.odometry_noise_var_per_m.value_or(-1), 1e-4 * (15 / 3.6) * 0.01);
    EXPECT_LT(n.odometry_noise_var_per_m.value_or(-1), 1e-4 * (40 / 3.6) * 0.01);
    EXPECT_EQ(n.yaw_sigma_per_m, 0.0);
    EXPECT_EQ(n.lateral_sigma_per_m, 0.0);
    EXPECT_EQ(ReadCsv(d + "/odometry.csv").header, "stamp,distance_m,speed_mps");
    EXPECT_EQ(ReadCsv(d + "/imu.csv").header, "stamp,yaw_rate");
    EXPECT_EQ(ReadCsv(d + "/gps.csv").header, "stamp,x,y,sigma_m");
    EXPECT_EQ(ReadCsv(d + "/truth.csv").header, "stamp,x,y,yaw");
    EXPECT_EQ(ReadCsv(d + "/objects.csv").rows.size(), static_cast<size_t>(r->parked_cars));
  }
  // The localization run starts 15 m further along the same route.
  const auto a = ReadCsv(Run("mapping") + "/truth.csv").rows[0];
  const auto b = ReadCsv(Run("localization") + "/truth.csv").rows[0];
  EXPECT_NEAR(std::hypot(a[1] - b[1], a[2] - b[2]), 15.0, 0.5);
}

TEST_F(Simulator, SameSeedGivesIdenticalBytesWithAnyThreadCount) {
  const std::string other = FreshDir("seed1_again");
  SimulatorOptions o = Tiny(1);
  o.threads = 1;  // the shared run used the OpenMP default
  Simulate(o, other);
  const std::vector<std::string> files = ListFiles(*dir_);
  ASSERT_EQ(files, ListFiles(other));
  EXPECT_GT(files.size(), 400u);
  for (const std::string& f : files)
    ASSERT_TRUE(ReadFile(*dir_ + "/" + f) == ReadFile(other + "/" + f)) << f << " differs";
  fs::remove_all(other);
}

TEST_F(Simulator, DifferentSeedsDiffer) {
  const std::string other = FreshDir("seed2");
  SimulatorOptions o = Tiny(2);
  o.duration_s = 1.0;
  const SimulationSummary s2 = Simulate(o, other);
  EXPECT_EQ(s2.mapping.scans, 11);
  for (const char* f : {"mapping/velodyne/000000.bin", "mapping/objects.csv", "mapping/gps.csv",
                        "localization/velodyne/000005.bin", "localization/imu.csv"})
    EXPECT_NE(ReadFile(*dir_ + "/" + f), ReadFile(other + "/" + f)) << f;
  EXPECT_NE(ReadFile(*dir_ + "/mapping/poses.txt").substr(0, 200),
            ReadFile(other + "/mapping/poses.txt").substr(0, 200));
  fs::remove_all(other);
}

// The changed share from the two objects.csv files: mapping cars gone or moved, plus new ids.
double ChangedShare(const Csv& mapping, const Csv& later) {
  std::map<int, std::vector<double>> before, after;
  for (const auto& r : mapping.rows) before[static_cast<int>(r[0])] = r;
  for (const auto& r : later.rows) after[static_cast<int>(r[0])] = r;
  int changed = 0;
  for (const auto& [id, row] : before) changed += !after.count(id) || after[id] != row;
  for (const auto& [id, row] : after) changed += !before.count(id);
  return static_cast<double>(changed) / before.size();
}

TEST_F(Simulator, ParkedCarsChangeByTheConfiguredShare) {
  const Csv m = ReadCsv(Run("mapping") + "/objects.csv");
  const Csv l = ReadCsv(Run("localization") + "/objects.csv");
  ASSERT_GT(m.rows.size(), 500u);
  EXPECT_NEAR(ChangedShare(m, l), 0.3, 0.05);
  EXPECT_NEAR(summary_->parked_change_share, 0.3, 0.05);
  EXPECT_GT(summary_->parked_cars_moved, 0);
  EXPECT_GT(summary_->parked_cars_removed, 0);
  EXPECT_GT(summary_->parked_cars_added, 0);
  // Other shares, straight from the model.
  const sim::City city = sim::BuildScenarioCity(Tiny(1));
  for (double share : {0.0, 0.1, 0.6, 1.0}) {
    sim::ParkedChanges ch;
    const auto later = sim::ChangeParkedCars(city, share, 1, &ch);
    Csv a, b;
    for (const auto& c : city.parked) a.rows.push_back({double(c.id), c.x, c.y, c.yaw, c.length});
    for (const auto& c : later) b.rows.push_back({double(c.id), c.x, c.y, c.yaw, c.length});
    EXPECT_NEAR(ChangedShare(a, b), share, 0.05) << share;
  }
}

TEST_F(Simulator, GpsErrorIsAboutTenMetres) {
  for (const char* run : {"mapping", "localization"}) {
    const Csv gps = ReadCsv(Run(run) + "/gps.csv");
    const Csv truth = ReadCsv(Run(run) + "/truth.csv");
    ASSERT_EQ(gps.rows.size(), 11u) << run;  // 1 Hz over 10 s
    double sum = 0.0;
    for (const auto& g : gps.rows) {
      for (double v : g) ASSERT_TRUE(std::isfinite(v)) << run;
      const auto& t = truth.rows.at(static_cast<size_t>(std::lround(g[0] * 100.0)));
      ASSERT_NEAR(t[0], g[0], 1e-9);
      sum += std::hypot(g[1] - t[1], g[2] - t[2]);
      EXPECT_GT(g[3], 0.0);
    }
    const double mean = sum / gps.rows.size();
    EXPECT_GE(mean, 5.0) << run;
    EXPECT_LE(mean, 15.0) << run;
  }
}

TEST_F(Simulator, OdometryShowsTheScaleErrorAndImuTheBias) {
  for (const SimulationRunSummary* r : {&summary_->mapping, &summary_->localization}) {
    const Csv odo = ReadCsv(Run(r->run.c_str()) + "/odometry.csv");
    const Csv truth = ReadCsv(Run(r->run.c_str()) + "/truth.csv");
    const Csv imu = ReadCsv(Run(r->run.c_str()) + "/imu.csv");
    ASSERT_EQ(odo.rows.size(), truth.rows.size());
    ASSERT_EQ(imu.rows.size(), truth.rows.size());
    EXPECT_EQ(odo.rows.size(), 1001u);  // 100 Hz
    double path = 0.0, bias = 0.0;
    for (size_t k = 1; k < truth.rows.size(); ++k) {
      path += std::hypot(truth.rows[k][1] - truth.rows[k - 1][1],
                         truth.rows[k][2] - truth.rows[k - 1][2]);
      ASSERT_GE(odo.rows[k][1], odo.rows[k - 1][1]);  // cumulative
      double dyaw = truth.rows[k][3] - truth.rows[k - 1][3];
      dyaw = std::remainder(dyaw, 2.0 * kPi);
      bias += imu.rows[k][1] - dyaw / 0.01;
    }
    bias /= truth.rows.size() - 1;
    const double scale = odo.rows.back()[1] / path;
    EXPECT_NEAR(scale, 1.008, 0.002) << r->run;
    EXPECT_NEAR(scale, r->odometry_scale, 1e-4) << r->run;
    EXPECT_NEAR(path, r->route_length_m, 0.05) << r->run;
    EXPECT_NEAR(bias * 180.0 / kPi, r->imu_bias_deg_s, 0.05) << r->run;
    EXPECT_GE(std::fabs(r->imu_bias_deg_s), 0.2);
    EXPECT_LE(std::fabs(r->imu_bias_deg_s), 0.4);
  }
}

TEST_F(Simulator, SpeedsAreWithinTwentyFiveToThirtyAwayFromTurns) {
  for (const char* run : {"mapping", "localization"}) {
    const Csv truth = ReadCsv(Run(run) + "/truth.csv");
    const auto& t = truth.rows;
    int checked = 0;
    // (Not within 4 s of the ends either: a turn just beyond them is not in the log.)
    for (size_t k = 400; k + 400 < t.size(); ++k) {
      // No turn within 4 s around k (gentle bends of >= 50 m radius at cruise speed are fine:
      // their yaw rate stays below 0.15 rad/s, a turn's is 0.3..0.5 rad/s).
      bool straight = true;
      for (size_t j = k - 399; j < k + 400; ++j)
        straight &= std::fabs(std::remainder(t[j][3] - t[j - 1][3], 2.0 * kPi)) / 0.01 < 0.15;
      if (!straight) continue;
      const double v = std::hypot(t[k + 5][1] - t[k - 5][1], t[k + 5][2] - t[k - 5][2]) / 0.1;
      EXPECT_GE(v * 3.6, 25.0) << run << " at " << t[k][0];
      EXPECT_LE(v * 3.6, 30.0) << run << " at " << t[k][0];
      ++checked;
    }
    EXPECT_GT(checked, 50) << run;
  }
}

TEST(SimulatorRoute, TurnsAreSmoothWithBoundedYawRateAndSlowDowns) {
  const sim::City city = sim::BuildScenarioCity(Tiny(3));
  const sim::Path path = sim::PlanRoute(city, 3, 2000.0);
  ASSERT_GE(path.length(), 2000.0);
  const sim::Trajectory tr = sim::Drive(path, 0.0, path.length(), 1e9, 27.5 / 3.6);
  const double dt = sim::Trajectory::kDt;
  int turns = 0;
  for (const auto& p : path.pieces()) turns += std::fabs(p.curvature) * p.length > kPi / 6.0;
  EXPECT_GE(turns, 2);
  double prev_heading = 0.0, prev_v = 0.0, v_min = 1e9;
  for (size_t k = 1; k < tr.s.size(); ++k) {
    double x, y, h, curvature;
    path.At(tr.s[k], &x, &y, &h, &curvature);
    const double v = (tr.s[k] - tr.s[k - 1]) / dt;
    v_min = std::min(v_min, v);
    EXPECT_LE(v, 27.5 / 3.6 + 1e-6);
    if (k > 1) {
      EXPECT_LE(std::fabs(h - prev_heading) / dt, 0.6) << "yaw rate at " << k * dt;
      EXPECT_LE(std::fabs(v - prev_v) / dt, 1.35) << "acceleration at " << k * dt;
      EXPECT_LE(v * v * std::fabs(curvature), 1.85) << "lateral acceleration at " << k * dt;
    }
    prev_heading = h;
    prev_v = v;
  }
  EXPECT_LT(v_min * 3.6, 20.0);  // slowed down for the turns
}

TEST_F(Simulator, RingsAndRangesFollowTheBeamTable) {
  const BeamTable table = BeamTable::Vlp16();
  for (const char* run : {"mapping", "localization"}) {
    for (int k = 0; k <= 100; k += 20) {
      char name[64];
      std::snprintf(name, sizeof(name), "/%06d.bin", k);
      const std::vector<float> xyzi = ReadFloats(Run(run) + "/velodyne" + name);
      const std::string rings = ReadFile(Run(run) + "/rings" + name);
      ASSERT_EQ(xyzi.size(), 4 * rings.size()) << run << name;
      ASSERT_GT(rings.size(), 15000u);
      int prev_ring = 0;
      for (size_t i = 0; i < rings.size(); ++i) {
        const int ring = static_cast<uint8_t>(rings[i]);
        ASSERT_LT(ring, table.size());
        ASSERT_GE(ring, prev_ring);  // ring by ring
        prev_ring = ring;
        const double x = xyzi[4 * i], y = xyzi[4 * i + 1], z = xyzi[4 * i + 2];
        const double r = std::sqrt(x * x + y * y + z * z);
        ASSERT_LE(r, 100.0 + 1e-4);
        ASSERT_GE(r, 0.5 - 1e-4);
        ASSERT_NEAR(std::atan2(z, std::hypot(x, y)) * 180.0 / kPi, table.elevation_deg[ring], 0.01);
        ASSERT_GE(xyzi[4 * i + 3], 0.0f);
        ASSERT_LE(xyzi[4 * i + 3], 1.0f);
      }
    }
  }
}

TEST_F(Simulator, FacadePointsLieOnTheFacadePlane) {
  const sim::City city = sim::BuildScenarioCity(Tiny(1));
  const KittiSequence seq = KittiSequence::Open(Run("mapping"));
  // World points above the curbs of every 10th scan, and the buildings near the route.
  std::vector<Eigen::Vector3d> pts;
  for (int k = 0; k < seq.size(); k += 10) {
    const Scan scan = seq.ReadScan(k);
    for (const PointXYZI& p : scan.points) {
      const Eigen::Vector3d w = seq.T_w_velo(k) * Eigen::Vector3d(p.x, p.y, p.z);
      if (w.z() > 0.5) pts.push_back(w);
    }
  }
  const Eigen::Vector3d start = seq.T_w_velo(0).translation();
  int best_count = 0;
  std::vector<double> best;
  for (const sim::Building& b : city.buildings) {
    if (std::hypot(b.cx - start.x(), b.cy - start.y()) > 120.0) continue;
    const double c = std::cos(b.yaw), s = std::sin(b.yaw);
    for (int face = 0; face < 4; ++face) {
      // Face planes: +-length/2 along the axis, +-depth/2 across it.
      const bool along = face < 2;
      const double sign = face % 2 == 0 ? 1.0 : -1.0;
      const double off = 0.5 * (along ? b.length : b.depth);
      const double half = 0.5 * (along ? b.depth : b.length) - 0.5;  // clear of the edges
      std::vector<double> dist;
      for (const Eigen::Vector3d& w : pts) {
        if (w.z() > b.height - 0.3) continue;
        const double dx = w.x() - b.cx, dy = w.y() - b.cy;
        const double u = dx * c + dy * s, v = -dx * s + dy * c;
        const double normal = along ? u : v, tangent = along ? v : u;
        const double d = sign * normal - off;
        if (std::fabs(d) < 0.3 && std::fabs(tangent) < half) dist.push_back(std::fabs(d));
      }
      if (static_cast<int>(dist.size()) > best_count) {
        best_count = static_cast<int>(dist.size());
        best = dist;
      }
    }
  }
  ASSERT_GT(best_count, 300) << "no facade seen well";
  const auto within = std::count_if(best.begin(), best.end(), [](double d) { return d <= 0.03; });
  EXPECT_GE(static_cast<double>(within) / best.size(), 0.99);
  std::nth_element(best.begin(), best.begin() + best.size() / 2, best.end());
  EXPECT_LT(best[best.size() / 2], 0.012);
}

TEST(SimulatorRaycast, GridIndexFindsWhatBruteForceFinds) {
  // The district with its parked cars, indexed in 2 m cells and in a few 5 km cells (each
  // holding everything in its quarter: a brute-force search).
  const sim::City city = sim::BuildScenarioCity(Tiny(5));
  std::vector<sim::Prim> prims = city.prims;
  for (const auto& car : city.parked) sim::AppendCarPrims(car, sim::ObjectKind::kParkedCar, &prims);
  const sim::World grid(prims, 2.0), flat(prims, 5000.0);
  ASSERT_LE(flat.cells_x() * flat.cells_y(), 16);
  const sim::LidarSpec spec = sim::MakeLidarSpec(BeamTable::Hdl64e(), 0, 0.0, 0.0, 0.0);
  sim::BeamGeometry g;
  g.beams = spec.table.size();
  for (float e : spec.table.elevation_deg) {
    const double el = e * kPi / 180.0;
    g.tan_el.push_back(std::tan(el));
    g.cos_el.push_back(std::cos(el));
    g.sin_el.push_back(std::sin(el));
    g.rho_max.push_back(120.0 * std::cos(el));
  }
  sim::ColumnHits a, b;
  a.Resize(g.beams);
  b.Resize(g.beams);
  sim::Rng rng(5, 99);
  int surfaces = 0;
  for (int k = 0; k < 300; ++k) {
    // Sensors on random streets, random azimuths.
    const sim::Road& r = city.roads[rng.Int(static_cast<int>(city.roads.size()))];
    const Eigen::Vector2d p = r.line[0] + rng.Uniform() * (r.line[1] - r.line[0]);
    const double az = rng.Uniform(0.0, 2.0 * kPi);
    grid.CastColumn(p.x(), p.y(), 1.8, std::cos(az), std::sin(az), g, nullptr, &a);
    flat.CastColumn(p.x(), p.y(), 1.8, std::cos(az), std::sin(az), g, nullptr, &b);
    for (int i = 0; i < g.beams; ++i) {
      ASSERT_EQ(a.rho[i], b.rho[i]) << "column " << k << " beam " << i;
      surfaces += a.prim[i] >= 0;
    }
  }
  EXPECT_GT(surfaces, 300 * 64 / 10);  // many beams hit something other than the ground
}

TEST(SimulatorRaycast, MovingObjectsHitLikeStaticOnes) {
  // One car 12 m ahead and a pole to the left, once static and once moving.
  std::vector<sim::Prim> car;
  sim::ParkedCar c;
  c.x = 12.0;
  c.y = 0.5;
  c.yaw = 0.3;
  sim::AppendCarPrims(c, sim::ObjectKind::kMovingVehicle, &car);
  car.push_back(sim::Prim::Cylinder(0.0, 6.0, 0.2, 0.0, 5.0, sim::ObjectKind::kPole, 0.5f));
  const sim::World with(car, 2.0), without(std::vector<sim::Prim>{}, 2.0);
  sim::DynamicSet moving, none;
  moving.Build(car, 0.0, 0.0, 1.0);
  ASSERT_EQ(moving.prims().size(), car.size());
  sim::SweepSimulator lidar(sim::MakeLidarSpec(BeamTable::Vlp16(), 0, 0.0, 0.01, 0.0));
  sim::Sweep a, b;
  lidar.Run(with, &none, 0.0, 0.0, 1.8, 0.0, 7, 0, &a);
  lidar.Run(without, &moving, 0.0, 0.0, 1.8, 0.0, 7, 0, &b);
  EXPECT_EQ(a.xyzi, b.xyzi);
  EXPECT_EQ(a.ring, b.ring);
  int on_car = 0;
  for (size_t i = 0; i < a.size(); ++i)
    on_car += a.xyzi[4 * i] > 9.0 && a.xyzi[4 * i] < 15.0 && a.xyzi[4 * i + 2] > 0.22 - 1.8;
  EXPECT_GT(on_car, 50);
  // A moving object over the sensor is dropped (it would overlap the vehicle carrying it).
  sim::DynamicSet over;
  over.Build(
      {sim::Prim::Box(0.5, 0.0, 0.0, 4.5, 1.8, 0.2, 1.5, sim::ObjectKind::kMovingVehicle, 0.4f)},
      0.0, 0.0, 1.0);
  EXPECT_TRUE(over.prims().empty());
}

TEST(SimulatorOptions, LocalizationRunMayUseAnotherLidarAndHeight) {
  const std::string dir = FreshDir("hdl");
  SimulatorOptions o = Tiny(4);
  o.duration_s = 0.5;
  o.localization_lidar = BeamTable::Hdl64e();
  o.localization_height = 2.1;
  const SimulationSummary s = Simulate(o, dir);
  EXPECT_EQ(s.mapping.lidar, "vlp16");
  EXPECT_EQ(s.localization.lidar, "hdl64e");
  const std::string sensor = ReadFile(dir + "/localization/sensor.txt");
  EXPECT_NE(sensor.find("lidar hdl64e\n"), std::string::npos);
  EXPECT_NE(sensor.find("mount_height 2.1\n"), std::string::npos);
  const KittiSequence seq = KittiSequence::Open(dir + "/localization");
  EXPECT_NEAR(seq.T_w_velo(3).translation().z(), 2.1, 1e-9);
  const std::string rings = ReadFile(dir + "/localization/rings/000003.bin");
  EXPECT_GT(rings.size(), 60000u);
  int max_ring = 0;
  for (char r : rings) max_ring = std::max(max_ring, static_cast<int>(static_cast<uint8_t>(r)));
  EXPECT_EQ(max_ring, 63);
  fs::remove_all(dir);
}

TEST(SimulatorOptions, BadOptionsAreRefused) {
  const std::string dir = FreshDir("bad");
  const auto refused = [&](const std::function<void(SimulatorOptions&)>& change) {
    SimulatorOptions o = Tiny(1);
    change(o);
    return testing::ErrorCodeOf([&] { Simulate(o, dir); });
  };
  const ErrorCode bad = ErrorCode::kInvalidArgument;
  EXPECT_EQ(refused([](SimulatorOptions& o) { o.scenario = "huge"; }), bad);
  EXPECT_EQ(refused([](SimulatorOptions& o) { o.parked_change_share = 1.5; }), bad);
  EXPECT_EQ(refused([](SimulatorOptions& o) { o.parked_change_share = -0.1; }), bad);
  EXPECT_EQ(refused([](SimulatorOptions& o) { o.mapping_height = 0.1; }), bad);
  EXPECT_EQ(refused([](SimulatorOptions& o) { o.localization_height = std::nan(""); }), bad);
  EXPECT_EQ(refused([](SimulatorOptions& o) { o.speed_min_kmh = 40.0; }), bad);
  EXPECT_EQ(refused([](SimulatorOptions& o) { o.scan_rate_hz = 0.0; }), bad);
  EXPECT_EQ(refused([](SimulatorOptions& o) { o.azimuth_steps = -5; }), bad);
  EXPECT_EQ(refused([](SimulatorOptions& o) { o.range_noise = -0.01; }), bad);
  EXPECT_EQ(refused([](SimulatorOptions& o) { o.duration_s = -1.0; }), bad);
  EXPECT_EQ(refused([](SimulatorOptions& o) {
              o.localization_lidar = BeamTable{"custom", {-10.0f, 0.0f, 10.0f}};
            }),
            bad);
  EXPECT_FALSE(fs::exists(dir)) << "nothing is written for refused options";
  // An output folder that cannot be created.
  fs::create_directories(dir);
  std::ofstream(dir + "/file") << "x";
  EXPECT_EQ(testing::ErrorCodeOf([&] { Simulate(Tiny(1), dir + "/file/sub"); }), ErrorCode::kIo);
  EXPECT_EQ(testing::ErrorCodeOf([&] { Simulate(Tiny(1), ""); }), bad);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace gridloc
