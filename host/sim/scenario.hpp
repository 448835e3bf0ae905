// Internal view of Simulate()'s scenarios: the district size and driving length of each, and
// the city it builds, so tests can pick surfaces of the very district they simulated.
#pragma once

#include <limits>

#include "gridloc/simulator.hpp"
#include "host/sim/city.hpp"

namespace gridloc::sim {

struct ScenarioSpec {
  double width = 1200.0, height = 1200.0;  // m, the street network
  // Each run ends after `duration` seconds or `distance` metres of driving, whichever first.
  double duration = std::numeric_limits<double>::infinity();
  double distance = std::numeric_limits<double>::infinity();
};

// Checks `options` and returns its scenario. Throws Error(kInvalidArgument) for bad options.
ScenarioSpec CheckOptions(const SimulatorOptions& options);

// The district Simulate(options, ...) builds (before the parked cars change).
City BuildScenarioCity(const SimulatorOptions& options);

}  // namespace gridloc::sim
