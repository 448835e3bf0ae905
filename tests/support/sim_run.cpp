// Simulated runs for the localization tests (tests/support/sim_run.hpp).
#include "tests/support/sim_run.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <map>

namespace gridloc::testing {
namespace {

namespace fs = std::filesystem;

std::vector<std::string>& Dirs() {
  static std::vector<std::string> dirs;
  return dirs;
}

}  // namespace

Pose2 PlanarOf(const Eigen::Isometry3d& T) {
  const Eigen::Matrix3d R = T.rotation();
  return Pose2{T.translation().x(), T.translation().y(), std::atan2(R(1, 0), R(0, 0))};
}

FrameResult ProcessFrame(Localizer& loc, const Dataset& ds, int k, bool points) {
  if (!points) {
    WeightedScan empty;
    empty.stamp = ds.stamp(k);
    return loc.Process(empty);
  }
  Scan scan = ds.ReadScan(k);
  scan.stamp = ds.stamp(k);
  return loc.Process(scan);
}

SimRun& SimulatedRun(const std::string& scenario, uint32_t seed, bool with_map) {
  static std::map<std::string, std::unique_ptr<SimRun>> runs;
  static std::map<std::string, bool> mapped;
  const std::string key = scenario + "_" + std::to_string(seed);
  std::unique_ptr<SimRun>& run = runs[key];
  if (!run) {
    run = std::make_unique<SimRun>();
    run->dir = ::testing::TempDir() + "gridloc_sim_" + key + "_" + std::to_string(getpid());
    fs::remove_all(run->dir);
    if (Dirs().empty())
      std::atexit([] {
        for (const std::string& d : Dirs()) {
          std::error_code ec;
          fs::remove_all(d, ec);
        }
      });
    Dirs().push_back(run->dir);
    SimulatorOptions options;
    options.scenario = scenario;
    options.seed = seed;
    run->summary = Simulate(options, run->dir);
    run->localization = OpenDataset(run->dir + "/localization");
    for (int k = 0; k < run->localization->size(); ++k)
      run->truth.push_back(PlanarOf(run->localization->T_map_sensor(k)));
  }
  if (with_map && !mapped[key]) {
    const auto mapping = OpenDataset(run->dir + "/mapping");
    const Engine engine(EngineOptions{"cpu", "", ""});
    const TiledMap map = BuildMap(engine, *mapping, mapping->DefaultWeighting(), MapGeoreference{},
                                  GridOptions{}, 0, -1);
    MapStore::Write(map, run->dir + "/map");
    mapped[key] = true;
  }
  return *run;
}

}  // namespace gridloc::testing
