// `gridloc eval`: errors of an estimated trajectory against ground truth, written as a JSON
// report, an error-along-the-route plot and optionally the trajectories over a map.
#include <algorithm>
#include <cstdio>
#include <string>

#include "cli_util.hpp"
#include "commands.hpp"
#include "gridloc/evaluation.hpp"
#include "gridloc/map_store.hpp"
#include "gridloc/render.hpp"
#include "gridloc/tiled_map.hpp"

namespace {

using gridloc::cli::Fail;

const char* kEvalUsage =
    "usage: gridloc eval --estimate TRAJ --truth TRAJ --report R.json [options]\n"
    "\n"
    "Associates every estimated pose with the ground truth by time, computes its translation,\n"
    "lateral / longitudinal (in the truth's heading frame) and heading errors, prints a summary\n"
    "and writes the report (means are of absolute values; signed means are extra keys).\n"
    "\n"
    "  --estimate TRAJ      estimated trajectory (TUM format)\n"
    "  --truth TRAJ         ground truth: TUM file, or a dataset (its trusted poses)\n"
    "  --report R.json      report to write\n"
    "  --plot FILE.png      errors along the route (translation, lateral, longitudinal, heading)\n"
    "  --plot-x X           distance | frame: the plot's x axis (default distance)\n"
    "  --map MAP            a tiled map (gridloc map build) to draw the trajectories over ...\n"
    "  --map-plot FILE.png  ... into this image (estimate red, truth blue)\n"
    "  --association A      interpolate | nearest (default interpolate: truth interpolated\n"
    "                       between neighbours at most --max-gap s apart; nearest: the nearest\n"
    "                       truth stamp within --tolerance)\n"
    "  --tolerance S        max time offset to a truth pose when not interpolating (default 0.02)\n"
    "  --max-gap S          longest truth gap interpolated over (default 1.0)\n";

}  // namespace

int RunEval(int argc, char** argv) {
  using gridloc::cli::ParseNumber;
  auto args = gridloc::cli::ParseArgs(argc, argv, 2,
                                      {"estimate", "truth", "report", "plot", "plot-x", "map",
                                       "map-plot", "association", "tolerance", "max-gap"});
  if (args.count("help")) {
    std::fputs(kEvalUsage, stdout);
    return 0;
  }
  if (!args.count("estimate") || !args.count("truth") || !args.count("report"))
    Fail("eval: --estimate, --truth and --report are required (see --help)");
  if (args.count("map") != args.count("map-plot")) Fail("eval: --map and --map-plot go together");
  gridloc::EvaluationOptions eo;
  if (args.count("association")) {
    const std::string a = args["association"];
    if (a == "nearest")
      eo.association = gridloc::EvaluationOptions::Association::kNearest;
    else if (a != "interpolate")
      Fail("--association must be 'interpolate' or 'nearest'");
  }
  if (args.count("tolerance")) eo.tolerance_s = ParseNumber(args["tolerance"], "--tolerance");
  if (eo.tolerance_s < 0.0) Fail("--tolerance must be >= 0");
  if (args.count("max-gap")) eo.max_gap_s = ParseNumber(args["max-gap"], "--max-gap");
  if (!(eo.max_gap_s > 0.0)) Fail("--max-gap must be > 0");
  gridloc::ErrorPlotOptions po;
  if (args.count("plot-x")) {
    const std::string x = args["plot-x"];
    if (x != "distance" && x != "frame") Fail("--plot-x must be 'distance' or 'frame'");
    po.x_is_distance = x == "distance";
  }

  const gridloc::Trajectory estimate = gridloc::cli::LoadTrajectory(args["estimate"]);
  const gridloc::Trajectory truth = gridloc::cli::LoadTrajectory(args["truth"]);
  const gridloc::EvaluationResult r = gridloc::Evaluate(estimate, truth, eo);

  gridloc::JsonReport report;
  gridloc::AddEvaluationKeys(r, &report);
  report.Set("estimate", args["estimate"]);
  report.Set("truth", args["truth"]);
  report.Set("association", eo.association == gridloc::EvaluationOptions::Association::kNearest
                                ? "nearest"
                                : "interpolate");
  report.Write(args["report"]);
  if (args.count("plot")) gridloc::WriteErrorPlot(r, args["plot"], po);
  int rc = 0;
  if (args.count("map")) {
    const gridloc::MapStore store = gridloc::MapStore::Open(args["map"]);
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
    gridloc::cli::ExtendByTrajectories({&estimate, &truth}, 30.0, &x0, &y0, &x1, &y1);
    const gridloc::GridGeometry region = store.EmptyMap().AlignedRegion(x0, y0, x1, y1);
    const gridloc::MapRenderStats rs = gridloc::WriteMapPng(
        store, region, args["map-plot"], {{&truth, 0, 0, 255, 2}, {&estimate, 255, 0, 0, 2}});
    for (const auto& f : rs.failures)
      std::fprintf(stderr, "gridloc: warning: tile left blank: %s\n", f.c_str());
    if (rs.tiles_failed > 0) rc = 3;
  }

  std::printf(
      "frames: %zu matched of %d estimated poses (%zu without a truth pose), %.1f m of "
      "route\n",
      r.frames.size(), r.estimate_poses, r.unmatched.size(), r.path_length_m);
  std::printf("%-14s %9s %9s %9s %9s %9s\n", "error", "mean|.|", "std|.|", "median", "rmse", "max");
  std::printf("%-14s %9.3f %9.3f %9.3f %9.3f %9.3f\n", "translation m", r.translation_mean_m,
              r.translation_std_m, r.translation_median_m, r.translation_rmse_m,
              r.translation_max_m);
  std::printf("%-14s %9.3f %9.3f %9.3f %9.3f %9.3f\n", "heading deg", r.rotation_mean_deg,
              r.rotation_std_deg, r.rotation_median_deg, r.rotation_rmse_deg, r.rotation_max_deg);
  std::printf("%-14s %9.3f %9.3f %9s %9.3f   signed mean %+.3f\n", "lateral m", r.lateral_mean_m,
              r.lateral_std_m, "", r.lateral_rmse_m, r.lateral_signed_mean_m);
  std::printf("%-14s %9.3f %9.3f %9s %9.3f   signed mean %+.3f\n", "longitudinal m",
              r.longitudinal_mean_m, r.longitudinal_std_m, "", r.longitudinal_rmse_m,
              r.longitudinal_signed_mean_m);
  std::printf("frames over 0.5 m: %d (%.1f%%)\n", r.frames_over_0_5m,
              100.0 * r.frames_over_0_5m / static_cast<double>(r.frames.size()));
  std::printf("wrote %s", args["report"].c_str());
  if (args.count("plot")) std::printf(", %s", args["plot"].c_str());
  if (args.count("map-plot")) std::printf(", %s", args["map-plot"].c_str());
  std::printf("\n");
  return rc;
}
