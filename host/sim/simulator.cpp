// Simulate(): checks the options, builds the district, changes the parked cars, plans the route,
// and simulates and writes the mapping and localization runs (docs/DATASET_LAYOUT.md).
#include "gridloc/simulator.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <system_error>
#include <vector>

#include "gridloc/error.hpp"
#include "host/sim/city.hpp"
#include "host/sim/lidar.hpp"
#include "host/sim/random.hpp"
#include "host/sim/route.hpp"
#include "host/sim/scenario.hpp"
#include "host/sim/sensors.hpp"
#include "host/sim/traffic.hpp"
#include "host/sim/world.hpp"

namespace gridloc {
namespace sim {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr double kPi = 3.14159265358979323846;
constexpr double kGridCell = 2.0;  // m, cells of the ray-casting index
// m: moving vehicles whose footprint grown by this holds the sensor would overlap the vehicle
// carrying it (the sensor sits at its centre, about 2.3 m behind its front): not drawn.
constexpr double kEgoClearance = 2.5;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

void Require(bool ok, const std::string& what) {
  if (!ok) throw Error(ErrorCode::kInvalidArgument, "simulate: " + what);
}

bool InRange(double v, double lo, double hi) { return std::isfinite(v) && v >= lo && v <= hi; }

// Appends printf-formatted text.
template <typename... Args>
void Append(std::string* out, const char* fmt, Args... args) {
  char buf[512];
  const int n = std::snprintf(buf, sizeof(buf), fmt, args...);
  if (n > 0) out->append(buf, std::min<size_t>(static_cast<size_t>(n), sizeof(buf) - 1));
}

// Writes files of one run folder and counts their bytes.
class RunWriter {
 public:
  explicit RunWriter(std::string dir) : dir_(std::move(dir)) {}
  const std::string& dir() const { return dir_; }
  uint64_t bytes() const { return bytes_; }

  // Creates the folder with velodyne/ and rings/, and removes scans of an earlier simulation.
  void Prepare() {
    for (const char* sub : {"", "/velodyne", "/rings"}) {
      const std::string d = dir_ + sub;
      std::error_code ec;
      fs::create_directories(d, ec);
      if (!fs::is_directory(d, ec))
        throw Error(ErrorCode::kIo, "simulate: cannot create the folder " + d);
      if (*sub == '\0') continue;
      for (const auto& entry : fs::directory_iterator(d, ec)) {
        if (entry.path().extension() == ".bin") {
          std::error_code rm;
          fs::remove(entry.path(), rm);
          if (rm) throw Error(ErrorCode::kIo, "simulate: cannot remove " + entry.path().string());
        }
      }
      if (ec) throw Error(ErrorCode::kIo, "simulate: cannot list " + d);
    }
  }

  void Write(const std::string& name, const void* data, size_t size) {
    const std::string path = dir_ + "/" + name;
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (f == nullptr) throw Error(ErrorCode::kIo, "simulate: cannot write " + path);
    const bool ok = (size == 0 || std::fwrite(data, 1, size, f) == size);
    if (std::fclose(f) != 0 || !ok)
      throw Error(ErrorCode::kIo, "simulate: writing " + path + " failed (disk full?)");
    bytes_ += size;
  }
  void Write(const std::string& name, const std::string& text) {
    Write(name, text.data(), text.size());
  }

 private:
  std::string dir_;
  uint64_t bytes_ = 0;
};

double Clean(double v) { return v == 0.0 ? 0.0 : v; }  // no "-0" in the text files

struct RunInput {
  const char* name;
  uint64_t run;
  LidarSpec lidar;
  double height;
  double s_start;
  const std::vector<ParkedCar>* parked;
};

SimulationRunSummary SimulateRun(const SimulatorOptions& o, const ScenarioSpec& spec,
                                 const City& city, const Path& path, const RunInput& in,
                                 RunWriter* writer,
                                 const std::function<void(const std::string&, double)>& progress) {
  const auto t0 = Clock::now();
  SimulationRunSummary sum;
  sum.run = in.name;
  sum.lidar = in.lidar.key;
  sum.mount_height = in.height;

  // Motion.
  Rng speed(o.seed, kStreamSpeed, in.run);
  const double margin = 0.1 * (o.speed_max_kmh - o.speed_min_kmh);
  const double cruise_kmh = speed.Uniform(o.speed_min_kmh + margin, o.speed_max_kmh - margin);
  sum.cruise_speed_kmh = cruise_kmh;
  const Trajectory tr =
      Drive(path, in.s_start, in.s_start + spec.distance, spec.duration, cruise_kmh / 3.6);
  sum.duration_s = tr.duration();
  sum.route_length_m = tr.s.back() - tr.s.front();
  for (size_t k = 1; k < tr.s.size(); ++k) {
    double x, y, h;
    int road;
    path.At(0.5 * (tr.s[k] + tr.s[k - 1]), &x, &y, &h, nullptr, &road);
    if (road >= 0 && city.roads[road].buildings == 0) sum.open_stretch_m += tr.s[k] - tr.s[k - 1];
  }
  for (const PathPiece& p : path.pieces())
    if (p.curvature != 0.0 && std::fabs(p.curvature) * p.length > kPi / 6.0 &&
        p.s0 >= tr.s.front() && p.s0 + p.length <= tr.s.back())
      ++sum.turns;

  // Other sensors.
  SensorModel model;
  model.odometry_scale_error = o.odometry_scale_error;
  model.odometry_noise = o.odometry_noise;
  model.imu_bias_deg_s = o.imu_bias_deg_s;
  model.imu_noise_deg_s = o.imu_noise_deg_s;
  model.gps_error_m = o.gps_error_m;
  model.gps_correlation_s = o.gps_correlation_s;
  model.gps_jumps_per_hour = o.gps_jumps_per_hour;
  const SensorLogs logs = SimulateSensors(path, tr, model, o.seed, in.run);
  sum.gps_error_mean_m = logs.gps_error_mean_m;
  sum.gps_error_max_m = logs.gps_error_max_m;
  sum.odometry_scale = logs.odometry_scale;
  sum.imu_bias_deg_s = logs.imu_bias0_deg_s;

  // The world of this run: the district, its parked cars, its traffic.
  std::vector<Prim> prims = city.prims;
  for (const ParkedCar& car : *in.parked) AppendCarPrims(car, ObjectKind::kParkedCar, &prims);
  const World world(std::move(prims), kGridCell);
  const std::vector<Vehicle> traffic = MakeTraffic(city, o.seed, in.run, tr.duration() + 1.0);
  sum.parked_cars = static_cast<int>(in.parked->size());
  sum.moving_vehicles = static_cast<int>(traffic.size());

  // Sweeps.
  SweepSimulator lidar(in.lidar);
  const int scans = static_cast<int>(std::floor(tr.duration() * o.scan_rate_hz + 1e-9)) + 1;
  std::string times, poses;
  Sweep sweep;
  DynamicSet dynamic;
  std::vector<Prim> moving;
  char name[64];
  const int report_every = std::max(1, scans / 100);
  for (int k = 0; k < scans; ++k) {
    const double t = k / o.scan_rate_hz;
    double x, y, heading;
    path.At(tr.SAt(t), &x, &y, &heading);
    moving.clear();
    TrafficPrims(traffic, t, x, y, in.lidar.max_range + 20.0, &moving);
    dynamic.Build(moving, x, y, kEgoClearance);
    lidar.Run(world, &dynamic, x, y, in.height, heading, Hash(o.seed, kStreamLidar, in.run, k),
              o.threads, &sweep);
    std::snprintf(name, sizeof(name), "velodyne/%06d.bin", k);
    writer->Write(name, sweep.xyzi.data(), sweep.xyzi.size() * sizeof(float));
    std::snprintf(name, sizeof(name), "rings/%06d.bin", k);
    writer->Write(name, sweep.ring.data(), sweep.ring.size());
    sum.points += static_cast<int64_t>(sweep.size());
    Append(&times, "%.6f\n", t);
    const double c = Clean(std::cos(heading)), s = Clean(std::sin(heading));
    Append(&poses, "%.9g %.9g 0 %.9g %.9g %.9g 0 %.9g 0 0 1 %.9g\n", c, Clean(-s), Clean(x), s, c,
           Clean(y), in.height);
    if (progress && (k % report_every == 0 || k + 1 == scans))
      progress(in.name, static_cast<double>(k + 1) / scans);
  }
  sum.scans = scans;
  writer->Write("times.txt", times);
  writer->Write("poses.txt", poses);
  writer->Write("calib.txt",
                "P0: 1 0 0 0 0 1 0 0 0 0 1 0\nP1: 1 0 0 0 0 1 0 0 0 0 1 0\n"
                "P2: 1 0 0 0 0 1 0 0 0 0 1 0\nP3: 1 0 0 0 0 1 0 0 0 0 1 0\n"
                "Tr: 1 0 0 0 0 1 0 0 0 0 1 0\n");

  std::string sensor;
  Append(&sensor, "lidar %s\n", in.lidar.key.c_str());
  Append(&sensor, "mount_height %.9g\n", in.height);
  Append(&sensor, "scenario %s\n", o.scenario.c_str());
  Append(&sensor, "seed %u\n", static_cast<unsigned>(o.seed));
  Append(&sensor, "run %s\n", in.name);
  Append(&sensor, "beams %d\n", in.lidar.table.size());
  Append(&sensor, "azimuth_steps %d\n", in.lidar.azimuth_steps);
  Append(&sensor, "scan_rate_hz %.9g\n", o.scan_rate_hz);
  Append(&sensor, "min_range %.9g\n", in.lidar.min_range);
  Append(&sensor, "max_range %.9g\n", in.lidar.max_range);
  Append(&sensor, "range_noise %.9g\n", in.lidar.range_noise);
  std::string elev = "elevation_deg";
  for (float e : in.lidar.table.elevation_deg) Append(&elev, " %.9g", static_cast<double>(e));
  sensor += elev + "\n";
  Append(&sensor, "gps_sigma_m %.9g\n", o.gps_error_m);
  double top_speed = 0.0;
  for (size_t k = 1; k < tr.s.size(); ++k)
    top_speed = std::max(top_speed, (tr.s[k] - tr.s[k - 1]) / Trajectory::kDt);
  const SensorNoise noise = StatedNoise(model, top_speed);
  for (const SensorNoiseKey& k : kSensorNoiseKeys)
    if (const std::optional<double>& v = noise.*k.field) Append(&sensor, "%s %.9g\n", k.key, *v);
  Append(&sensor, "frame map\n");
  writer->Write("sensor.txt", sensor);

  std::string csv = "stamp,distance_m,speed_mps\n";
  for (const OdometrySample& s : logs.odometry)
    Append(&csv, "%.6f,%.6f,%.6f\n", s.stamp, s.distance_m, s.speed_mps);
  writer->Write("odometry.csv", csv);
  csv = "stamp,yaw_rate\n";
  for (const ImuSample& s : logs.imu) Append(&csv, "%.6f,%.9f\n", s.stamp, Clean(s.yaw_rate));
  writer->Write("imu.csv", csv);
  csv = "stamp,x,y,sigma_m\n";
  for (const GpsFix& g : logs.gps)
    Append(&csv, "%.6f,%.4f,%.4f,%.3f\n", g.stamp, Clean(g.x), Clean(g.y), g.sigma_m);
  writer->Write("gps.csv", csv);
  csv = "stamp,x,y,yaw\n";
  for (const TruthSample& s : logs.truth)
    Append(&csv, "%.6f,%.6f,%.6f,%.9f\n", s.stamp, Clean(s.x), Clean(s.y), Clean(s.yaw));
  writer->Write("truth.csv", csv);
  csv = "id,x,y,yaw,length,width,height\n";
  for (const ParkedCar& car : *in.parked)
    Append(&csv, "%d,%.4f,%.4f,%.6f,%.4f,%.4f,%.4f\n", car.id, Clean(car.x), Clean(car.y),
           Clean(car.yaw), car.length, car.width, car.height);
  writer->Write("objects.csv", csv);

  sum.bytes = writer->bytes();
  sum.seconds = Seconds(t0);
  return sum;
}

}  // namespace

ScenarioSpec CheckOptions(const SimulatorOptions& o) {
  ScenarioSpec spec;
  if (o.scenario == "tiny") {
    spec.duration = 10.0;
  } else if (o.scenario == "small") {
    spec.duration = 60.0;
  } else if (o.scenario == "large") {
    spec.width = 2000.0;
    spec.height = 1600.0;
    spec.distance = 10300.0;
  } else {
    Require(false, "unknown scenario '" + o.scenario + "' (tiny|small|large)");
  }
  Require(InRange(o.mapping_height, 0.3, 5.0), "mapping_height must be in [0.3, 5] m");
  Require(InRange(o.localization_height, 0.3, 5.0), "localization_height must be in [0.3, 5] m");
  Require(InRange(o.parked_change_share, 0.0, 1.0), "parked_change_share must be in [0, 1]");
  Require(o.azimuth_steps >= 0 && o.azimuth_steps <= 100000,
          "azimuth_steps must be in [0, 100000] (0: the model's)");
  Require(InRange(o.max_range, 0.0, 1000.0) && (o.max_range == 0.0 || o.max_range >= 5.0),
          "max_range must be 0 (the model's) or in [5, 1000] m");
  Require(InRange(o.range_noise, 0.0, 1.0), "range_noise must be in [0, 1] m");
  Require(InRange(o.dropout, 0.0, 0.99), "dropout must be in [0, 0.99]");
  Require(InRange(o.scan_rate_hz, 0.5, 50.0), "scan_rate_hz must be in [0.5, 50]");
  Require(InRange(o.speed_min_kmh, 1.0, 80.0) && InRange(o.speed_max_kmh, o.speed_min_kmh, 80.0),
          "speeds must satisfy 1 <= speed_min_kmh <= speed_max_kmh <= 80");
  Require(InRange(o.duration_s, 0.0, 36000.0),
          "duration_s must be in [0, 36000] s (0: the scenario's)");
  Require(InRange(o.localization_start_offset_m, 0.0, 10000.0),
          "localization_start_offset_m must be in [0, 10000] m");
  Require(InRange(o.odometry_scale_error, -0.5, 0.5),
          "odometry_scale_error must be in [-0.5, 0.5]");
  Require(InRange(o.odometry_noise, 0.0, 0.5), "odometry_noise must be in [0, 0.5]");
  Require(InRange(o.imu_bias_deg_s, 0.0, 10.0), "imu_bias_deg_s must be in [0, 10]");
  Require(InRange(o.imu_noise_deg_s, 0.0, 10.0), "imu_noise_deg_s must be in [0, 10]");
  Require(InRange(o.gps_error_m, 0.0, 1000.0), "gps_error_m must be in [0, 1000]");
  Require(InRange(o.gps_correlation_s, 1.0, 1e6), "gps_correlation_s must be in [1, 1e6] s");
  Require(InRange(o.gps_jumps_per_hour, 0.0, 3600.0), "gps_jumps_per_hour must be in [0, 3600]");
  Require(o.threads >= 0 && o.threads <= 1024, "threads must be in [0, 1024]");
  if (o.duration_s > 0.0) {
    spec.duration = o.duration_s;
    spec.distance = std::numeric_limits<double>::infinity();
  }
  return spec;
}

City BuildScenarioCity(const SimulatorOptions& options) {
  const ScenarioSpec spec = CheckOptions(options);
  return BuildCity(options.seed, spec.width, spec.height);
}

namespace {

SimulationSummary SimulateAll(const SimulatorOptions& o, const std::string& out_dir,
                              const std::function<void(const std::string&, double)>& progress) {
  const auto t0 = Clock::now();
  const ScenarioSpec spec = CheckOptions(o);
  const LidarSpec map_lidar =
      MakeLidarSpec(o.mapping_lidar, o.azimuth_steps, o.max_range, o.range_noise, o.dropout);
  const LidarSpec loc_lidar =
      MakeLidarSpec(o.localization_lidar, o.azimuth_steps, o.max_range, o.range_noise, o.dropout);
  Require(!out_dir.empty(), "the output folder is empty");
  Require(map_lidar.max_range > map_lidar.min_range && loc_lidar.max_range > loc_lidar.min_range,
          "max_range must exceed the sensor's minimum range");
  RunWriter map_writer(out_dir + "/mapping"), loc_writer(out_dir + "/localization");
  map_writer.Prepare();
  loc_writer.Prepare();

  SimulationSummary sum;
  sum.scenario = o.scenario;
  sum.seed = o.seed;
  if (progress) progress("city", 0.0);
  const auto tc = Clock::now();
  const City city = BuildCity(o.seed, spec.width, spec.height);
  ParkedChanges changes;
  const std::vector<ParkedCar> later =
      ChangeParkedCars(city, o.parked_change_share, o.seed, &changes);
  const double max_speed = o.speed_max_kmh / 3.6;
  const double drive = std::isfinite(spec.distance) ? spec.distance : spec.duration * max_speed;
  const Path path = PlanRoute(city, o.seed, o.localization_start_offset_m + drive + 60.0);
  sum.city_seconds = Seconds(tc);
  if (progress) progress("city", 1.0);

  sum.district_width_m = city.x_max - city.x_min;
  sum.district_height_m = city.y_max - city.y_min;
  sum.intersections = city.counts.at("intersections");
  sum.street_segments = static_cast<int>(city.roads.size());
  for (const Road& r : city.roads) sum.street_length_m += r.Length();
  for (const char* k : {"buildings", "trees", "park_trees", "bushes", "poles", "signs", "sidewalks",
                        "parked_cars", "primitives"})
    sum.objects[k] = city.counts.at(k);
  sum.parked_cars_removed = changes.removed;
  sum.parked_cars_moved = changes.moved;
  sum.parked_cars_added = changes.added;
  sum.parked_change_share =
      city.parked.empty() ? 0.0
                          : static_cast<double>(changes.removed + changes.moved + changes.added) /
                                city.parked.size();

  sum.mapping = SimulateRun(o, spec, city, path,
                            {"mapping", 0, map_lidar, o.mapping_height, 0.0, &city.parked},
                            &map_writer, progress);
  sum.localization = SimulateRun(
      o, spec, city, path,
      {"localization", 1, loc_lidar, o.localization_height, o.localization_start_offset_m, &later},
      &loc_writer, progress);
  sum.seconds = Seconds(t0);
  return sum;
}

}  // namespace
}  // namespace sim

SimulationSummary Simulate(const SimulatorOptions& options, const std::string& out_dir,
                           const std::function<void(const std::string&, double)>& progress) {
  return sim::SimulateAll(options, out_dir, progress);
}

}  // namespace gridloc
