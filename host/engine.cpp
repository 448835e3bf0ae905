// gridloc::Engine: backend selection and the stage entry points (host preparation, kernel, result).
#include "gridloc/engine.hpp"

#include <cmath>
#include <cstdlib>

#include "gridloc/error.hpp"
#include "gridloc/tiled_map.hpp"
#include "host/backend.hpp"
#include "host/scan_match.hpp"
#include "host/scan_prep.hpp"

namespace gridloc {
namespace {

std::string FromEnv(const std::string& given, const char* var) {
  if (!given.empty()) return given;
  const char* v = std::getenv(var);
  return v ? std::string(v) : std::string();
}

}  // namespace

const char* StageName(Stage stage) {
  switch (stage) {
    case Stage::kWeighting:
      return "weighting";
    case Stage::kRasterization:
      return "rasterization";
    case Stage::kScoring:
      return "scoring";
    case Stage::kCandidateSearch:
      return "candidate search";
    case Stage::kSpectral:
      return "spectral";
  }
  return "?";
}

Routing ParseRouting(const std::string& name) {
  if (name.empty() || name == "auto") return Routing::kAuto;
  if (name == "device") return Routing::kDevice;
  throw Error(ErrorCode::kInvalidArgument, "unknown routing '" + name + "' (auto | device)");
}

Engine::Engine(const EngineOptions& options) {
  const BackendChoice choice = ParseBackendChoice(FromEnv(options.backend, "GRIDLOC_BACKEND"));
  const std::string device = FromEnv(options.device, "GRIDLOC_DEVICE");
  const Routing routing = ParseRouting(FromEnv(options.routing, "GRIDLOC_ROUTING"));
  if (choice == BackendChoice::kCpu) {
    backend_ = internal::MakeCpuBackend();
  } else if (choice == BackendChoice::kOpenCl) {
    backend_ = internal::MakeOpenClBackend(device);
  } else {
    try {
      backend_ = internal::MakeOpenClBackend(device);
    } catch (const Error& e) {
      fallback_reason_ = e.what();
      backend_ = internal::MakeCpuBackend();
    }
  }
  routing_summary_ = "every stage on " + backend_->kind();
  if (routing == Routing::kAuto && backend_->kind() == "opencl" &&
      backend_->device_type() == "CPU") {
    fallback_ = internal::MakeCpuBackend();
    routing_summary_ =
        "every stage on the CPU fallback: the OpenCL device is a CPU, where the C++ twins on "
        "the same cores are as fast or faster end to end (routing auto; --routing device runs them "
        "on it)";
  }
}

// The routing moves every stage alike (Routing::kAuto), so the stage does not decide yet.
internal::Backend& Engine::backend(Stage) const { return fallback_ ? *fallback_ : *backend_; }

std::string Engine::stage_backend_kind(Stage stage) const { return backend(stage).kind(); }

std::vector<KernelTime> Engine::TakeKernelTimes() const {
  std::vector<KernelTime> out = backend_->TakeKernelTimes();
  if (fallback_)
    for (const KernelTime& k : fallback_->TakeKernelTimes())
      internal::AddKernelTime(&out, k.kernel, k.launches, k.ms);
  return out;
}

Engine::~Engine() = default;
Engine::Engine(Engine&&) noexcept = default;
Engine& Engine::operator=(Engine&&) noexcept = default;

std::string Engine::backend_kind() const { return backend_->kind(); }
std::string Engine::backend_name() const { return backend_->name(); }

WeightedCloud Engine::WeightPoints(const Scan& scan, const WeightingOptions& options) const {
  const internal::PreparedScan in = internal::PrepareScan(scan, options);
  internal::DenseWeights dense;
  dense.keep_image = false;
  backend(Stage::kWeighting).WeightPoints(in, &dense);
  return internal::CompactWeights(in, dense);
}

RasterStats Engine::Rasterize(const WeightedCloud& cloud, const Eigen::Isometry3d& T_map_sensor,
                              Grid* grid, const MapGeoreference* lattice) const {
  if (grid == nullptr || grid->cells() == 0)
    throw Error(ErrorCode::kInvalidArgument, "rasterize: no grid given");
  if (grid->values_only())
    throw Error(ErrorCode::kInvalidArgument,
                "rasterize: the grid was read from a values-only map (its accumulators are "
                "stand-ins)");
  if (!T_map_sensor.matrix().allFinite())
    throw Error(ErrorCode::kInvalidArgument, "rasterize: non-finite pose");
  RasterStats stats;
  stats.points = static_cast<int64_t>(cloud.points.size());
  if (cloud.points.empty()) return stats;
  if (cloud.points.size() >= static_cast<size_t>(INT32_MAX))
    throw Error(ErrorCode::kInvalidInput, "rasterize: too many points");

  // WeightedPoint is four packed floats, the kernels' x y z w layout.
  static_assert(sizeof(WeightedPoint) == 4 * sizeof(float),
                "WeightedPoint must be 4 packed floats");
  int64_t positive = 0;
  for (size_t i = 0; i < cloud.points.size(); ++i) {
    const WeightedPoint& q = cloud.points[i];
    if (!std::isfinite(q.x) || !std::isfinite(q.y) || !std::isfinite(q.z) || !std::isfinite(q.w))
      throw Error(ErrorCode::kInvalidInput,
                  "rasterize: non-finite weighted point " + std::to_string(i));
    positive += q.w > 0.0f;
  }
  const float* points4 = reinterpret_cast<const float*>(cloud.points.data());
  if (lattice != nullptr &&
      (lattice->resolution != grid->geometry().resolution || lattice->tile_cells <= 0))
    throw Error(ErrorCode::kInvalidArgument, "rasterize: the grid is not on the map's lattice");
  const GlRasterParams p =
      lattice ? internal::MakeLatticeRasterParams(grid->geometry(), lattice->origin_x,
                                                  lattice->origin_y, lattice->tile_cells,
                                                  T_map_sensor, stats.points)
              : internal::MakeRasterParams(grid->geometry(), T_map_sensor, stats.points);
  const internal::GridWindow window = internal::PointsWindow(p, points4, stats.points);
  stats.outside = window.empty()
                      ? positive
                      : backend(Stage::kRasterization).RasterizePoints(p, points4, window, grid);
  stats.rasterized = positive - stats.outside;
  return stats;
}

void Engine::Finalize(Grid* grid) const {
  if (grid == nullptr || grid->cells() == 0)
    throw Error(ErrorCode::kInvalidArgument, "finalize: no grid given");
  if (grid->values_only())
    throw Error(ErrorCode::kInvalidArgument,
                "finalize: the grid was read from a values-only map; its values cannot be "
                "recomputed (its accumulators are stand-ins)");
  backend(Stage::kRasterization).FinalizeGrid(internal::MakeFinalizeParams(*grid), grid);
}

ScanMatchResult Engine::ScoreCandidates(const WeightedCloud& cloud, const LikelihoodField& field,
                                        const Pose2& prediction, const SearchParameters& search,
                                        const MotionPrior& prior) const {
  if (!(prior.sigma_xy > 0.0) || !(prior.sigma_yaw > 0.0))
    throw Error(ErrorCode::kInvalidArgument, "score candidates: prior sigmas must be > 0");
  const internal::PreparedMatch in = internal::PrepareMatch(cloud, field, prediction, search);
  internal::CandidateScores out;
  backend(Stage::kScoring).ScoreCandidates(in, field, &out);
  return internal::SummarizeMatch(in, out.scores, field, prediction, search, prior);
}

ScanMatchResult Engine::SearchCandidates(const WeightedCloud& cloud,
                                         const LikelihoodPyramid& pyramid, const Pose2& prediction,
                                         const SearchParameters& search, const MotionPrior& prior,
                                         const WindowSearchOptions& options) const {
  if (!(prior.sigma_xy > 0.0) || !(prior.sigma_yaw > 0.0))
    throw Error(ErrorCode::kInvalidArgument, "search candidates: prior sigmas must be > 0");
  if (pyramid.levels.empty() ||
      static_cast<int64_t>(pyramid.levels[0].value.size()) != pyramid.geometry.cells())
    throw Error(ErrorCode::kInvalidArgument, "search candidates: empty pyramid");
  const internal::PreparedMatch in =
      internal::PrepareMatch(cloud, pyramid.geometry, prediction, search);
  return internal::SearchMatch(backend(Stage::kCandidateSearch), in, pyramid, prediction, search,
                               prior, options);
}

}  // namespace gridloc
