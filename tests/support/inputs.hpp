// Test and benchmark inputs, one descriptor for both (like CLBlast's shared test/bench setup):
// real KITTI scans from ../shared/data, generated VLP-16 street scans, seeded random scans, and
// the backends to run them on.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "gridloc/gridloc.hpp"
#include "host/backend.hpp"

namespace gridloc::testing {

// ../shared/data (or $GRIDLOC_DATA_DIR).
std::string DataDir();
// The KITTI sequences present in DataDir()/kitti ("00", "02", ...).
std::vector<std::string> KittiSequences();
std::string KittiDir(const std::string& seq);
// Scan k of a KITTI sequence; throws Error when the data is missing.
Scan KittiScan(const std::string& seq, int k);
// HDL-64E at 1.73 m, both extractors.
WeightingOptions KittiOptions();

// The sensor pose used for generated street scans: on the road at (x, y), sensor at 1.8 m.
Eigen::Isometry3d StreetPose(double x, double y = -1.5, double height = 1.8);
// A VLP-16 sweep (16 beams x 1875 firings, about 30 000 points) of Scene::Street(seed).
Scan Vlp16StreetScan(uint32_t seed, double x = 0.0);
WeightingOptions Vlp16Options(double height = 1.8);
// The 0.1 m map of `scene` from VLP-16 sweeps at StreetPose(x) every 4 m over [x0, x1] (sweep
// seeds seed, seed + 1, ...), covering 40 m beyond the ends; finalized.
Grid StreetMap(const Engine& engine, const Scene& scene, uint32_t seed, double x0 = -24.0,
               double x1 = 24.0);

// `n` random points around the sensor with random ring numbers of `beams`, some duplicates in
// one range-image cell, and a few out of range: for parity on unstructured input.
Scan RandomScan(uint32_t seed, int n, const BeamTable& beams);

// `n` weighted points uniform in [-extent, extent]^2 (z in [-2, 5] m, w in [0.01, 3]).
WeightedCloud RandomWeightedCloud(uint32_t seed, int n, float extent);
// The likelihood field of a grid centred at (cx, 0), half_m each side, with about one cell in 19
// set to a random M in [1, 255] (the rest 0).
LikelihoodField RandomField(uint32_t seed, double cx, double half_m, double resolution);
// A planar pose: yaw about z at (x, y, z).
Eigen::Isometry3d PlanarPose(double x, double y, double yaw, double z);
// Distance in the plane from q to the polyline `path`.
double DistanceToPath(const std::vector<Eigen::Vector2d>& path, const Eigen::Vector2d& q);
// The code of the gridloc::Error that f throws; a test failure when it throws none.
ErrorCode ErrorCodeOf(const std::function<void()>& f);

// Backend kinds available here: "cpu", plus "opencl" when a usable device exists.
// With GRIDLOC_REQUIRE_OPENCL=1 (CI) a missing OpenCL device is an error, not a skip.
std::vector<std::string> BackendKinds();
bool OpenClRequired();
std::unique_ptr<internal::Backend> MakeBackend(const std::string& kind);
Engine MakeEngine(const std::string& kind);

}  // namespace gridloc::testing
