// gridloc_bench: Google Benchmark timings of each kernel stage on the OpenCL backend and the CPU
// fallback, named BM_<Stage>/<impl>/<size> with items_per_second (DESIGN.md "Command-line
// contract"), plus the public Engine path end to end, and phase correlation next to
// cv::phaseCorrelate. Inputs are the shared test descriptors (tests/support): KITTI sequence 00
// scan 0 and a generated VLP-16 street sweep.
//
//   POCL_CACHE_DIR=/tmp/pocl-cache gridloc_bench --benchmark_repetitions=3
//       --benchmark_report_aggregates_only=true [--benchmark_format=json]
//
// Everything but the timed call is done once, outside the loop: reading and preparing the scan,
// building the kernels (backend construction), and one warm-up call per benchmark so that
// grow-only device buffers are allocated before timing starts.
#include <benchmark/benchmark.h>
#include <fftw3.h>
#include <omp.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <exception>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "gridloc/gridloc.hpp"
#include "host/backend.hpp"
#ifdef GRIDLOC_HAVE_MRPT
#include <mrpt/maps/COccupancyGridMap2D.h>
#include <mrpt/maps/CSimplePointsMap.h>
#include <mrpt/math/TPose2D.h>
#include <mrpt/poses/CPose2D.h>
#include <mrpt/poses/CPosePDF.h>
#include <mrpt/slam/CICP.h>
#endif
#include "fallback-cpu/cpu_kernels.hpp"
#include "host/scan_match.hpp"
#include "host/scan_prep.hpp"
#include "tests/support/inputs.hpp"
#include "tests/support/sim_run.hpp"

namespace {

using gridloc::Engine;
using gridloc::Grid;
using gridloc::GridGeometry;
using gridloc::Scan;
using gridloc::WeightingOptions;
using gridloc::internal::Backend;
using gridloc::internal::DenseWeights;
using gridloc::internal::PreparedScan;

// One scan and everything derived from it once, shared by the benchmarks of that size.
struct ScanInput {
  std::string size;  // "kitti" | "vlp16"
  Scan scan;
  WeightingOptions options;
  Eigen::Isometry3d T_map_sensor = Eigen::Isometry3d::Identity();
  PreparedScan prepared;
  std::vector<float>
      weighted4;          // the weighted points, x y z w each (as Engine::Rasterize passes them)
  GridGeometry geometry;  // 0.1 m cells around the sensor
};

std::shared_ptr<ScanInput> MakeInput(std::string size, Scan scan, WeightingOptions options,
                                     const Eigen::Isometry3d& T_map_sensor, double half_extent,
                                     Backend& cpu) {
  auto in = std::make_shared<ScanInput>();
  in->size = std::move(size);
  in->scan = std::move(scan);
  in->options = std::move(options);
  in->T_map_sensor = T_map_sensor;
  in->prepared = gridloc::internal::PrepareScan(in->scan, in->options);
  DenseWeights dense;
  cpu.WeightPoints(in->prepared, &dense);
  const gridloc::WeightedCloud cloud = gridloc::internal::CompactWeights(in->prepared, dense);
  in->weighted4.reserve(4 * cloud.points.size());
  for (const gridloc::WeightedPoint& q : cloud.points)
    in->weighted4.insert(in->weighted4.end(), {q.x, q.y, q.z, q.w});
  const Eigen::Vector3d c = T_map_sensor.translation();
  in->geometry = GridGeometry::Centered(c.x(), c.y(), half_extent, 0.1);
  return in;
}

int64_t NumWeighted(const ScanInput& in) { return static_cast<int64_t>(in.weighted4.size() / 4); }

void BM_WeightPoints(benchmark::State& state, std::shared_ptr<Backend> backend,
                     std::shared_ptr<ScanInput> in) {
  try {
    DenseWeights dense;
    backend->WeightPoints(in->prepared, &dense);  // warm-up
    for (auto _ : state) {
      backend->WeightPoints(in->prepared, &dense);
      benchmark::DoNotOptimize(dense.flags.data());
      benchmark::ClobberMemory();
    }
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  const auto points = static_cast<int64_t>(in->scan.points.size());
  state.SetItemsProcessed(state.iterations() * points);
  state.counters["points"] = static_cast<double>(points);
}

void BM_Rasterize(benchmark::State& state, std::shared_ptr<Backend> backend,
                  std::shared_ptr<ScanInput> in) {
  try {
    Grid grid(in->geometry);
    const GlRasterParams params =
        gridloc::internal::MakeRasterParams(in->geometry, in->T_map_sensor, NumWeighted(*in));
    const gridloc::internal::GridWindow window =
        gridloc::internal::PointsWindow(params, in->weighted4.data(), NumWeighted(*in));
    backend->RasterizePoints(params, in->weighted4.data(), window,
                             &grid);  // warm-up; the counts keep growing
    for (auto _ : state) {
      benchmark::DoNotOptimize(
          backend->RasterizePoints(params, in->weighted4.data(), window, &grid));
      benchmark::ClobberMemory();
    }
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  state.SetItemsProcessed(state.iterations() * NumWeighted(*in));
  state.counters["points"] = static_cast<double>(NumWeighted(*in));
  state.counters["cells"] = static_cast<double>(in->geometry.cells());
}

void BM_FinalizeGrid(benchmark::State& state, std::shared_ptr<Backend> backend,
                     std::shared_ptr<const Grid> filled) {
  try {
    Grid grid = *filled;
    const GlFinalizeParams params = gridloc::internal::MakeFinalizeParams(grid);
    backend->FinalizeGrid(params, &grid);  // warm-up
    for (auto _ : state) {
      backend->FinalizeGrid(params, &grid);
      benchmark::DoNotOptimize(grid.value().data());
      benchmark::ClobberMemory();
    }
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  state.SetItemsProcessed(state.iterations() * filled->cells());
  state.counters["cells"] = static_cast<double>(filled->cells());
}

void BM_WeightAndRasterize(benchmark::State& state, std::shared_ptr<Engine> engine,
                           std::shared_ptr<ScanInput> in) {
  int64_t weighted = 0;
  try {
    Grid grid(in->geometry);
    engine->Rasterize(engine->WeightPoints(in->scan, in->options), in->T_map_sensor,
                      &grid);  // warm-up
    for (auto _ : state) {
      const gridloc::WeightedCloud cloud = engine->WeightPoints(in->scan, in->options);
      const gridloc::RasterStats stats = engine->Rasterize(cloud, in->T_map_sensor, &grid);
      benchmark::DoNotOptimize(stats);
      weighted = stats.points;
    }
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  const auto points = static_cast<int64_t>(in->scan.points.size());
  state.SetItemsProcessed(state.iterations() * points);
  state.counters["points"] = static_cast<double>(points);
  state.counters["weighted"] = static_cast<double>(weighted);
}

// Candidate scoring (Guo §IV-B): one sweep against the likelihood field of a map of its street,
// window +-1.5 m x +-1.5 m x +-3 deg at 0.1 m and 0.25 deg (31 x 31 x 25 candidates). Timed: both
// kernels (rotation per heading, integer gather per candidate) with their transfers.
// items = point-candidate evaluations.
struct MatchInput {
  gridloc::LikelihoodField field;
  gridloc::internal::PreparedMatch prepared;
};

// latency_median_ms and latency_p99_ms of a run's calls (or frames), in milliseconds.
void LatencyCounters(benchmark::State& state, std::vector<double> ms) {
  if (ms.empty()) return;
  std::sort(ms.begin(), ms.end());
  state.counters["latency_median_ms"] = ms[ms.size() / 2];
  state.counters["latency_p99_ms"] = ms[std::min(ms.size() - 1, ms.size() * 99 / 100)];
}

// Every call is timed on its own as well: the spread of identical calls (same inputs, same
// work) is what the machine adds to a frame's latency.
void BM_ScoreCandidates(benchmark::State& state, std::shared_ptr<Backend> backend,
                        std::shared_ptr<const MatchInput> in) {
  std::vector<double> ms;
  try {
    gridloc::internal::CandidateScores out;
    backend->ScoreCandidates(in->prepared, in->field, &out);  // warm-up
    for (auto _ : state) {
      const auto t0 = std::chrono::steady_clock::now();
      backend->ScoreCandidates(in->prepared, in->field, &out);
      benchmark::DoNotOptimize(out.scores.data());
      benchmark::ClobberMemory();
      ms.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    }
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  LatencyCounters(state, std::move(ms));
  const int64_t evals =
      static_cast<int64_t>(in->prepared.params.num_points) * in->prepared.params.num_candidates;
  state.SetItemsProcessed(state.iterations() * evals);
  state.counters["points"] = static_cast<double>(in->prepared.params.num_points);
  state.counters["candidates"] = static_cast<double>(in->prepared.params.num_candidates);
}

#ifdef GRIDLOC_HAVE_MRPT
// MRPT (the toolkit Guo's implementation used) on the same job as BM_ScoreCandidates: the
// likelihood of the same weighted points (x, y; every point, LF_decimation 1) at candidate poses
// against the same map, through COccupancyGridMap2D::computeLikelihoodField_Thrun (its
// likelihood-field model with the per-cell cache on, warm). Occupied cells are the map's cells
// with M > 0. The candidates are the 31 x 31 offsets of the window at one heading (MRPT scores
// one pose per call); items = point-candidate evaluations, as for ours.
struct MrptLikelihoodInput {
  mrpt::maps::COccupancyGridMap2D grid;
  mrpt::maps::CSimplePointsMap points;
  std::vector<mrpt::poses::CPose2D> candidates;
};

std::shared_ptr<MrptLikelihoodInput> MakeMrptLikelihood(const Grid& map,
                                                        const gridloc::WeightedCloud& cloud,
                                                        const gridloc::Pose2& prediction,
                                                        int window_cells) {
  auto in = std::make_shared<MrptLikelihoodInput>();
  const GridGeometry& g = map.geometry();
  in->grid.setSize(
      static_cast<float>(g.origin_x), static_cast<float>(g.origin_x + g.width * g.resolution),
      static_cast<float>(g.origin_y), static_cast<float>(g.origin_y + g.height * g.resolution),
      static_cast<float>(g.resolution), 1.0f);
  for (int y = 0; y < g.height; ++y)
    for (int x = 0; x < g.width; ++x)
      if (map.value()[static_cast<size_t>(y) * g.width + x] > 0) in->grid.setCell(x, y, 0.0f);
  in->grid.likelihoodOptions.likelihoodMethod =
      mrpt::maps::COccupancyGridMap2D::lmLikelihoodField_Thrun;
  in->grid.likelihoodOptions.LF_decimation = 1;
  for (const gridloc::WeightedPoint& q : cloud.points) in->points.insertPoint(q.x, q.y, 0.0f);
  for (int jy = -window_cells; jy <= window_cells; ++jy)
    for (int jx = -window_cells; jx <= window_cells; ++jx)
      in->candidates.emplace_back(prediction.x + jx * g.resolution,
                                  prediction.y + jy * g.resolution, prediction.yaw);
  return in;
}

void BM_ScoreCandidatesMrpt(benchmark::State& state, std::shared_ptr<MrptLikelihoodInput> in) {
  double best = -1e300;
  size_t best_k = 0;
  for (size_t k = 0; k < in->candidates.size(); ++k) {  // warm-up: fills MRPT's cell cache
    const double l = in->grid.computeLikelihoodField_Thrun(&in->points, &in->candidates[k]);
    if (l > best) best = l, best_k = k;
  }
  for (auto _ : state)
    for (const mrpt::poses::CPose2D& c : in->candidates)
      benchmark::DoNotOptimize(in->grid.computeLikelihoodField_Thrun(&in->points, &c));
  const int64_t evals = static_cast<int64_t>(in->points.size()) * in->candidates.size();
  state.SetItemsProcessed(state.iterations() * evals);
  state.counters["points"] = static_cast<double>(in->points.size());
  state.counters["candidates"] = static_cast<double>(in->candidates.size());
  state.counters["best_x"] = in->candidates[best_k].x();
  state.counters["best_y"] = in->candidates[best_k].y();
}
#endif

// Scan-to-scan registration of one scan against itself moved by (dx, dy, dyaw): ours images both
// clouds (0.1 m, 512^2) and runs FmtRegister with no prior; MRPT's CICP (classic point-to-point
// ICP, its defaults) aligns the two point maps from the identity. items = registrations;
// counters: the translation and rotation error against the true motion.
struct ScanPair {
  gridloc::WeightedCloud reference, moving;  // moving = reference in the moved sensor frame
  gridloc::Pose2 motion;                     // the moving frame in the reference frame
};

void BM_ScanRegister(benchmark::State& state, std::shared_ptr<Engine> engine,
                     std::shared_ptr<const ScanPair> in) {
  GridGeometry g;
  g.resolution = 0.1;
  g.width = g.height = 512;
  g.origin_x = g.origin_y = -(256 + 0.5) * g.resolution;
  gridloc::Pose2 got;
  try {
    for (auto _ : state) {
      const gridloc::Image a = gridloc::ImageFromCloud(in->reference, {0.0, 0.0, 0.0}, g);
      const gridloc::Image b = gridloc::ImageFromCloud(in->moving, {0.0, 0.0, 0.0}, g);
      const gridloc::Registration r = gridloc::FmtRegister(*engine, a, b);
      got = gridloc::PoseFromRegistration(r, {0.0, 0.0, 0.0}, g);  // read after the loop
    }
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["error_m"] = std::hypot(got.x - in->motion.x, got.y - in->motion.y);
  state.counters["error_deg"] =
      std::fabs(gridloc::WrapAngle(got.yaw - in->motion.yaw)) * 180 / M_PI;
}

#ifdef GRIDLOC_HAVE_MRPT
void BM_ScanRegisterMrpt(benchmark::State& state, std::shared_ptr<const ScanPair> in) {
  mrpt::maps::CSimplePointsMap a, b;
  for (const gridloc::WeightedPoint& q : in->reference.points) a.insertPoint(q.x, q.y, 0.0f);
  for (const gridloc::WeightedPoint& q : in->moving.points) b.insertPoint(q.x, q.y, 0.0f);
  mrpt::slam::CICP icp;
  double x = 0, y = 0, phi = 0;
  for (auto _ : state) {
    const mrpt::poses::CPosePDF::Ptr pdf = icp.Align(&a, &b, mrpt::poses::CPose2D(0, 0, 0));
    mrpt::poses::CPose2D got;
    pdf->getMean(got);
    const mrpt::math::TPose2D t = got.asTPose();
    x = t.x, y = t.y, phi = t.phi;  // read after the loop (no DoNotOptimize: Google Benchmark
                                    // 1.7's "+m,r" constraint corrupts a double under GCC)
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["error_m"] = std::hypot(x - in->motion.x, y - in->motion.y);
  state.counters["error_deg"] = std::fabs(gridloc::WrapAngle(phi - in->motion.yaw)) * 180 / M_PI;
}
#endif

// End to end: the whole tiny simulated run (101 VLP-16 scans, 30 % of the parked cars changed
// since mapping) tracked by a Localizer from its first true pose, scans read into memory
// beforehand; items = frames; counters: latency median / p99 (ms, FrameResult::total_ms) and the
// median translation error (m). The large scenario's figures come from `gridloc localize`
// (bench/RESULTS.md).
struct TinyRun {
  std::string map_dir;
  std::unique_ptr<gridloc::Dataset> dataset;
  std::vector<Scan> scans;
  std::vector<gridloc::Pose2> truth;
};

void BM_Localize(benchmark::State& state, std::shared_ptr<Engine> engine,
                 std::shared_ptr<const TinyRun> run, gridloc::LocalizerMethod method) {
  std::vector<double> ms, err;
  try {
    gridloc::MapManager maps(gridloc::MapStore::Open(run->map_dir));
    gridloc::LocalizerOptions options = gridloc::LocalizerOptionsFor(*run->dataset);
    options.method = method;
    for (auto _ : state) {
      gridloc::Localizer loc(*engine, maps, run->dataset->DefaultWeighting(),
                             gridloc::MotionModel(run->dataset->odometry(), run->dataset->imu()),
                             options);
      loc.Reset(run->truth[0], run->scans[0].stamp, 0.1, 0.01);
      ms.clear();
      err.clear();
      for (size_t k = 0; k < run->scans.size(); ++k) {
        const gridloc::FrameResult r = loc.Process(run->scans[k]);
        ms.push_back(r.total_ms);
        err.push_back(std::hypot(r.pose.x - run->truth[k].x, r.pose.y - run->truth[k].y));
      }
    }
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  std::sort(err.begin(), err.end());
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(run->scans.size()));
  LatencyCounters(state, std::move(ms));
  state.counters["error_median_m"] = err[err.size() / 2];
}

// Map building (gridloc map build's inner loop): 40 VLP-16 sweeps 2 m apart along a generated
// street, each weighted and rasterized into the 100 m tiles of a map. items = scans.
struct StreetDrive {
  std::vector<Scan> scans;
  std::vector<Eigen::Isometry3d, Eigen::aligned_allocator<Eigen::Isometry3d>> poses;
};

// Branch-and-bound initialization (Guo IV-A) of one VLP-16 sweep: +-30 m around a fix 8.6 m off,
// all headings; items are initializations.
struct InitInput {
  gridloc::LikelihoodField field;
  gridloc::WeightedCloud cloud;
  gridloc::Pose2 center;
  gridloc::PoseInitOptions options;
  gridloc::Pose2 truth;
};

// Runs call() once per iteration, timing each call on its own; false (the benchmark skipped with
// the error) when it throws.
template <typename Call>
bool TimedCalls(benchmark::State& state, const Call& call, std::vector<double>* ms) {
  try {
    for (auto _ : state) {
      const auto t0 = std::chrono::steady_clock::now();
      call();
      ms->push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    }
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return false;
  }
  return true;
}

// error_m and error_deg: `pose` against `truth`.
void PoseErrorCounters(benchmark::State& state, const gridloc::Pose2& pose,
                       const gridloc::Pose2& truth) {
  state.counters["error_m"] = std::hypot(pose.x - truth.x, pose.y - truth.y);
  state.counters["error_deg"] =
      std::fabs(std::remainder(pose.yaw - truth.yaw, 2.0 * M_PI)) * 180.0 / M_PI;
}

// The branch-and-bound search (gridloc/pose_init.hpp) with the input's options; error_m and
// error_deg: its pose against the truth.
void BM_PoseInit(benchmark::State& state, std::shared_ptr<Engine> engine,
                 std::shared_ptr<const InitInput> in) {
  gridloc::PoseInitResult r;
  std::vector<double> ms;
  const auto call = [&] {
    r = gridloc::InitializePose(*engine, in->cloud, in->field, in->center, in->options);
    benchmark::DoNotOptimize(r.score);
  };
  if (!TimedCalls(state, call, &ms)) return;
  state.SetItemsProcessed(state.iterations());
  LatencyCounters(state, std::move(ms));
  state.counters["nodes"] = static_cast<double>(r.nodes_scored);
  state.counters["exhaustive"] = static_cast<double>(r.exhaustive);
  state.counters["accepted"] = r.accepted ? 1.0 : 0.0;
  state.counters["pyramid_ms"] = r.pyramid_ms;  // of the last call
  state.counters["search_ms"] = r.search_ms;
  PoseErrorCounters(state, r.pose, in->truth);
}

// The tracker's full-window search (Engine::SearchCandidates): the window of the input searched
// exactly by branch and bound over the field's max pyramid, built once beforehand as each submap
// keeps it; points merged per field cell as the localizer does. Items are the point-candidate
// evaluations an exhaustive search of the same window would make (so items_per_second compares
// with ScoreCandidates' directly); error_m and error_deg: the best pose against the truth.
struct WindowSearchInput {
  gridloc::LikelihoodPyramid pyramid;
  gridloc::WeightedCloud cloud;
  gridloc::Pose2 prediction, truth;
  gridloc::SearchParameters search;
  gridloc::MotionPrior prior;
  gridloc::WindowSearchOptions options;
};

void BM_SearchCandidates(benchmark::State& state, std::shared_ptr<Engine> engine,
                         std::shared_ptr<const WindowSearchInput> in) {
  gridloc::ScanMatchResult r;
  std::vector<double> ms;
  const auto call = [&] {
    r = engine->SearchCandidates(in->cloud, in->pyramid, in->prediction, in->search, in->prior,
                                 in->options);
    benchmark::DoNotOptimize(r.best_score);
  };
  if (!TimedCalls(state, call, &ms)) return;
  LatencyCounters(state, std::move(ms));
  state.SetItemsProcessed(state.iterations() * r.points * r.candidates);
  state.counters["points"] = static_cast<double>(r.points);
  state.counters["candidates"] = static_cast<double>(r.candidates);
  state.counters["nodes"] = static_cast<double>(r.nodes_scored);
  PoseErrorCounters(state, r.best_pose, in->truth);
}

void BM_MapBuild(benchmark::State& state, std::shared_ptr<Engine> engine,
                 std::shared_ptr<const StreetDrive> drive) {
  try {
    const WeightingOptions options = gridloc::testing::Vlp16Options();
    for (auto _ : state) {
      gridloc::MapBuilder builder(*engine, gridloc::MapGeoreference{}, gridloc::GridOptions{});
      for (size_t k = 0; k < drive->scans.size(); ++k)
        builder.AddScan(drive->scans[k], drive->poses[k], options);
      benchmark::DoNotOptimize(builder.stats().rasterized);
    }
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(drive->scans.size()));
}

// Phase correlation (Rohde §III-B): two n x n images of a scan's weighted points at 0.1 m
// (ImageFromCloud), the second with the scan moved (1.37, -2.61) cells. items = registrations
// (one PhaseCorrelate with the default options: SPOMF with the low-pass, the images halved, two
// passes with the re-centred window, upsampled-DFT peak; `_full_size`: not halved; or one
// cv::phaseCorrelate with a Hann window).
struct SpectralPair {
  gridloc::Image reference, moving;
  double dx = 0.0, dy = 0.0;  // the true shift (pixels), for the error_px counter
};

// The distance (pixels) between a measured shift and the pair's true one.
double ShiftError(const SpectralPair& in, double dx, double dy) {
  return std::hypot(dx - in.dx, dy - in.dy);
}

void BM_PhaseCorrelate(benchmark::State& state, std::shared_ptr<Engine> engine,
                       std::shared_ptr<const SpectralPair> in,
                       gridloc::PhaseCorrelationOptions options) {
  try {
    gridloc::PhaseCorrelation r =
        gridloc::PhaseCorrelate(*engine, in->reference, in->moving, options);  // warm-up
    for (auto _ : state) r = gridloc::PhaseCorrelate(*engine, in->reference, in->moving, options);
    state.counters["error_px"] = ShiftError(*in, r.dx, r.dy);
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  state.SetItemsProcessed(state.iterations());
}

// A batch of moving images against one reference in one PhaseCorrelate call (the reference's
// spectrum computed once, two moving images per forward FFT, two surfaces per inverse FFT).
// items = registrations; error_px: the largest error of the batch.
struct SpectralBatch {
  gridloc::Image reference;
  std::vector<gridloc::Image> moving;
  std::vector<std::pair<double, double>> shifts;  // the true ones, pixels
};

void BM_PhaseCorrelateBatch(benchmark::State& state, std::shared_ptr<Engine> engine,
                            std::shared_ptr<const SpectralBatch> in) {
  try {
    std::vector<gridloc::PhaseCorrelation> r =
        gridloc::PhaseCorrelate(*engine, in->reference, in->moving);  // warm-up
    for (auto _ : state) r = gridloc::PhaseCorrelate(*engine, in->reference, in->moving);
    double worst = 0.0;
    for (size_t i = 0; i < r.size(); ++i)
      worst = std::max(worst,
                       std::hypot(r[i].dx - in->shifts[i].first, r[i].dy - in->shifts[i].second));
    state.counters["error_px"] = worst;
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(in->moving.size()));
}

// One Fourier-Mellin registration (gridloc/spectral.hpp) with the given options.
void BM_FmtRegister(benchmark::State& state, std::shared_ptr<Engine> engine,
                    std::shared_ptr<const SpectralPair> in, gridloc::FmtOptions options) {
  try {
    gridloc::FmtRegister(*engine, in->reference, in->moving, options);  // warm-up
    for (auto _ : state) {
      const gridloc::Registration r =
          gridloc::FmtRegister(*engine, in->reference, in->moving, options);
      benchmark::DoNotOptimize(r.rotation);
    }
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  state.SetItemsProcessed(state.iterations());
}

// One cv::phaseCorrelate of the pair with a Hann window. It windows its inputs in place: each call
// gets fresh copies (a memcpy into preallocated matrices, inside the timing).
class OpenCvPhaseCorrelation {
 public:
  explicit OpenCvPhaseCorrelation(const SpectralPair& in)
      : a_(in.reference.height, in.reference.width, CV_32F,
           const_cast<float*>(in.reference.data.data())),
        b_(in.moving.height, in.moving.width, CV_32F, const_cast<float*>(in.moving.data.data())),
        ac_(a_.clone()),
        bc_(b_.clone()) {
    cv::createHanningWindow(window_, a_.size(), CV_32F);
  }
  cv::Point2d operator()() {
    a_.copyTo(ac_);
    b_.copyTo(bc_);
    return cv::phaseCorrelate(ac_, bc_, window_);
  }

 private:
  const cv::Mat a_, b_;
  cv::Mat ac_, bc_, window_;
};

void BM_PhaseCorrelateOpenCv(benchmark::State& state, std::shared_ptr<const SpectralPair> in) {
  OpenCvPhaseCorrelation opencv(*in);
  cv::Point2d shift;
  for (auto _ : state) shift = opencv();
  state.SetItemsProcessed(state.iterations());
  state.counters["error_px"] = ShiftError(*in, shift.x, shift.y);
}

// PhaseCorrelate (the default options) and cv::phaseCorrelate (OpenCvPhaseCorrelation)
// alternated call by call, each call timed on its own, which of the two goes first swapped every
// iteration: this VM's speed drifts by up to 2x within a minute, so that the two benchmarks run
// seconds apart gave ratios from 6x to 12x for the same code. The time and items/s are
// PhaseCorrelate's calls (manual time); opencv_ms is cv::phaseCorrelate's mean, and `ratio` the
// median over the iterations of its time over PhaseCorrelate's in the same iteration.
void BM_PhaseCorrelateVsOpenCv(benchmark::State& state, std::shared_ptr<Engine> engine,
                               std::shared_ptr<const SpectralPair> in) {
  OpenCvPhaseCorrelation opencv(*in);
  std::vector<double> ratios;
  double opencv_s = 0.0;
  try {
    gridloc::PhaseCorrelation r = gridloc::PhaseCorrelate(*engine, in->reference, in->moving);
    bool ours_first = true;
    for (auto _ : state) {
      double ours = 0.0, theirs = 0.0;
      for (int k = 0; k < 2; ++k) {
        const auto t0 = std::chrono::steady_clock::now();
        if ((k == 0) == ours_first) {
          r = gridloc::PhaseCorrelate(*engine, in->reference, in->moving);
          ours = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        } else {
          benchmark::DoNotOptimize(opencv());
          theirs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        }
      }
      ours_first = !ours_first;
      state.SetIterationTime(ours);
      opencv_s += theirs;
      ratios.push_back(theirs / ours);
    }
    state.counters["error_px"] = ShiftError(*in, r.dx, r.dy);
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  std::nth_element(ratios.begin(), ratios.begin() + ratios.size() / 2, ratios.end());
  state.counters["ratio"] = ratios[ratios.size() / 2];
  state.counters["opencv_ms"] = 1e3 * opencv_s / static_cast<double>(state.iterations());
  state.SetItemsProcessed(state.iterations());
}

// The batch's registrations (BM_PhaseCorrelateBatch's inputs) on cv::phaseCorrelate, spread over
// every OpenMP thread: the throughput OpenCV reaches on the whole machine, one call per thread
// (a call runs on one core: two concurrent calls take about as long as one on the 2-core VM).
// Each call windows fresh copies, as in BM_PhaseCorrelateOpenCv. error_px: the batch's largest.
void BM_PhaseCorrelateOpenCvBatch(benchmark::State& state,
                                  std::shared_ptr<const SpectralBatch> in) {
  const int n = in->reference.width, count = static_cast<int>(in->moving.size());
  const cv::Mat a(n, n, CV_32F, const_cast<float*>(in->reference.data.data()));
  cv::Mat window;
  cv::createHanningWindow(window, a.size(), CV_32F);
  std::vector<cv::Point2d> shifts(count);
  for (auto _ : state) {
#pragma omp parallel
    {
      cv::Mat ac(n, n, CV_32F), bc(n, n, CV_32F);
#pragma omp for schedule(dynamic)
      for (int i = 0; i < count; ++i) {
        const cv::Mat b(n, n, CV_32F, const_cast<float*>(in->moving[i].data.data()));
        a.copyTo(ac);
        b.copyTo(bc);
        shifts[i] = cv::phaseCorrelate(ac, bc, window);
      }
    }
  }
  double worst = 0.0;
  for (int i = 0; i < count; ++i)
    worst = std::max(
        worst, std::hypot(shifts[i].x - in->shifts[i].first, shifts[i].y - in->shifts[i].second));
  state.counters["error_px"] = worst;
  state.counters["threads"] = omp_get_max_threads();
  state.SetItemsProcessed(state.iterations() * count);
}

// The textbook phase correlation on FFTW (what a user would write with it): Hann window,
// real-input FFTs of both images, the normalized cross-power spectrum, the inverse FFT, the
// integer peak and a parabola through it and its neighbours along each axis. Plans made before
// the timing at the twins' rigor (FFTW_MEASURE, or GRIDLOC_FFTW_RIGOR's), single-threaded as FFTW
// is by default.
void BM_PhaseCorrelateFftw(benchmark::State& state, std::shared_ptr<const SpectralPair> in) {
  const int n = in->reference.width;
  const size_t pixels = static_cast<size_t>(n) * n, bins = static_cast<size_t>(n) * (n / 2 + 1);
  float* a = fftwf_alloc_real(pixels);
  float* b = fftwf_alloc_real(pixels);
  fftwf_complex* fa = fftwf_alloc_complex(bins);
  fftwf_complex* fb = fftwf_alloc_complex(bins);
  const unsigned rigor = gridloc::cpu::gl_fftw_rigor();
  const fftwf_plan plan_a = fftwf_plan_dft_r2c_2d(n, n, a, fa, rigor);
  const fftwf_plan plan_b = fftwf_plan_dft_r2c_2d(n, n, b, fb, rigor);
  const fftwf_plan plan_inv = fftwf_plan_dft_c2r_2d(n, n, fa, a, rigor);
  std::vector<float> hann(n);
  for (int i = 0; i < n; ++i)
    hann[i] = static_cast<float>(0.5 - 0.5 * std::cos(2.0 * M_PI * i / n));
  double dx = 0.0, dy = 0.0;
  for (auto _ : state) {
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x) {
        const size_t i = static_cast<size_t>(y) * n + x;
        a[i] = in->reference.data[i] * hann[x] * hann[y];
        b[i] = in->moving.data[i] * hann[x] * hann[y];
      }
    fftwf_execute(plan_a);
    fftwf_execute(plan_b);
    for (size_t k = 0; k < bins; ++k) {  // B conj(A) / |B conj(A)|
      const float re = fb[k][0] * fa[k][0] + fb[k][1] * fa[k][1];
      const float im = fb[k][1] * fa[k][0] - fb[k][0] * fa[k][1];
      const float m = std::max(std::sqrt(re * re + im * im), 1e-20f);
      fa[k][0] = re / m;
      fa[k][1] = im / m;
    }
    fftwf_execute(plan_inv);  // destroys fa; a holds the surface
    const size_t peak = std::max_element(a, a + pixels) - a;
    const int px = static_cast<int>(peak % n), py = static_cast<int>(peak / n);
    const auto at = [&](int x, int y) {
      return a[static_cast<size_t>((y + n) % n) * n + (x + n) % n];
    };
    const auto vertex = [](float m, float c, float p) {
      const float d = m - 2.0f * c + p;
      return d < 0.0f ? 0.5 * (m - p) / d : 0.0;
    };
    dx = px + vertex(at(px - 1, py), at(px, py), at(px + 1, py));
    dy = py + vertex(at(px, py - 1), at(px, py), at(px, py + 1));
    if (dx >= n / 2) dx -= n;
    if (dy >= n / 2) dy -= n;
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["error_px"] = ShiftError(*in, dx, dy);
  for (fftwf_plan p : {plan_a, plan_b, plan_inv}) fftwf_destroy_plan(p);
  fftwf_free(a);
  fftwf_free(b);
  fftwf_free(fa);
  fftwf_free(fb);
}

benchmark::internal::Benchmark* Configure(benchmark::internal::Benchmark* b) {
  return b->Unit(benchmark::kMillisecond)->UseRealTime();
}

// UseRealTime() is needed so that items_per_second is items over wall time (the OpenCL backend
// works in PoCL's threads, so the calling thread's CPU time says nothing), but Google Benchmark
// then appends "/real_time" to every name. The contract wants BM_<Stage>/<impl>/<size> exactly,
// so the reporters get the runs with that suffix dropped.
// The display reporter also keeps every run for the scaling plot (--gridloc_plot).
std::vector<benchmark::BenchmarkReporter::Run> g_runs;

template <class Base>
class ContractNames : public Base {
 public:
  template <typename... Args>
  explicit ContractNames(bool keep, Args&&... args)
      : Base(std::forward<Args>(args)...), keep_(keep) {}
  void ReportRuns(const std::vector<benchmark::BenchmarkReporter::Run>& runs) override {
    std::vector<benchmark::BenchmarkReporter::Run> renamed = runs;
    for (auto& r : renamed) r.run_name.time_type.clear();
    if (keep_) g_runs.insert(g_runs.end(), renamed.begin(), renamed.end());
    Base::ReportRuns(renamed);
  }

 private:
  bool keep_;
};

// The output flags, read from argv the way Google Benchmark parses them (--flag=value, the last
// one wins; Initialize has already rejected unknown formats).
struct OutputFlags {
  std::string format = "console";
  std::string out;
  std::string out_format = "json";
  std::string color = "auto";
  bool tabular = false;
  bool list_tests = false;
  std::string plot;  // --gridloc_plot=FILE.png (ours, taken out of argv before Initialize)
};

bool Truthy(const std::string& v) {
  if (v.empty()) return true;
  if (v.size() == 1) return std::string("0fFnN").find(v[0]) == std::string::npos;
  std::string l;
  for (char c : v) l += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return l != "false" && l != "no" && l != "off";
}

OutputFlags ScanOutputFlags(int argc, char** argv) {
  OutputFlags f;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto take = [&a](const char* flag, std::string* value) {
      const std::string prefix = std::string("--") + flag + "=";
      if (a.rfind(prefix, 0) != 0) return false;
      *value = a.substr(prefix.size());
      return true;
    };
    std::string tab;
    take("benchmark_format", &f.format);
    take("benchmark_out", &f.out);
    take("benchmark_out_format", &f.out_format);
    take("benchmark_color", &f.color);
    if (a == "--benchmark_counters_tabular") f.tabular = true;
    if (take("benchmark_counters_tabular", &tab)) f.tabular = Truthy(tab);
    if (a == "--benchmark_list_tests") f.list_tests = true;
    if (take("benchmark_list_tests", &tab)) f.list_tests = Truthy(tab);
    take("gridloc_plot", &f.plot);
  }
  return f;
}

// Removes --gridloc_plot=... from argv (Google Benchmark refuses flags it does not know).
void DropOwnFlags(int* argc, char** argv) {
  int out = 1;
  for (int i = 1; i < *argc; ++i)
    if (std::string(argv[i]).rfind("--gridloc_plot=", 0) != 0) argv[out++] = argv[i];
  *argc = out;
}

std::unique_ptr<benchmark::BenchmarkReporter> MakeReporter(const std::string& format, bool color,
                                                           bool tabular, bool keep) {
  if (format == "json") return std::make_unique<ContractNames<benchmark::JSONReporter>>(keep);
  if (format == "csv") {
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wdeprecated-declarations"
    return std::make_unique<ContractNames<benchmark::CSVReporter>>(keep);
#pragma GCC diagnostic pop
  }
  int opts = benchmark::ConsoleReporter::OO_None;
  if (color) opts |= benchmark::ConsoleReporter::OO_Color;
  if (tabular) opts |= benchmark::ConsoleReporter::OO_Tabular;
  return std::make_unique<ContractNames<benchmark::ConsoleReporter>>(
      keep, static_cast<benchmark::ConsoleReporter::OutputOptions>(opts));
}

// What Google Benchmark appends to the names of benchmarks on real and on manual time.
constexpr const char* kTimeSuffixes[] = {"/real_time", "/manual_time"};

// The filter as given, but a trailing "$" also admits the "/real_time" (or "/manual_time") that
// the library matches it against, so that --benchmark_filter='BM_Rasterize/cpu/kitti$' selects
// that benchmark.
std::string ContractFilter(std::string spec) {
  if (spec.size() >= 1 && spec.back() == '$' && (spec.size() < 2 || spec[spec.size() - 2] != '\\'))
    spec.insert(spec.size() - 1,
                std::string("(") + kTimeSuffixes[0] + "|" + kTimeSuffixes[1] + ")?");
  return spec;
}

// The text without the suffixes of kTimeSuffixes (the names as the user filters them).
std::string WithoutTimeSuffixes(std::string text) {
  for (const std::string suffix : kTimeSuffixes)
    for (size_t at = text.find(suffix); at != std::string::npos; at = text.find(suffix, at))
      text.erase(at, suffix.size());
  return text;
}

bool StdoutIsColorTerminal() {
  const char* term = std::getenv("TERM");
  return isatty(STDOUT_FILENO) && term != nullptr && std::string(term) != "dumb";
}

std::string Name(const char* stage, const std::string& impl, const std::string& size) {
  return std::string("BM_") + stage + "/" + impl + "/" + size;
}

// One curve of the scaling plot: (x, seconds per call) per size, and its log-log slope.
struct Series {
  std::string label;
  std::vector<std::pair<double, double>> points;
  double slope = 0.0;
};

// Least-squares slope of log(t) against log(x): 1 is linear growth.
double LogLogSlope(const std::vector<std::pair<double, double>>& pts) {
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (const auto& [x, t] : pts) {
    sx += std::log(x);
    sy += std::log(t);
    sxx += std::log(x) * std::log(x);
    sxy += std::log(x) * std::log(t);
  }
  const double n = static_cast<double>(pts.size());
  const double d = n * sxx - sx * sx;
  return pts.size() >= 2 && d > 0 ? (n * sxy - sx * sy) / d : 0.0;
}

// A log-log panel of the series, with a dashed slope-1 guide through the first series' middle.
void DrawLogLog(cv::Mat& img, const cv::Rect& area, const std::string& title,
                const std::string& xlabel, std::vector<Series> series) {
  const cv::Scalar black(0, 0, 0), grey(200, 200, 200);
  const cv::Scalar colours[] = {{200, 80, 0},  {0, 140, 0},   {0, 0, 200},
                                {160, 0, 160}, {0, 140, 200}, {90, 90, 90}};
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  const cv::Rect plot(area.x + 70, area.y + 30, area.width - 90, area.height - 75);
  double x0 = 1e300, x1 = 0, y0 = 1e300, y1 = 0;
  for (const Series& s : series)
    for (const auto& [x, t] : s.points) {
      x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, t), y1 = std::max(y1, t);
    }
  cv::putText(img, title, {plot.x, area.y + 20}, font, 0.5, black, 1, cv::LINE_AA);
  cv::rectangle(img, plot, black, 1);
  if (!(x1 > 0) || !(y1 > 0)) return;
  const double lx0 = std::floor(std::log10(x0)), lx1 = std::ceil(std::log10(x1));
  const double ly0 = std::floor(std::log10(y0)), ly1 = std::ceil(std::log10(y1));
  const auto px = [&](double x) {
    return plot.x +
           static_cast<int>((std::log10(x) - lx0) / std::max(lx1 - lx0, 1.0) * (plot.width - 1));
  };
  const auto py = [&](double y) {
    return plot.y + plot.height - 1 -
           static_cast<int>((std::log10(y) - ly0) / std::max(ly1 - ly0, 1.0) * (plot.height - 1));
  };
  char buf[64];
  for (double e = lx0; e <= lx1; ++e) {
    const int x = px(std::pow(10.0, e));
    cv::line(img, {x, plot.y}, {x, plot.y + plot.height}, grey, 1);
    std::snprintf(buf, sizeof(buf), "1e%d", static_cast<int>(e));
    cv::putText(img, buf, {x - 12, plot.y + plot.height + 16}, font, 0.4, black, 1, cv::LINE_AA);
  }
  for (double e = ly0; e <= ly1; ++e) {
    const int y = py(std::pow(10.0, e));
    cv::line(img, {plot.x, y}, {plot.x + plot.width, y}, grey, 1);
    std::snprintf(buf, sizeof(buf), "1e%d s", static_cast<int>(e));
    cv::putText(img, buf, {area.x + 8, y + 4}, font, 0.4, black, 1, cv::LINE_AA);
  }
  cv::putText(
      img, xlabel,
      {plot.x + plot.width - 8 * static_cast<int>(xlabel.size()), plot.y + plot.height + 34}, font,
      0.4, black, 1, cv::LINE_AA);
  if (!series.empty() && !series[0].points.empty()) {  // the slope-1 guide
    const auto& mid = series[0].points[series[0].points.size() / 2];
    const double a = std::pow(10.0, lx0), b = std::pow(10.0, lx1);
    const cv::Point p0(px(a), py(mid.second * a / mid.first)),
        p1(px(b), py(mid.second * b / mid.first));
    cv::LineIterator it(img, p0, p1);
    for (int i = 0; i < it.count; ++i, ++it)
      if (plot.contains(it.pos()) && (i / 6) % 2 == 0)
        img.at<cv::Vec3b>(it.pos()) = {120, 120, 120};
  }
  for (size_t k = 0; k < series.size(); ++k) {
    Series& s = series[k];
    std::sort(s.points.begin(), s.points.end());
    const cv::Scalar c = colours[k % 6];
    std::vector<cv::Point> pts;
    for (const auto& [x, t] : s.points) pts.emplace_back(px(x), py(t));
    cv::polylines(img, pts, false, c, 2, cv::LINE_AA);
    for (const cv::Point& q : pts) cv::circle(img, q, 3, c, cv::FILLED);
    std::snprintf(buf, sizeof(buf), "%s (slope %.2f)", s.label.c_str(), s.slope);
    cv::putText(img, buf, {plot.x + 8, plot.y + 16 + 16 * static_cast<int>(k)}, font, 0.42, c, 1,
                cv::LINE_AA);
  }
}

// The scaling plot (issue: time against points per scan, search-window size and grid size):
// candidate scoring against points and candidates (expected slope 1) and phase correlation /
// FMT registration against n^2 log2 n (expected slope 1), from this run's benchmarks; also
// prints the fitted slopes.
void WriteScalingPlot(const std::vector<benchmark::BenchmarkReporter::Run>& runs,
                      const std::string& path) {
  // Seconds per call by name (the mean over repetitions; aggregates skipped).
  std::map<std::string, std::pair<double, int>> time;
  std::map<std::string, std::map<std::string, double>> counters;
  for (const auto& r : runs) {
    if (r.run_type != benchmark::BenchmarkReporter::Run::RT_Iteration || r.iterations == 0)
      continue;
    const std::string name = r.benchmark_name();
    time[name].first += r.real_accumulated_time / static_cast<double>(r.iterations);
    ++time[name].second;
    for (const auto& [k, c] : r.counters) counters[name][k] = c.value;
  }
  // Series of stage/impl over the names matching BM_<stage>/<impl>/<prefix>..., x from `x_of`.
  const auto collect =
      [&](const std::string& stage, const std::string& prefix,
          const std::function<double(const std::string&, const std::string&)>& x_of) {
        std::map<std::string, Series> by_impl;
        for (const auto& [name, t] : time) {
          const std::string head = "BM_" + stage + "/";
          if (name.rfind(head, 0) != 0) continue;
          const size_t slash = name.find('/', head.size());
          const std::string impl = name.substr(head.size(), slash - head.size());
          const std::string size = name.substr(slash + 1);
          // (the interleaved comparisons, "<impl>_vs_opencv", time the same calls as <impl>)
          if (size.rfind(prefix, 0) != 0 || impl.find("_vs_") != std::string::npos) continue;
          const double x = x_of(name, size);
          if (x > 0) by_impl[impl].points.emplace_back(x, t.first / t.second);
          by_impl[impl].label = stage + " " + impl;
        }
        std::vector<Series> out;
        for (auto& [impl, s] : by_impl) {
          s.slope = LogLogSlope(s.points);
          std::fprintf(stderr,
                       "gridloc_bench: scaling of %s over %s*: log-log slope %.3f (%zu sizes)\n",
                       s.label.c_str(), prefix.c_str(), s.slope, s.points.size());
          out.push_back(std::move(s));
        }
        return out;
      };
  const auto evals = [&](const std::string& name, const std::string&) {
    return counters[name]["points"] * counters[name]["candidates"];
  };
  const auto fft = [](const std::string&, const std::string& size) {
    const double n = std::atof(size.c_str());
    return n == std::floor(n) && n >= 2 && size.find('_') == std::string::npos
               ? n * n * std::log2(n)
               : 0.0;
  };
  cv::Mat img(1500, 900, CV_8UC3, cv::Scalar(255, 255, 255));
  DrawLogLog(img, {0, 0, 900, 500}, "Candidate scoring, window fixed (31 x 31 x 25): time per call",
             "points x candidates", collect("ScoreCandidates", "points_", evals));
  DrawLogLog(img, {0, 500, 900, 500},
             "Candidate scoring, 4000 points: time per call against the window",
             "points x candidates", collect("ScoreCandidates", "window_", evals));
  std::vector<Series> spectral = collect("PhaseCorrelate", "", fft);
  for (Series& s : collect("FmtRegister", "", fft)) spectral.push_back(std::move(s));
  DrawLogLog(img, {0, 1000, 900, 500},
             "Phase correlation and FMT registration, 128^2 to 1024^2: time per call", "n^2 log2 n",
             spectral);
  if (!cv::imwrite(path, img))
    std::fprintf(stderr, "gridloc_bench: cannot write %s\n", path.c_str());
}

}  // namespace

int main(int argc, char** argv) {
  namespace gt = gridloc::testing;
  const OutputFlags flags = ScanOutputFlags(argc, argv);
  DropOwnFlags(&argc, argv);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;

  try {
    // Backends (kernels are built here, outside any timing). OpenCL is optional.
    std::vector<std::pair<std::string, std::shared_ptr<Backend>>> backends;
    std::vector<std::pair<std::string, std::shared_ptr<Engine>>> engines;
    try {
      std::shared_ptr<Backend> ocl = gt::MakeBackend("opencl");
      benchmark::AddCustomContext("gridloc_opencl", ocl->name());
      backends.emplace_back("opencl", std::move(ocl));
      engines.emplace_back("opencl", std::make_shared<Engine>(gt::MakeEngine("opencl")));
    } catch (const gridloc::Error& e) {
      std::cerr << "gridloc_bench: OpenCL unavailable, skipping the opencl benchmarks: " << e.what()
                << "\n";
    }
    std::shared_ptr<Backend> cpu = gt::MakeBackend("cpu");
    benchmark::AddCustomContext("gridloc_cpu", cpu->name());
    backends.emplace_back("cpu", cpu);
    engines.emplace_back("cpu", std::make_shared<Engine>(gt::MakeEngine("cpu")));

    // Inputs.
    std::vector<std::shared_ptr<ScanInput>> inputs;
    std::shared_ptr<ScanInput> kitti;
    const std::vector<std::string> seqs = gt::KittiSequences();
    if (seqs.empty()) {
      std::cerr << "gridloc_bench: no KITTI data under " << gt::DataDir()
                << "/kitti, skipping the kitti benchmarks\n";
    } else {
      const std::string seq = seqs.front();  // "00" when present (KittiSequences lists it first)
      try {
        kitti = MakeInput("kitti", gt::KittiScan(seq, 0), gt::KittiOptions(),
                          Eigen::Isometry3d::Identity(), 80.0, *cpu);
        benchmark::AddCustomContext(
            "gridloc_kitti_scan",
            "sequence " + seq + " scan 0: " + std::to_string(kitti->scan.points.size()) +
                " points, " + std::to_string(NumWeighted(*kitti)) + " weighted");
        inputs.push_back(kitti);
      } catch (const gridloc::Error& e) {
        std::cerr << "gridloc_bench: cannot read KITTI " << seq
                  << " scan 0, skipping the kitti benchmarks: " << e.what() << "\n";
      }
    }
    auto vlp16 = MakeInput("vlp16", gt::Vlp16StreetScan(1), gt::Vlp16Options(), gt::StreetPose(0.0),
                           60.0, *cpu);
    benchmark::AddCustomContext(
        "gridloc_vlp16_scan", "Vlp16StreetScan(1): " + std::to_string(vlp16->scan.points.size()) +
                                  " points, " + std::to_string(NumWeighted(*vlp16)) + " weighted");
    inputs.push_back(vlp16);

    // A 1600x1600 grid (0.1 m, +-80 m) with the accumulators of the KITTI weighted points.
    std::shared_ptr<const Grid> filled;
    if (kitti) {
      GridGeometry g;
      g.origin_x = g.origin_y = -80.0;
      g.resolution = 0.1;
      g.width = g.height = 1600;
      auto grid = std::make_shared<Grid>(g);
      cpu->RasterizePoints(
          gridloc::internal::MakeRasterParams(g, kitti->T_map_sensor, NumWeighted(*kitti)),
          kitti->weighted4.data(), gridloc::internal::GridWindow::Full(g), grid.get());
      filled = grid;
    }

    for (const auto& in : inputs)
      for (const auto& [impl, backend] : backends)
        Configure(benchmark::RegisterBenchmark(Name("WeightPoints", impl, in->size).c_str(),
                                               BM_WeightPoints, backend, in));
    for (const auto& in : inputs)
      for (const auto& [impl, backend] : backends)
        Configure(benchmark::RegisterBenchmark(Name("Rasterize", impl, in->size).c_str(),
                                               BM_Rasterize, backend, in));
    if (filled)
      for (const auto& [impl, backend] : backends)
        Configure(benchmark::RegisterBenchmark(Name("FinalizeGrid", impl, "1600x1600").c_str(),
                                               BM_FinalizeGrid, backend, filled));
    if (kitti)
      for (const auto& [impl, engine] : engines)
        Configure(benchmark::RegisterBenchmark(Name("WeightAndRasterize", impl, "kitti").c_str(),
                                               BM_WeightAndRasterize, engine, kitti));

    {
      // The map of Scene::Street(1) (vlp16's scene) from sweeps every 4 m; the vlp16 sweep is
      // matched from a prediction 0.4 m, -0.3 m, 1 deg off its true pose.
      const Engine& cpu_engine = *engines.back().second;
      const gridloc::Scene scene = gridloc::Scene::Street(1);
      const Grid map = gt::StreetMap(cpu_engine, scene, 50);
      auto match = std::make_shared<MatchInput>();
      match->field = gridloc::MakeLikelihoodField(map);
      gridloc::WeightedCloud cloud;
      for (size_t i = 0; i + 3 < vlp16->weighted4.size(); i += 4)
        cloud.points.push_back({vlp16->weighted4[i], vlp16->weighted4[i + 1],
                                vlp16->weighted4[i + 2], vlp16->weighted4[i + 3]});
      gridloc::SearchParameters search;
      search.linear_window_cells = 15;
      search.linear_step_cells = 1;
      search.angular_window_rad = 3.0 * M_PI / 180.0;
      search.angular_step_rad = 0.25 * M_PI / 180.0;
      match->prepared =
          gridloc::internal::PrepareMatch(cloud, match->field, {0.4, -1.8, M_PI / 180.0}, search);
      for (const auto& [impl, backend] : backends)
        Configure(benchmark::RegisterBenchmark(Name("ScoreCandidates", impl, "vlp16").c_str(),
                                               BM_ScoreCandidates, backend, match));
      // The tracker's smallest window (gridloc/localizer.hpp: +-0.5 m, +-1 deg; 11 x 11 x 9).
      gridloc::SearchParameters tracking = search;
      tracking.linear_window_cells = 5;
      tracking.angular_window_rad = 1.0 * M_PI / 180.0;
      auto track = std::make_shared<MatchInput>();
      track->field = match->field;
      track->prepared =
          gridloc::internal::PrepareMatch(cloud, match->field, {0.4, -1.8, M_PI / 180.0}, tracking);
      for (const auto& [impl, backend] : backends)
        Configure(
            benchmark::RegisterBenchmark(Name("ScoreCandidates", impl, "vlp16_tracking").c_str(),
                                         BM_ScoreCandidates, backend, track));
      if (backends.size() > 1) {
        // The GPU kernel (local-memory tiles, 2D range) forced on this device.
        setenv("GRIDLOC_SCORE_TILED", "1", 1);
        std::shared_ptr<Backend> tiled = gt::MakeBackend("opencl");
        unsetenv("GRIDLOC_SCORE_TILED");
        Configure(
            benchmark::RegisterBenchmark(Name("ScoreCandidates", "opencl_tiled", "vlp16").c_str(),
                                         BM_ScoreCandidates, tiled, match));
      }
      // Scaling: the first N of the sweep's points over the same window, and 4000 points over
      // windows of +-W cells (25 headings).
      const auto scaled = [&](size_t points, int window_cells) {
        gridloc::WeightedCloud part;
        part.points.assign(cloud.points.begin(),
                           cloud.points.begin() + std::min(points, cloud.points.size()));
        gridloc::SearchParameters s = search;
        s.linear_window_cells = window_cells;
        auto m = std::make_shared<MatchInput>();
        m->field = match->field;
        m->prepared = gridloc::internal::PrepareMatch(part, m->field, {0.4, -1.8, M_PI / 180.0}, s);
        return m;
      };
      for (size_t n : {1000, 2000, 4000, 8000, 16000}) {
        const auto m = scaled(n, 15);
        for (const auto& [impl, backend] : backends)
          Configure(benchmark::RegisterBenchmark(
              Name("ScoreCandidates", impl, "points_" + std::to_string(n)).c_str(),
              BM_ScoreCandidates, backend, m));
      }
      for (int w : {2, 5, 10, 20, 40}) {
        const auto m = scaled(4000, w);
        for (const auto& [impl, backend] : backends)
          Configure(benchmark::RegisterBenchmark(
              Name("ScoreCandidates", impl, "window_" + std::to_string(w)).c_str(),
              BM_ScoreCandidates, backend, m));
      }
      auto init = std::make_shared<InitInput>();
      init->field = match->field;
      init->cloud = cloud;
      init->center = {6.0, -1.5 - 6.2, 2.0};  // the sweep is at (0, -1.5, 0)
      init->options.linear_window_m = 30.0;
      init->truth = {0.0, -1.5, 0.0};
      for (const auto& [impl, engine] : engines)
        Configure(benchmark::RegisterBenchmark(Name("PoseInit", impl, "vlp16_30m").c_str(),
                                               BM_PoseInit, engine, init));
      // The tracking window (+-1.5 m x +-1.5 m x +-3 deg, 0.1 m and 0.25 deg steps, the
      // ScoreCandidates/vlp16 window around the same prediction) as the localizer searches it
      // with --tracking-search bnb: branch and bound over the pyramid of its submap (depth 4),
      // points merged per field cell, the localizer's prior floors and peak-ratio floor.
      auto window = std::make_shared<WindowSearchInput>();
      window->pyramid = gridloc::MakeLikelihoodPyramid(match->field, 4);
      window->cloud = gridloc::internal::MergePoints(cloud, 0.1, 50.0, "bench");
      window->prediction = {0.4, -1.8, M_PI / 180.0};
      window->truth = {0.0, -1.5, 0.0};
      window->search = search;
      window->prior.sigma_xy = 1.0;
      window->prior.sigma_yaw = 2.0 * M_PI / 180.0;
      window->options.second_floor = gridloc::LocalizerOptions{}.max_peak_ratio;
      for (const auto& [impl, engine] : engines)
        Configure(benchmark::RegisterBenchmark(Name("SearchCandidates", impl, "vlp16").c_str(),
                                               BM_SearchCandidates, engine, window));
#ifdef GRIDLOC_HAVE_MRPT
      Configure(benchmark::RegisterBenchmark(
          Name("ScoreCandidates", "mrpt", "vlp16").c_str(), BM_ScoreCandidatesMrpt,
          MakeMrptLikelihood(map, cloud, {0.4, -1.8, M_PI / 180.0}, 15)));
#endif
    }

    {
      gt::SimRun& sim = gt::SimulatedRun("tiny", 4, true);
      auto tiny = std::make_shared<TinyRun>();
      tiny->map_dir = sim.dir + "/map";
      tiny->truth = sim.truth;
      for (int k = 0; k < sim.localization->size(); ++k) {
        tiny->scans.push_back(sim.localization->ReadScan(k));
        tiny->scans.back().stamp = sim.localization->stamp(k);
      }
      tiny->dataset = std::move(sim.localization);
      for (gridloc::LocalizerMethod m :
           {gridloc::LocalizerMethod::kMl, gridloc::LocalizerMethod::kFmt,
            gridloc::LocalizerMethod::kFused})
        for (const auto& [impl, engine] : engines)
          Configure(benchmark::RegisterBenchmark(
              Name("Localize", impl, std::string("tiny_") + gridloc::LocalizerMethodName(m))
                  .c_str(),
              BM_Localize, engine, tiny, m));
    }

    auto drive = std::make_shared<StreetDrive>();
    {
      const gridloc::Scene scene = gridloc::Scene::Street(11, -100.0, 100.0);
      const gridloc::LidarModel lidar;
      for (int k = 0; k < 40; ++k) {
        drive->poses.push_back(gt::StreetPose(-40.0 + 2.0 * k));
        drive->scans.push_back(gridloc::SimulateScan(scene, lidar, drive->poses.back(), 900 + k));
      }
    }
    for (const auto& [impl, engine] : engines)
      Configure(benchmark::RegisterBenchmark(Name("MapBuild", impl, "vlp16_street").c_str(),
                                             BM_MapBuild, engine, drive));

    {
      // The KITTI scan when present, else the generated VLP-16 sweep.
      const std::shared_ptr<ScanInput>& scan = kitti ? kitti : vlp16;
      gridloc::WeightedCloud cloud;
      for (size_t i = 0; i + 3 < scan->weighted4.size(); i += 4)
        cloud.points.push_back({scan->weighted4[i], scan->weighted4[i + 1], scan->weighted4[i + 2],
                                scan->weighted4[i + 3]});
      benchmark::AddCustomContext("gridloc_phase_correlate_scan", scan->size);
      {
        // The scan against itself moved 0.137 m, -0.261 m and turned 2 degrees.
        auto pair = std::make_shared<ScanPair>();
        pair->reference = cloud;
        pair->motion = {0.137, -0.261, 2.0 * M_PI / 180.0};
        const double c = std::cos(pair->motion.yaw), sn = std::sin(pair->motion.yaw);
        for (const gridloc::WeightedPoint& q : cloud.points) {
          const double dx = q.x - pair->motion.x, dy = q.y - pair->motion.y;
          pair->moving.points.push_back({static_cast<float>(c * dx + sn * dy),
                                         static_cast<float>(-sn * dx + c * dy), q.z, q.w});
        }
        for (const auto& [impl, engine] : engines)
          Configure(benchmark::RegisterBenchmark(Name("ScanRegister", impl, scan->size).c_str(),
                                                 BM_ScanRegister, engine, pair));
#ifdef GRIDLOC_HAVE_MRPT
        Configure(benchmark::RegisterBenchmark(Name("ScanRegister", "mrpt_icp", scan->size).c_str(),
                                               BM_ScanRegisterMrpt, pair));
#endif
      }
      for (int n : {128, 256, 512, 1024}) {
        GridGeometry g;
        g.resolution = 0.1;
        g.width = g.height = n;
        g.origin_x = g.origin_y = -(n / 2 + 0.5) * g.resolution;
        auto pair = std::make_shared<SpectralPair>();
        pair->reference = gridloc::ImageFromCloud(cloud, {0.0, 0.0, 0.0}, g);
        pair->moving = gridloc::ImageFromCloud(cloud, {0.137, -0.261, 0.0}, g);
        pair->dx = 1.37;
        pair->dy = -2.61;
        const std::string size = std::to_string(n);
        for (const auto& [impl, engine] : engines) {
          Configure(benchmark::RegisterBenchmark(Name("PhaseCorrelate", impl, size).c_str(),
                                                 BM_PhaseCorrelate, engine, pair,
                                                 gridloc::PhaseCorrelationOptions{}));
          // The same without halving the images (decimate_images off): what the halving saves
          // and what it costs in accuracy.
          gridloc::PhaseCorrelationOptions full_size;
          full_size.decimate_images = false;
          Configure(benchmark::RegisterBenchmark(
              Name("PhaseCorrelate", impl, size + "_full_size").c_str(), BM_PhaseCorrelate, engine,
              pair, full_size));
        }
        Configure(benchmark::RegisterBenchmark(Name("PhaseCorrelate", "opencv", size).c_str(),
                                               BM_PhaseCorrelateOpenCv, pair));
        Configure(benchmark::RegisterBenchmark(Name("PhaseCorrelate", "fftw", size).c_str(),
                                               BM_PhaseCorrelateFftw, pair));
        for (const auto& [impl, engine] : engines)
          benchmark::RegisterBenchmark(Name("PhaseCorrelate", impl + "_vs_opencv", size).c_str(),
                                       BM_PhaseCorrelateVsOpenCv, engine, pair)
              ->Unit(benchmark::kMillisecond)
              ->UseManualTime();
        // Fourier-Mellin: the moving scan also turned by 2 degrees; the polar step's defaults.
        auto turned = std::make_shared<SpectralPair>();
        turned->reference = pair->reference;
        turned->moving = gridloc::ImageFromCloud(cloud, {0.137, -0.261, 2.0 * M_PI / 180.0}, g);
        for (const auto& [impl, engine] : engines)
          Configure(benchmark::RegisterBenchmark(Name("FmtRegister", impl, size).c_str(),
                                                 BM_FmtRegister, engine, turned,
                                                 gridloc::FmtOptions{}));
        if (n != 512) continue;
        // Eight moving images against the reference in one call: batch throughput.
        auto batch = std::make_shared<SpectralBatch>();
        batch->reference = pair->reference;
        for (int i = 0; i < 8; ++i) {
          const double dx = 0.137 + 0.05 * i, dy = -0.261 + 0.031 * i;  // metres
          batch->moving.push_back(gridloc::ImageFromCloud(cloud, {dx, dy, 0.0}, g));
          batch->shifts.emplace_back(dx / g.resolution, dy / g.resolution);
        }
        for (const auto& [impl, engine] : engines)
          Configure(benchmark::RegisterBenchmark(Name("PhaseCorrelate", impl, "512_batch8").c_str(),
                                                 BM_PhaseCorrelateBatch, engine, batch));
        Configure(
            benchmark::RegisterBenchmark(Name("PhaseCorrelate", "opencv", "512_batch8").c_str(),
                                         BM_PhaseCorrelateOpenCvBatch, batch));
        // Map matching's configuration (gridloc/fmt_matcher.hpp, the localizer's windows at their
        // minimum: +-0.5 deg in 3 rotations, refined by 5, shift within +-0.5 m).
        gridloc::FmtOptions tracking = gridloc::FmtMatchOptions{}.fmt;
        tracking.max_rotation = 0.5 * M_PI / 180.0;
        tracking.rotation_step = tracking.max_rotation;
        tracking.correlation.max_shift = 5;
        auto slight = std::make_shared<SpectralPair>();
        slight->reference = pair->reference;
        slight->moving = gridloc::ImageFromCloud(cloud, {0.137, -0.261, 0.2 * M_PI / 180.0}, g);
        for (const auto& [impl, engine] : engines)
          Configure(benchmark::RegisterBenchmark(Name("FmtRegister", impl, "512_tracking").c_str(),
                                                 BM_FmtRegister, engine, slight, tracking));
      }
    }

    const bool color = flags.color == "auto" ? StdoutIsColorTerminal() : Truthy(flags.color);
    const auto display = MakeReporter(flags.format, color, flags.tabular, true);
    const auto file =
        flags.out.empty() ? nullptr : MakeReporter(flags.out_format, false, flags.tabular, false);
    const std::string spec = ContractFilter(benchmark::GetBenchmarkFilter());
    if (flags.list_tests) {
      // --benchmark_list_tests prints instance names, "/real_time" included: print them without.
      std::ostringstream names;
      display->SetOutputStream(&names);
      benchmark::RunSpecifiedBenchmarks(display.get(), nullptr, spec);
      std::cout << WithoutTimeSuffixes(names.str()) << std::flush;
    } else {
      benchmark::RunSpecifiedBenchmarks(display.get(), file.get(), spec);
      if (!flags.plot.empty()) WriteScalingPlot(g_runs, flags.plot);
    }
  } catch (const std::exception& e) {
    std::cerr << "gridloc_bench: " << e.what() << "\n";
    benchmark::Shutdown();
    return 1;
  }
  benchmark::Shutdown();
  return 0;
}
