// The gridloc command-line tool: `gridloc devices`, `gridloc rasterize` (weighting and grid
// rasterization of a KITTI sequence or a generated street), more sub-commands as the engine grows.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "cli_util.hpp"
#include "commands.hpp"
#include "gridloc/gridloc.hpp"

namespace {

using gridloc::Error;
using gridloc::ErrorCode;

const char* kUsage =
    "usage: gridloc <command> [options]\n"
    "\n"
    "commands:\n"
    "  devices      list OpenCL platforms and devices, and the one `auto` picks\n"
    "  rasterize    weight the points of scans and rasterize them into one grid (Guo Alg. 1)\n"
    "  simulate     generate an urban scenario: a mapping run and a localization run\n"
    "  map build    build a tiled map from a dataset with trusted poses\n"
    "  map render   render a region of a tiled map as a PNG, with trajectories\n"
    "  eval         errors of an estimated trajectory against ground truth: report and plots\n"
    "  localize     track a log on a tiled map (maximum-likelihood matching, Guo)\n"
    "  odometry     LiDAR odometry without a map (Fourier-Mellin scan to scan, Rohde)\n"
    "\n"
    "`gridloc <command> --help` describes a command.\n";

const char* kRasterizeUsage =
    "usage: gridloc rasterize (--dataset D | --scene street) [options]\n"
    "\n"
    "Weights every scan's points (Guo ring compression + Rohde vertical surfaces), rasterizes "
    "them\n"
    "with the dataset's poses into one grid, prints the figures and writes the grid as a PNG.\n"
    "\n"
    "  --dataset D          a dataset with trusted poses: KITTI-layout folder or CARMEN log\n"
    "  --scene street       a generated street (VLP-16, 10 scans 1 m apart) instead of a dataset\n"
    "  --frames A:B         scans A <= k < B (default: all)\n"
    "  --out FILE.png       grid image (default: grid.png)\n"
    "  --resolution M       cell size in metres (default 0.1)\n"
    "  --beams NAME         vlp16 | hdl64e | planar (default: the dataset's sensor)\n"
    "  --height M           sensor mounting height (default: the dataset's)\n"
    "  --extractors LIST    ring,vertical (default both)\n"
    "  --min-points N       T_cell (default 2)\n"
    "  --backend B          auto | opencl | cpu (default: $GRIDLOC_BACKEND or auto)\n"
    "  --device SPEC        OpenCL device 'P:D' or name substring (default: $GRIDLOC_DEVICE)\n";

using gridloc::cli::Fail;
using gridloc::cli::LoadTrajectory;
using gridloc::cli::ParseArgs;
using gridloc::cli::ParseFrames;
using gridloc::cli::ParseNumber;

int RunDevices(int argc, char** argv) {
  auto args = ParseArgs(argc, argv, 2, {});
  if (args.count("help")) {
    std::puts(
        "usage: gridloc devices\n\nLists the OpenCL platforms and devices found and marks the one "
        "`auto` picks.");
    return 0;
  }
  if (!gridloc::BuiltWithOpenCl()) {
    std::puts("gridloc was built without OpenCL: only the cpu backend is available");
    return 0;
  }
  std::string error;
  const auto devices = gridloc::ListDevices(&error);
  if (devices.empty()) {
    std::printf("no OpenCL device found%s%s\nauto -> cpu\n", error.empty() ? "" : ": ",
                error.c_str());
    return 0;
  }
  bool any = false;
  for (const auto& d : devices) {
    std::printf("%s %d:%d  %-8s %s / %s  [%s]%s%s\n", d.auto_pick ? "*" : " ", d.platform_index,
                d.device_index, d.type.c_str(), d.platform.c_str(), d.name.c_str(),
                d.version.c_str(),
                d.usable ? "" : "  unusable: ", d.usable ? "" : d.why_not.c_str());
    any = any || d.auto_pick;
  }
  if (any) {
    try {
      gridloc::Engine engine(gridloc::EngineOptions{"opencl", "", ""});
      std::printf("auto -> %s (kernels built)\n", engine.backend_name().c_str());
    } catch (const Error& e) {
      std::printf("auto -> cpu (the marked device failed: %s)\n", e.what());
    }
  } else {
    std::puts("auto -> cpu (no usable device)");
  }
  return 0;
}

// Progress on stderr, at most a few times a second, with a rate.
class Progress {
 public:
  explicit Progress(std::string what) : what_(std::move(what)), start_(Clock::now()) {}
  void operator()(int done, int total) {
    const auto now = Clock::now();
    if (done < total && now - last_ < std::chrono::milliseconds(250)) return;
    last_ = now;
    const double s = std::chrono::duration<double>(now - start_).count();
    std::fprintf(stderr, "\r%s: %d/%d (%.1f/s)   ", what_.c_str(), done, total,
                 s > 0 ? done / s : 0.0);
    if (done == total) std::fprintf(stderr, "\n");
  }

 private:
  using Clock = std::chrono::steady_clock;
  std::string what_;
  Clock::time_point start_, last_;
};

std::string BaseName(std::string p) {
  while (!p.empty() && p.back() == '/') p.pop_back();
  const auto s = p.find_last_of('/');
  return s == std::string::npos ? p : p.substr(s + 1);
}

const char* kMapBuildUsage =
    "usage: gridloc map build --dataset D --out MAP [options]\n"
    "\n"
    "Weights every scan of a dataset with trusted poses (a simulated mapping run, a KITTI "
    "sequence\n"
    "with poses.txt, or the corrected poses of a CARMEN log), rasterizes it into 100 m tiles of "
    "one\n"
    "global grid and writes the tiled map to the folder MAP.\n"
    "\n"
    "  --dataset D          KITTI-layout folder or CARMEN log (.log/.clf, optionally .gz/.bz2)\n"
    "  --out MAP            map folder to write (created; an existing map is replaced)\n"
    "  --frames A:B         scans A <= k < B (default: all)\n"
    "  --resolution M       cell size (default 0.1 m)\n"
    "  --tile-cells N       cells per tile side (default 1000)\n"
    "  --min-points N       T_cell (default 2)\n"
    "  --values-only K      store a compact vehicle map instead of every accumulator: 'gaps' "
    "keeps\n"
    "                       cell values and height gaps, 'values' only the values (such maps\n"
    "                       cannot be extended or merged later)\n"
    "  --backend B          auto | opencl | cpu;  --device SPEC  OpenCL device\n";

int RunMapBuild(int argc, char** argv) {
  auto args = ParseArgs(argc, argv, 3,
                        {"dataset", "out", "frames", "resolution", "tile-cells", "min-points",
                         "backend", "device", "values-only"});
  if (args.count("help")) {
    std::fputs(kMapBuildUsage, stdout);
    return 0;
  }
  if (!args.count("dataset") || !args.count("out"))
    Fail("map build: --dataset and --out are required");
  int first, last;
  ParseFrames(args, &first, &last);
  gridloc::MapGeoreference geo;
  if (args.count("resolution")) geo.resolution = ParseNumber(args["resolution"], "--resolution");
  if (!(geo.resolution >= 0.01 && geo.resolution <= 10.0))
    Fail("--resolution must be in [0.01, 10] m");
  if (args.count("tile-cells"))
    geo.tile_cells = static_cast<int>(ParseNumber(args["tile-cells"], "--tile-cells"));
  if (geo.tile_cells < 16 || geo.tile_cells > 8192) Fail("--tile-cells must be in [16, 8192]");
  gridloc::GridOptions go;
  if (args.count("min-points"))
    go.min_points = static_cast<int>(ParseNumber(args["min-points"], "--min-points"));

  const auto ds = gridloc::OpenDataset(args["dataset"]);
  geo.frame = ds->kind() + ":" + BaseName(ds->path());
  gridloc::Engine engine(gridloc::EngineOptions{args["backend"], args["device"], ""});
  std::printf("backend: %s (%s)\n", engine.backend_name().c_str(),
              engine.routing_summary().c_str());
  if (!engine.fallback_reason().empty())
    std::printf("  (auto fell back to cpu: %s)\n", engine.fallback_reason().c_str());
  std::printf("dataset: %s (%s, %d scans, beams %s)\n", ds->path().c_str(), ds->kind().c_str(),
              ds->size(), ds->DefaultWeighting().beams.name.c_str());

  Progress progress("map build: scans");
  gridloc::MapBuildStats stats;
  const auto t0 = std::chrono::steady_clock::now();
  const gridloc::TiledMap map = gridloc::BuildMap(engine, *ds, ds->DefaultWeighting(), geo, go,
                                                  first, last, std::ref(progress), &stats);
  const double build_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  gridloc::MapWriteOptions wo;
  if (args.count("values-only")) {
    const std::string k = args["values-only"];
    if (k != "gaps" && k != "values") Fail("--values-only must be 'gaps' or 'values'");
    wo.values_only = true;
    wo.height_gaps = k == "gaps";
  }
  const gridloc::MapSizeStats size = gridloc::MapStore::Write(map, args["out"], wo);
  int64_t occupied = 0;
  for (const auto& k : map.Keys()) occupied += map.FindTile(k)->OccupiedCells();

  std::printf("scans: %d in %.1f s (%.1f scans/s, %.1f M points/s), route %.0f m\n", stats.scans,
              build_s, stats.scans / build_s, stats.points / build_s / 1e6, stats.path_length_m);
  std::printf("points: %lld, weighted %lld (%.1f%%), rasterized %lld\n",
              static_cast<long long>(stats.points), static_cast<long long>(stats.weighted),
              100.0 * stats.weighted / std::max<int64_t>(1, stats.points),
              static_cast<long long>(stats.rasterized));
  std::printf("map: %zu tiles of %.0f m (%.2f km^2), %lld occupied cells\n", size.tiles,
              map.tile_size_m(), size.mapped_area_km2, static_cast<long long>(occupied));
  std::printf(
      "disk (%s): %.2f MB (%.1f KB per tile, %.2f MB/km^2 of tiles, %.2f MB per km of route)\n",
      !wo.values_only  ? "all accumulators"
      : wo.height_gaps ? "values and gaps"
                       : "values",
      size.total_bytes / 1e6, size.mean_tile_bytes / 1e3, size.bytes_per_km2 / 1e6,
      stats.path_length_m > 0 ? size.total_bytes / 1e6 / (stats.path_length_m / 1000.0) : 0.0);
  std::printf("wrote %s\n", args["out"].c_str());
  return 0;
}

const char* kMapRenderUsage =
    "usage: gridloc map render --map MAP --out FILE.png [options]\n"
    "\n"
    "Renders the cell values of a tiled map (dark = high M, like Guo Fig. 4b) with trajectories "
    "in\n"
    "colour: the estimate red, the ground truth blue.\n"
    "\n"
    "  --map MAP            map folder (gridloc map build)\n"
    "  --out FILE.png       image to write\n"
    "  --trajectory TRAJ    estimated trajectory (TUM format), drawn red\n"
    "  --truth TRAJ         ground-truth trajectory (TUM file, or a dataset: its trusted poses),\n"
    "                       drawn blue\n"
    "  --region \"X0 Y0 X1 Y1\"  map-frame rectangle (default: the trajectories + 30 m, or all "
    "tiles)\n"
    "  --max-pixels N       longest image side (default 8000; larger maps are max-pooled)\n";

int RunMapRender(int argc, char** argv) {
  auto args =
      ParseArgs(argc, argv, 3, {"map", "out", "trajectory", "truth", "region", "max-pixels"});
  if (args.count("help")) {
    std::fputs(kMapRenderUsage, stdout);
    return 0;
  }
  if (!args.count("map") || !args.count("out")) Fail("map render: --map and --out are required");
  const gridloc::MapStore store = gridloc::MapStore::Open(args["map"]);
  gridloc::Trajectory estimate, truth;
  if (args.count("trajectory")) estimate = LoadTrajectory(args["trajectory"]);
  if (args.count("truth")) truth = LoadTrajectory(args["truth"]);

  const gridloc::TiledMap lattice(store.georef(), store.options());
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  if (args.count("region")) {
    if (std::sscanf(args["region"].c_str(), "%lf %lf %lf %lf", &x0, &y0, &x1, &y1) != 4 ||
        !(x1 > x0) || !(y1 > y0))
      Fail("--region must be \"X0 Y0 X1 Y1\" with X1 > X0 and Y1 > Y0");
  } else if (!estimate.empty() || !truth.empty()) {
    gridloc::cli::ExtendByTrajectories({&estimate, &truth}, 30.0, &x0, &y0, &x1, &y1);
  } else {
    for (const auto& k : store.Keys()) {
      const gridloc::GridGeometry g = lattice.TileGeometry(k);
      x0 = std::min(x0, g.origin_x);
      y0 = std::min(y0, g.origin_y);
      x1 = std::max(x1, g.origin_x + g.width * g.resolution);
      y1 = std::max(y1, g.origin_y + g.height * g.resolution);
    }
    if (store.Keys().empty()) Fail("map render: the map has no tiles");
  }
  gridloc::RenderOptions ro;
  if (args.count("max-pixels"))
    ro.max_pixels = static_cast<int>(ParseNumber(args["max-pixels"], "--max-pixels"));
  if (ro.max_pixels < 16 || ro.max_pixels > 32768) Fail("--max-pixels must be in [16, 32768]");
  const gridloc::GridGeometry region = lattice.AlignedRegion(x0, y0, x1, y1);
  const gridloc::MapRenderStats rs = gridloc::WriteMapPng(
      store, region, args["out"], {{&truth, 0, 0, 255, 2}, {&estimate, 255, 0, 0, 2}}, ro);
  std::printf("rendered %.0f m x %.0f m (%d tiles) of %s to %s\n", region.width * region.resolution,
              region.height * region.resolution, rs.tiles_drawn, args["map"].c_str(),
              args["out"].c_str());
  for (const auto& f : rs.failures)
    std::fprintf(stderr, "gridloc: warning: tile left blank: %s\n", f.c_str());
  return rs.tiles_failed > 0 ? 3 : 0;
}

int RunMap(int argc, char** argv) {
  const std::string sub = argc > 2 ? argv[2] : "";
  if (sub == "build") return RunMapBuild(argc, argv);
  if (sub == "render") return RunMapRender(argc, argv);
  if (sub == "--help" || sub == "-h") {
    std::fputs(kMapBuildUsage, stdout);
    std::fputs("\n", stdout);
    std::fputs(kMapRenderUsage, stdout);
    return 0;
  }
  Fail("map: expected 'build' or 'render' (see gridloc map --help)");
}

const char* kSimulateUsage =
    "usage: gridloc simulate --scenario tiny|small|large --seed N --out DIR [options]\n"
    "\n"
    "Generates a procedural city district and two drives through it (deterministic for a seed):\n"
    "DIR/mapping/ (trusted poses) and DIR/localization/ (recorded 'later': parked cars changed,\n"
    "other traffic, optionally another LiDAR and mounting height), each a dataset in the KITTI\n"
    "layout with rings, wheel odometry, IMU, GPS and ground truth (docs/DATASET_LAYOUT.md).\n"
    "\n"
    "  --scenario S         tiny (~10 s), small (~1 min) or large (>= 10 km) (default small)\n"
    "  --seed N             random seed (default 1)\n"
    "  --out DIR            output folder\n"
    "  --lidar-map L        vlp16 | hdl64e for the mapping run (default vlp16)\n"
    "  --lidar-loc L        vlp16 | hdl64e for the localization run (default vlp16)\n"
    "  --height-map M       mounting height of the mapping run's LiDAR (default 1.8)\n"
    "  --height-loc M       mounting height of the localization run's LiDAR (default 1.8)\n"
    "  --parked-change F    share of parked cars moved, removed or added (default 0.3)\n"
    "  --duration S         seconds of driving instead of the scenario's length\n";

int RunSimulate(int argc, char** argv) {
  auto args = ParseArgs(argc, argv, 2,
                        {"scenario", "seed", "out", "lidar-map", "lidar-loc", "height-map",
                         "height-loc", "parked-change", "duration"});
  if (args.count("help")) {
    std::fputs(kSimulateUsage, stdout);
    return 0;
  }
  if (!args.count("out")) Fail("simulate: --out is required");
  gridloc::SimulatorOptions o;
  if (args.count("scenario")) o.scenario = args["scenario"];
  if (args.count("seed")) {
    const double s = ParseNumber(args["seed"], "--seed");
    if (s < 0 || s > 4294967295.0 || s != std::floor(s))
      Fail("--seed must be an integer in [0, 2^32)");
    o.seed = static_cast<uint32_t>(s);
  }
  if (args.count("lidar-map")) o.mapping_lidar = gridloc::BeamTable::ByName(args["lidar-map"]);
  if (args.count("lidar-loc")) o.localization_lidar = gridloc::BeamTable::ByName(args["lidar-loc"]);
  if (args.count("height-map")) o.mapping_height = ParseNumber(args["height-map"], "--height-map");
  if (args.count("height-loc"))
    o.localization_height = ParseNumber(args["height-loc"], "--height-loc");
  if (args.count("parked-change"))
    o.parked_change_share = ParseNumber(args["parked-change"], "--parked-change");
  if (args.count("duration")) o.duration_s = ParseNumber(args["duration"], "--duration");
  std::string stage;
  const auto progress = [&](const std::string& s, double f) {
    static auto last = std::chrono::steady_clock::now();
    const auto now = std::chrono::steady_clock::now();
    if (s == stage && f < 1.0 && now - last < std::chrono::milliseconds(250)) return;
    last = now;
    if (s != stage && !stage.empty()) std::fprintf(stderr, "\n");
    stage = s;
    std::fprintf(stderr, "\rsimulate: %s %3.0f%%", s.c_str(), 100.0 * f);
  };
  const gridloc::SimulationSummary r = gridloc::Simulate(o, args["out"], progress);
  std::fprintf(stderr, "\n");
  std::printf("district: %.0f m x %.0f m, %d intersections, %d streets (%.1f km)\n",
              r.district_width_m, r.district_height_m, r.intersections, r.street_segments,
              r.street_length_m / 1000.0);
  std::printf("objects:");
  for (const auto& [kind, n] : r.objects) std::printf(" %s %d", kind.c_str(), n);
  std::printf(
      "\nparked cars changed for the localization run: %d removed, %d moved, %d added (%.0f%%)\n",
      r.parked_cars_removed, r.parked_cars_moved, r.parked_cars_added,
      100.0 * r.parked_change_share);
  for (const auto* run : {&r.mapping, &r.localization})
    std::printf(
        "%-12s %s at %.2f m: %d scans, %.1f M points, %.0f m in %.0f s (%.1f km/h), %d turns, "
        "%.0f m without buildings, GPS error mean %.1f m (max %.1f), odometry scale %.4f, "
        "%.0f MB, %.0f s\n",
        run->run.c_str(), run->lidar.c_str(), run->mount_height, run->scans, run->points / 1e6,
        run->route_length_m, run->duration_s, run->cruise_speed_kmh, run->turns,
        run->open_stretch_m, run->gps_error_mean_m, run->gps_error_max_m, run->odometry_scale,
        run->bytes / 1e6, run->seconds);
  std::printf("wrote %s/mapping and %s/localization in %.0f s\n", args["out"].c_str(),
              args["out"].c_str(), r.seconds);
  return 0;
}

struct Frame {
  gridloc::Scan scan;
  Eigen::Isometry3d T_map_sensor;
};

// The generated street's VLP-16 at 1.8 m.
gridloc::WeightingOptions StreetWeighting() {
  gridloc::WeightingOptions wo;
  wo.beams = gridloc::BeamTable::Vlp16();
  wo.mount_height = 1.8f;
  return wo;
}

int RunRasterize(int argc, char** argv) {
  auto args = ParseArgs(argc, argv, 2,
                        {"dataset", "scene", "frames", "out", "resolution", "beams", "height",
                         "extractors", "min-points", "backend", "device"});
  if (args.count("help")) {
    std::fputs(kRasterizeUsage, stdout);
    return 0;
  }
  if (args.count("dataset") == args.count("scene"))
    Fail("rasterize: give exactly one of --dataset or --scene (see --help)");
  std::unique_ptr<gridloc::Dataset> ds;
  if (args.count("dataset")) {
    ds = gridloc::OpenDataset(args["dataset"]);
    if (!ds->has_poses()) Fail("rasterize: " + args["dataset"] + " has no trusted poses");
  } else if (args["scene"] != "street") {
    Fail("rasterize: unknown scene '" + args["scene"] + "' (street)");
  }

  gridloc::WeightingOptions wo = ds ? ds->DefaultWeighting() : StreetWeighting();
  if (args.count("beams")) wo.beams = gridloc::BeamTable::ByName(args["beams"]);
  if (args.count("height"))
    wo.mount_height = static_cast<float>(ParseNumber(args["height"], "--height"));
  if (args.count("extractors")) {
    const std::string e = args["extractors"];
    wo.ring_compression = e.find("ring") != std::string::npos;
    wo.vertical_surfaces = e.find("vertical") != std::string::npos;
    if (!wo.ring_compression && !wo.vertical_surfaces)
      Fail("--extractors must name ring and/or vertical");
  }
  const double resolution =
      args.count("resolution") ? ParseNumber(args["resolution"], "--resolution") : 0.1;
  if (!(resolution >= 0.01 && resolution <= 10.0)) Fail("--resolution must be in [0.01, 10] m");
  gridloc::GridOptions go;
  if (args.count("min-points"))
    go.min_points = static_cast<int>(ParseNumber(args["min-points"], "--min-points"));
  const std::string out = args.count("out") ? args["out"] : "grid.png";

  gridloc::Engine engine(gridloc::EngineOptions{args["backend"], args["device"], ""});
  std::printf("backend: %s (%s)\n", engine.backend_name().c_str(),
              engine.routing_summary().c_str());
  if (!engine.fallback_reason().empty())
    std::printf("  (auto fell back to cpu: %s)\n", engine.fallback_reason().c_str());

  // Frames: the dataset's scans with their trusted poses, or a generated street driven along x.
  std::vector<Frame> frames;
  int first, last;
  ParseFrames(args, &first, &last);
  if (ds) {
    if (last < 0) last = ds->size();
    if (last > ds->size())
      Fail("--frames: the dataset has " + std::to_string(ds->size()) + " scans");
    for (int k = first; k < last; ++k) frames.push_back({ds->ReadScan(k), ds->T_map_sensor(k)});
  } else {
    const gridloc::Scene scene = gridloc::Scene::Street(7);
    gridloc::LidarModel lidar;
    lidar.beams = wo.beams;
    if (last < 0) last = 10;
    for (int k = first; k < last; ++k) {
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.translation() = Eigen::Vector3d(-5.0 + k, -1.5, wo.mount_height);
      frames.push_back({gridloc::SimulateScan(scene, lidar, T, 100 + k), T});
    }
  }

  // One grid covering every pose +- 90 m.
  double minx = 1e300, miny = 1e300, maxx = -1e300, maxy = -1e300;
  for (const auto& f : frames) {
    minx = std::min(minx, f.T_map_sensor.translation().x());
    maxx = std::max(maxx, f.T_map_sensor.translation().x());
    miny = std::min(miny, f.T_map_sensor.translation().y());
    maxy = std::max(maxy, f.T_map_sensor.translation().y());
  }
  const double margin = 90.0;  // HDL-64E returns reach ~80 m
  gridloc::GridGeometry g;
  g.resolution = resolution;
  g.origin_x = minx - margin;
  g.origin_y = miny - margin;
  g.width = static_cast<int>(std::ceil((maxx - minx + 2 * margin) / resolution));
  g.height = static_cast<int>(std::ceil((maxy - miny + 2 * margin) / resolution));
  gridloc::Grid grid(g, go);

  using Clock = std::chrono::steady_clock;
  double weight_ms = 0.0, raster_ms = 0.0;
  int64_t points = 0, weighted = 0, ring = 0, vertical = 0, collisions = 0, outside = 0;
  std::string source;
  for (size_t k = 0; k < frames.size(); ++k) {
    std::fprintf(stderr, "\rscan %zu/%zu", k + 1, frames.size());
    const auto t0 = Clock::now();
    const gridloc::WeightedCloud cloud = engine.WeightPoints(frames[k].scan, wo);
    const auto t1 = Clock::now();
    const gridloc::RasterStats rs = engine.Rasterize(cloud, frames[k].T_map_sensor, &grid);
    const auto t2 = Clock::now();
    weight_ms += std::chrono::duration<double, std::milli>(t1 - t0).count();
    raster_ms += std::chrono::duration<double, std::milli>(t2 - t1).count();
    points += cloud.stats.input_points;
    weighted += cloud.stats.weighted_points;
    ring += cloud.stats.ring_features;
    vertical += cloud.stats.vertical_features;
    collisions += cloud.stats.collisions;
    outside += rs.outside;
    source = gridloc::RingSourceName(cloud.stats.ring_source);
  }
  std::fprintf(stderr, "\n");
  engine.Finalize(&grid);
  gridloc::WriteGridPng(grid, out);

  const double n = static_cast<double>(frames.size());
  std::printf("scans: %zu (%s, beams %s from %s)\n", frames.size(),
              ds ? args["dataset"].c_str() : "generated street", wo.beams.name.c_str(),
              source.c_str());
  std::printf(
      "points: %.0f per scan; weighted %.1f%% (ring compression %.0f, vertical %.0f per scan); "
      "range-image collisions %.1f%%\n",
      points / n, 100.0 * weighted / points, ring / n, vertical / n, 100.0 * collisions / points);
  std::printf(
      "grid: %d x %d cells of %.2f m, %lld occupied (%.1f m^2), total weight %.1f, %lld points "
      "outside\n",
      g.width, g.height, g.resolution, static_cast<long long>(grid.OccupiedCells()),
      grid.OccupiedCells() * g.resolution * g.resolution, grid.TotalWeight(),
      static_cast<long long>(outside));
  std::printf("time per scan: weighting %.2f ms (%s), rasterization %.2f ms (%s)\n",
              weight_ms / n, engine.stage_backend_kind(gridloc::Stage::kWeighting).c_str(),
              raster_ms / n, engine.stage_backend_kind(gridloc::Stage::kRasterization).c_str());
  std::printf("wrote %s\n", out.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h") {
    std::fputs(kUsage, argc < 2 ? stderr : stdout);
    return argc < 2 ? 2 : 0;
  }
  const std::string cmd = argv[1];
  try {
    if (cmd == "devices") return RunDevices(argc, argv);
    if (cmd == "rasterize") return RunRasterize(argc, argv);
    if (cmd == "map") return RunMap(argc, argv);
    if (cmd == "simulate") return RunSimulate(argc, argv);
    if (cmd == "eval") return RunEval(argc, argv);
    if (cmd == "localize") return RunLocalize(argc, argv);
    if (cmd == "odometry") return RunOdometry(argc, argv);
  } catch (const Error& e) {
    std::string msg = e.what();
    if (!e.build_log().empty()) std::fprintf(stderr, "%s\n", e.build_log().c_str());
    const auto nl = msg.find('\n');
    Fail(std::string(gridloc::ErrorCodeName(e.code())) + ": " + msg.substr(0, nl));
  } catch (const std::exception& e) {
    Fail(e.what());
  }
  Fail("unknown command '" + cmd + "' (see gridloc --help)");
}
