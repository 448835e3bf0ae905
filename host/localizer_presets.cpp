// LocalizerOptions per dataset kind (see gridloc/localizer_presets.hpp for the measurements).
#include "gridloc/localizer_presets.hpp"

namespace gridloc {

LocalizerOptions LocalizerOptionsFor(const Dataset& dataset) {
  LocalizerOptions options;
  if (dataset.kind() == "carmen") {
    options.min_measurement = kPlanarLaserMinMeasurement;
    options.init.min_points = kPlanarLaserMinInitPoints;
    options.init.max_peak_ratio = kPlanarLaserMaxPeakRatio;
    options.init_confirmations = kPlanarLaserConfirmations;
  }
  return options;
}

}  // namespace gridloc
