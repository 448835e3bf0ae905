// gridloc::Engine: the entry point that runs the processing stages on the chosen backend
// (OpenCL device or the CPU fallback), chosen at run time.
#pragma once

#include <Eigen/Geometry>
#include <memory>
#include <string>
#include <vector>

#include "gridloc/grid.hpp"
#include "gridloc/likelihood.hpp"
#include "gridloc/scan_match.hpp"
#include "gridloc/types.hpp"
#include "gridloc/weighting.hpp"

namespace gridloc {

enum class BackendChoice { kAuto, kOpenCl, kCpu };
// "auto" | "opencl" | "cpu"; throws Error(kInvalidArgument) otherwise.
BackendChoice ParseBackendChoice(const std::string& name);
const char* BackendChoiceName(BackendChoice choice);

// Where the engine runs each stage (the scheduler's routing; DESIGN.md "Scheduler").
enum class Stage { kWeighting, kRasterization, kScoring, kCandidateSearch, kSpectral };
const char* StageName(Stage stage);  // "weighting", "rasterization", ...

enum class Routing {
  // Every stage on the chosen backend's device.
  kDevice,
  // Every stage on the OpenCL device, except on a device of CPU type (PoCL): there the C++
  // twins on the same cores measured faster at every stage of the frame (bench/RESULTS.md:
  // no launch and queue overhead, OpenMP over the same cores), so every stage runs on them.
  kAuto,
};
// "auto" | "device"; throws Error(kInvalidArgument) otherwise.
Routing ParseRouting(const std::string& name);

struct EngineOptions {
  // Empty strings defer to the environment: GRIDLOC_BACKEND (auto|opencl|cpu, default auto),
  // GRIDLOC_DEVICE (an index "P:D" or a case-insensitive substring of the platform/device name)
  // and GRIDLOC_ROUTING (auto|device, default auto).
  std::string backend;
  std::string device;
  std::string routing;
};

// One OpenCL device as `gridloc devices` lists it.
struct DeviceInfo {
  int platform_index = 0;
  int device_index = 0;
  std::string platform;
  std::string name;
  std::string type;        // "GPU", "CPU", "accelerator"
  std::string version;     // OpenCL version string
  bool usable = false;     // has what the kernels need (64-bit integer atomics)
  std::string why_not;     // when not usable
  bool auto_pick = false;  // the device `auto` would use
};
// Every OpenCL platform and device found (empty without OpenCL). Never throws.
std::vector<DeviceInfo> ListDevices(std::string* error = nullptr);
bool BuiltWithOpenCl();

struct MapGeoreference;
namespace internal {
class Backend;
}

class Engine {
 public:
  // Throws Error(kUnavailable) when an explicitly requested backend or device cannot be used;
  // `auto` falls back to the CPU and fallback_reason() says why.
  explicit Engine(const EngineOptions& options = {});
  ~Engine();
  Engine(Engine&&) noexcept;
  Engine& operator=(Engine&&) noexcept;

  // "opencl" or "cpu": the chosen backend (Engine::backend()).
  std::string backend_kind() const;
  // Human-readable backend, e.g. "opencl: Portable Computing Language / pthread-...".
  std::string backend_name() const;
  // Why `auto` did not pick OpenCL (empty when it did or when CPU was asked for).
  const std::string& fallback_reason() const { return fallback_reason_; }

  // Guo §III-A / Rohde §III-A: weights the points of a scan (sensor frame). Throws Error on
  // invalid input (non-finite points unless skipped, empty scan, ring numbers outside the table).
  WeightedCloud WeightPoints(const Scan& scan, const WeightingOptions& options) const;

  // Guo Algorithm 1: accumulates the points, transformed by T_map_sensor, into the grid. When
  // the grid is a tile of a map on the lattice `lattice`, the cells are computed on that lattice,
  // so that each point lands in exactly one of the map's tiles, in the cell it takes in any other
  // grid on the same lattice (a larger untiled grid gives the same bytes).
  RasterStats Rasterize(const WeightedCloud& cloud, const Eigen::Isometry3d& T_map_sensor,
                        Grid* grid, const MapGeoreference* lattice = nullptr) const;
  // Computes every cell value M from the accumulators. Rasterize and Finalize throw
  // Error(kInvalidArgument) for a values-only grid (Grid::values_only()).
  void Finalize(Grid* grid) const;

  // Guo §IV-B eqs. (9)-(10): scores every candidate pose of `search` around `prediction`
  // (T_map_sensor in the plane; cloud in the sensor frame, z ignored) by sum w L / sum w, on the
  // backend (points rotated once per heading, integer gathers, exact integer scores), then
  // multiplies in the motion prior and summarizes the surface on the host. Both backends return
  // the same best index. Throws Error for an empty cloud (no positive weight), non-finite
  // points or prediction, zero or negative steps, NaN or non-positive prior sigmas.
  ScanMatchResult ScoreCandidates(const WeightedCloud& cloud, const LikelihoodField& field,
                                  const Pose2& prediction, const SearchParameters& search,
                                  const MotionPrior& prior = {}) const;

  // The same window searched by branch and bound (Hess et al. 2016) over `pyramid`, the max
  // pyramid of the field (MakeLikelihoodPyramid, depth >= 1; kept with the field so it is built
  // once per submap): the same best candidate and posterior as ScoreCandidates, the second
  // distinct peak down to options.second_floor of the best, the same refinement and covariance;
  // it scores a fraction of the candidates (nodes_scored), at most options.max_nodes
  // (budget_exceeded, best_index -1, beyond). Runs on Stage::kCandidateSearch's backend. Also
  // throws Error(kInvalidArgument) for a linear step other than one cell.
  ScanMatchResult SearchCandidates(const WeightedCloud& cloud, const LikelihoodPyramid& pyramid,
                                   const Pose2& prediction, const SearchParameters& search,
                                   const MotionPrior& prior = {},
                                   const WindowSearchOptions& options = {}) const;

  // The chosen backend, and the one that runs `stage` (the chosen one or the CPU fallback).
  internal::Backend& backend() const { return *backend_; }
  internal::Backend& backend(Stage stage) const;
  // "opencl" or "cpu" for the stage; and one line saying where each stage runs and why.
  std::string stage_backend_kind(Stage stage) const;
  const std::string& routing_summary() const { return routing_summary_; }
  // Per kernel, what ran on either backend since the last call (waits for queued work).
  std::vector<KernelTime> TakeKernelTimes() const;

 private:
  std::unique_ptr<internal::Backend> backend_;
  std::unique_ptr<internal::Backend> fallback_;  // the CPU twins when routed, or null
  std::string fallback_reason_;
  std::string routing_summary_;
};

}  // namespace gridloc
