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
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <exception>
#include <iostream>
#include <memory>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "gridloc/gridloc.hpp"
#include "host/backend.hpp"
#include "host/scan_match.hpp"
#include "host/scan_prep.hpp"
#include "tests/support/inputs.hpp"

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

void BM_ScoreCandidates(benchmark::State& state, std::shared_ptr<Backend> backend,
                        std::shared_ptr<const MatchInput> in) {
  try {
    gridloc::internal::CandidateScores out;
    backend->ScoreCandidates(in->prepared, in->field, &out);  // warm-up
    for (auto _ : state) {
      backend->ScoreCandidates(in->prepared, in->field, &out);
      benchmark::DoNotOptimize(out.scores.data());
      benchmark::ClobberMemory();
    }
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  const int64_t evals =
      static_cast<int64_t>(in->prepared.params.num_points) * in->prepared.params.num_candidates;
  state.SetItemsProcessed(state.iterations() * evals);
  state.counters["points"] = static_cast<double>(in->prepared.params.num_points);
  state.counters["candidates"] = static_cast<double>(in->prepared.params.num_candidates);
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
};

void BM_PoseInit(benchmark::State& state, std::shared_ptr<Engine> engine,
                 std::shared_ptr<const InitInput> in) {
  gridloc::PoseInitResult r;
  try {
    gridloc::PoseInitOptions o;
    o.linear_window_m = 30.0;
    for (auto _ : state) {
      r = gridloc::InitializePose(*engine, in->cloud, in->field, in->center, o);
      benchmark::DoNotOptimize(r.score);
    }
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["nodes"] = static_cast<double>(r.nodes_scored);
  state.counters["exhaustive"] = static_cast<double>(r.exhaustive);
  state.counters["accepted"] = r.accepted ? 1.0 : 0.0;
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
// (one PhaseCorrelate with the default options: SPOMF with the low-pass, two passes with the
// re-centred window, upsampled-DFT peak; or one cv::phaseCorrelate with a Hann window).
struct SpectralPair {
  gridloc::Image reference, moving;
};

void BM_PhaseCorrelate(benchmark::State& state, std::shared_ptr<Engine> engine,
                       std::shared_ptr<const SpectralPair> in) {
  try {
    gridloc::PhaseCorrelate(*engine, in->reference, in->moving);  // warm-up
    for (auto _ : state) {
      const gridloc::PhaseCorrelation r =
          gridloc::PhaseCorrelate(*engine, in->reference, in->moving);
      benchmark::DoNotOptimize(r.dx);
    }
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  state.SetItemsProcessed(state.iterations());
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

// cv::phaseCorrelate windows its inputs in place: each call gets fresh copies (a memcpy into
// preallocated matrices, inside the timing).
void BM_PhaseCorrelateOpenCv(benchmark::State& state, std::shared_ptr<const SpectralPair> in) {
  const int n = in->reference.width;
  const cv::Mat a(n, n, CV_32F, const_cast<float*>(in->reference.data.data()));
  const cv::Mat b(n, n, CV_32F, const_cast<float*>(in->moving.data.data()));
  cv::Mat window, ac = a.clone(), bc = b.clone();
  cv::createHanningWindow(window, a.size(), CV_32F);
  for (auto _ : state) {
    a.copyTo(ac);
    b.copyTo(bc);
    const cv::Point2d shift = cv::phaseCorrelate(ac, bc, window);
    benchmark::DoNotOptimize(shift.x);
  }
  state.SetItemsProcessed(state.iterations());
}

benchmark::internal::Benchmark* Configure(benchmark::internal::Benchmark* b) {
  return b->Unit(benchmark::kMillisecond)->UseRealTime();
}

// UseRealTime() is needed so that items_per_second is items over wall time (the OpenCL backend
// works in PoCL's threads, so the calling thread's CPU time says nothing), but Google Benchmark
// then appends "/real_time" to every name. The contract wants BM_<Stage>/<impl>/<size> exactly,
// so the reporters get the runs with that suffix dropped.
template <class Base>
class ContractNames : public Base {
 public:
  using Base::Base;
  void ReportRuns(const std::vector<benchmark::BenchmarkReporter::Run>& runs) override {
    std::vector<benchmark::BenchmarkReporter::Run> renamed = runs;
    for (auto& r : renamed) r.run_name.time_type.clear();
    Base::ReportRuns(renamed);
  }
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
  }
  return f;
}

std::unique_ptr<benchmark::BenchmarkReporter> MakeReporter(const std::string& format, bool color,
                                                           bool tabular) {
  if (format == "json") return std::make_unique<ContractNames<benchmark::JSONReporter>>();
  if (format == "csv") {
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wdeprecated-declarations"
    return std::make_unique<ContractNames<benchmark::CSVReporter>>();
#pragma GCC diagnostic pop
  }
  int opts = benchmark::ConsoleReporter::OO_None;
  if (color) opts |= benchmark::ConsoleReporter::OO_Color;
  if (tabular) opts |= benchmark::ConsoleReporter::OO_Tabular;
  return std::make_unique<ContractNames<benchmark::ConsoleReporter>>(
      static_cast<benchmark::ConsoleReporter::OutputOptions>(opts));
}

constexpr const char* kRealTimeSuffix = "/real_time";

// The filter as given, but a trailing "$" also admits the "/real_time" that the library matches
// it against, so that --benchmark_filter='BM_Rasterize/cpu/kitti$' selects that benchmark.
std::string ContractFilter(std::string spec) {
  if (spec.size() >= 1 && spec.back() == '$' && (spec.size() < 2 || spec[spec.size() - 2] != '\\'))
    spec.insert(spec.size() - 1, std::string("(") + kRealTimeSuffix + ")?");
  return spec;
}

std::string WithoutRealTime(std::string text) {
  const std::string suffix = kRealTimeSuffix;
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

}  // namespace

int main(int argc, char** argv) {
  namespace gt = gridloc::testing;
  const OutputFlags flags = ScanOutputFlags(argc, argv);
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
      match->prepared = gridloc::internal::PrepareMatch(cloud, match->field,
                                                        {0.4, -1.8, M_PI / 180.0}, search);
      for (const auto& [impl, backend] : backends)
        Configure(benchmark::RegisterBenchmark(Name("ScoreCandidates", impl, "vlp16").c_str(),
                                               BM_ScoreCandidates, backend, match));
      auto init = std::make_shared<InitInput>();
      init->field = match->field;
      init->cloud = cloud;
      init->center = {6.0, -1.5 - 6.2, 2.0};  // the sweep is at (0, -1.5, 0)
      for (const auto& [impl, engine] : engines)
        Configure(benchmark::RegisterBenchmark(Name("PoseInit", impl, "vlp16_30m").c_str(),
                                               BM_PoseInit, engine, init));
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
      for (int n : {128, 256, 512, 1024}) {
        GridGeometry g;
        g.resolution = 0.1;
        g.width = g.height = n;
        g.origin_x = g.origin_y = -(n / 2 + 0.5) * g.resolution;
        auto pair = std::make_shared<SpectralPair>();
        pair->reference = gridloc::ImageFromCloud(cloud, {0.0, 0.0, 0.0}, g);
        pair->moving = gridloc::ImageFromCloud(cloud, {0.137, -0.261, 0.0}, g);
        const std::string size = std::to_string(n);
        for (const auto& [impl, engine] : engines)
          Configure(benchmark::RegisterBenchmark(Name("PhaseCorrelate", impl, size).c_str(),
                                                 BM_PhaseCorrelate, engine, pair));
        Configure(benchmark::RegisterBenchmark(Name("PhaseCorrelate", "opencv", size).c_str(),
                                               BM_PhaseCorrelateOpenCv, pair));
        // Fourier-Mellin: the moving scan also turned by 2 degrees; the polar step's defaults.
        auto turned = std::make_shared<SpectralPair>();
        turned->reference = pair->reference;
        turned->moving = gridloc::ImageFromCloud(cloud, {0.137, -0.261, 2.0 * M_PI / 180.0}, g);
        for (const auto& [impl, engine] : engines)
          Configure(benchmark::RegisterBenchmark(Name("FmtRegister", impl, size).c_str(),
                                                 BM_FmtRegister, engine, turned,
                                                 gridloc::FmtOptions{}));
        if (n != 512) continue;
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
    const auto display = MakeReporter(flags.format, color, flags.tabular);
    const auto file =
        flags.out.empty() ? nullptr : MakeReporter(flags.out_format, false, flags.tabular);
    const std::string spec = ContractFilter(benchmark::GetBenchmarkFilter());
    if (flags.list_tests) {
      // --benchmark_list_tests prints instance names, "/real_time" included: print them without.
      std::ostringstream names;
      display->SetOutputStream(&names);
      benchmark::RunSpecifiedBenchmarks(display.get(), nullptr, spec);
      std::cout << WithoutRealTime(names.str()) << std::flush;
    } else {
      benchmark::RunSpecifiedBenchmarks(display.get(), file.get(), spec);
    }
  } catch (const std::exception& e) {
    std::cerr << "gridloc_bench: " << e.what() << "\n";
    benchmark::Shutdown();
    return 1;
  }
  benchmark::Shutdown();
  return 0;
}
