// gridloc::Engine: backend selection and the stage entry points (host preparation, kernel, result).
#include "gridloc/engine.hpp"

#include <cstdlib>

#include "gridloc/error.hpp"
#include "host/backend.hpp"
#include "host/scan_prep.hpp"

namespace gridloc {
namespace {

std::string FromEnv(const std::string& given, const char* var) {
  if (!given.empty()) return given;
  const char* v = std::getenv(var);
  return v ? std::string(v) : std::string();
}

}  // namespace

Engine::Engine(const EngineOptions& options) {
  const BackendChoice choice = ParseBackendChoice(FromEnv(options.backend, "GRIDLOC_BACKEND"));
  const std::string device = FromEnv(options.device, "GRIDLOC_DEVICE");
  if (choice == BackendChoice::kCpu) {
    backend_ = internal::MakeCpuBackend();
    return;
  }
  if (choice == BackendChoice::kOpenCl) {
    backend_ = internal::MakeOpenClBackend(device);
    return;
  }
  try {
    backend_ = internal::MakeOpenClBackend(device);
  } catch (const Error& e) {
    fallback_reason_ = e.what();
    backend_ = internal::MakeCpuBackend();
  }
}

Engine::~Engine() = default;
Engine::Engine(Engine&&) noexcept = default;
Engine& Engine::operator=(Engine&&) noexcept = default;

std::string Engine::backend_kind() const { return backend_->kind(); }
std::string Engine::backend_name() const { return backend_->name(); }

WeightedCloud Engine::WeightPoints(const Scan& scan, const WeightingOptions& options) const {
  const internal::PreparedScan in = internal::PrepareScan(scan, options);
  internal::DenseWeights dense;
  backend_->WeightPoints(in, &dense);
  return internal::CompactWeights(in, dense);
}

RasterStats Engine::Rasterize(const WeightedCloud& cloud, const Eigen::Isometry3d& T_map_sensor,
                              Grid* grid) const {
  if (grid == nullptr || grid->cells() == 0)
    throw Error(ErrorCode::kInvalidArgument, "rasterize: no grid given");
  if (!T_map_sensor.matrix().allFinite())
    throw Error(ErrorCode::kInvalidArgument, "rasterize: non-finite pose");
  RasterStats stats;
  stats.points = static_cast<int64_t>(cloud.points.size());
  if (cloud.points.empty()) return stats;
  if (cloud.points.size() >= static_cast<size_t>(INT32_MAX))
    throw Error(ErrorCode::kInvalidInput, "rasterize: too many points");

  // T_grid_sensor: the map-frame pose shifted to the grid's origin in double precision, so the
  // kernel's float arithmetic works in small grid-local numbers however far the map origin is.
  const GridGeometry& g = grid->geometry();
  Eigen::Isometry3d T_grid_sensor = T_map_sensor;
  T_grid_sensor.translation() -= Eigen::Vector3d(g.origin_x, g.origin_y, 0.0);
  GlRasterParams p{};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) p.t[4 * r + c] = static_cast<float>(T_grid_sensor.matrix()(r, c));
  p.inv_resolution = static_cast<float>(1.0 / g.resolution);
  p.width = g.width;
  p.height = g.height;
  p.num_points = static_cast<gl_int>(cloud.points.size());

  std::vector<float> points(4 * cloud.points.size());
  for (size_t i = 0; i < cloud.points.size(); ++i) {
    const WeightedPoint& q = cloud.points[i];
    if (!std::isfinite(q.x) || !std::isfinite(q.y) || !std::isfinite(q.z) || !std::isfinite(q.w))
      throw Error(ErrorCode::kInvalidInput, "rasterize: non-finite weighted point " + std::to_string(i));
    points[4 * i] = q.x;
    points[4 * i + 1] = q.y;
    points[4 * i + 2] = q.z;
    points[4 * i + 3] = q.w;
  }
  int64_t positive = 0;
  for (const auto& q : cloud.points) positive += q.w > 0.0f;
  stats.outside = backend_->RasterizePoints(p, points, grid);
  stats.rasterized = positive - stats.outside;
  return stats;
}

void Engine::Finalize(Grid* grid) const {
  if (grid == nullptr || grid->cells() == 0) throw Error(ErrorCode::kInvalidArgument, "finalize: no grid given");
  const GridOptions& o = grid->options();
  GlFinalizeParams p{};
  p.gap_per_m = static_cast<gl_long>(std::llround(Grid::kWeightScale / o.gap_unit));
  p.knee = std::max<gl_long>(1, static_cast<gl_long>(std::llround(o.knee * Grid::kWeightScale)));
  p.min_points = o.min_points;
  p.num_cells = static_cast<gl_int>(grid->cells());
  backend_->FinalizeGrid(p, grid);
}

}  // namespace gridloc
