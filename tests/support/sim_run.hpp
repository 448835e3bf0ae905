// Simulated runs for the localization tests: a scenario simulated once per process into a
// temporary folder (removed at exit), its mapping run's map, and the localization run's truth.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "gridloc/gridloc.hpp"

namespace gridloc::testing {

struct SimRun {
  std::string dir;  // dir/mapping, dir/localization, dir/map (once mapped)
  SimulationSummary summary;
  std::unique_ptr<Dataset> localization;
  std::vector<Pose2> truth;  // per scan of the localization run
};

// The sensor pose in the plane.
Pose2 PlanarOf(const Eigen::Isometry3d& T);

// Scan k of `ds` at its stamp through `loc`, or with points false the same frame without a point
// (an outage of the matches, as `gridloc localize --outages` feeds it).
FrameResult ProcessFrame(Localizer& loc, const Dataset& ds, int k, bool points);

// Scenario `scenario` with `seed`, simulated on the first call; with_map also builds the mapping
// run's map (CPU backend) into dir/map.
SimRun& SimulatedRun(const std::string& scenario, uint32_t seed, bool with_map);

}  // namespace gridloc::testing
