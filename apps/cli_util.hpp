// Helpers shared by the CLI's sub-commands: one-line failures, --key value parsing, numbers, and
// loading a trajectory from a TUM file or a dataset's trusted poses.
#pragma once

#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <initializer_list>
#include <map>
#include <string>
#include <vector>

#include "gridloc/carmen.hpp"
#include "gridloc/dataset.hpp"
#include "gridloc/lidar_odometry.hpp"
#include "gridloc/trajectory.hpp"

namespace gridloc::cli {

// Prints "gridloc: WHY" on stderr and exits with status 2.
[[noreturn]] inline void Fail(const std::string& why) {
  std::fprintf(stderr, "gridloc: %s\n", why.c_str());
  std::exit(2);
}

// --key value pairs from argv[first..]; a bare --help (or -h) is stored as "help".
inline std::map<std::string, std::string> ParseArgs(int argc, char** argv, int first,
                                                    const std::vector<std::string>& known) {
  std::map<std::string, std::string> args;
  for (int i = first; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      args["help"] = "1";
      continue;
    }
    if (a.rfind("--", 0) != 0) Fail("unexpected argument '" + a + "'");
    const std::string key = a.substr(2);
    bool ok = false;
    for (const auto& k : known) ok = ok || k == key;
    if (!ok) Fail("unknown option '" + a + "' (see --help)");
    if (i + 1 >= argc) Fail("option '" + a + "' needs a value");
    args[key] = argv[++i];
  }
  return args;
}

// An on|off option: `fallback` when absent.
inline bool OnOff(const std::map<std::string, std::string>& args, const std::string& name,
                  bool fallback) {
  const auto it = args.find(name);
  if (it == args.end()) return fallback;
  if (it->second != "on" && it->second != "off") Fail("--" + name + " must be on or off");
  return it->second == "on";
}

inline double ParseNumber(const std::string& s, const std::string& what) {
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (end == s.c_str() || *end != '\0' || !std::isfinite(v))
    Fail(what + " must be a number, got '" + s + "'");
  return v;
}

// The LiDAR odometry's image flags, --<prefix>range-exponent and --<prefix>splat-sigma, into
// `options` where given (LidarOdometry refuses values outside [0, 4]).
inline void ParseLidarImageFlags(const std::map<std::string, std::string>& args,
                                 const std::string& prefix, LidarOdometryOptions* options) {
  for (const auto& [flag, field] :
       {std::pair{"range-exponent", &LidarOdometryOptions::range_exponent},
        std::pair{"splat-sigma", &LidarOdometryOptions::splat_sigma}}) {
    const auto it = args.find(prefix + flag);
    if (it != args.end()) options->*field = ParseNumber(it->second, "--" + prefix + flag);
  }
}

// Grows the rectangle [x0, x1] x [y0, y1] to hold every pose of the trajectories plus `margin`
// metres (the region drawn around trajectories over a map).
inline void ExtendByTrajectories(std::initializer_list<const Trajectory*> trajectories,
                                 double margin, double* x0, double* y0, double* x1, double* y1) {
  for (const Trajectory* t : trajectories)
    for (const StampedPose& p : *t) {
      *x0 = std::min(*x0, p.T.translation().x() - margin);
      *y0 = std::min(*y0, p.T.translation().y() - margin);
      *x1 = std::max(*x1, p.T.translation().x() + margin);
      *y1 = std::max(*y1, p.T.translation().y() + margin);
    }
}

// --frames A:B (A <= k < B); B may be omitted ("A:") for "to the end" (-1).
inline void ParseFrames(const std::map<std::string, std::string>& args, int* first, int* last) {
  *first = 0;
  *last = -1;
  auto it = args.find("frames");
  if (it == args.end()) return;
  char tail = 0;
  if (std::sscanf(it->second.c_str(), "%d:%d%c", first, last, &tail) == 2 && *first >= 0 &&
      *last > *first)
    return;
  if (std::sscanf(it->second.c_str(), "%d:%c", first, &tail) == 1 && *first >= 0 &&
      it->second.back() == ':') {
    *last = -1;
    return;
  }
  Fail("--frames must be A:B with 0 <= A < B, or A:");
}

// A TUM file, or the trusted poses of a dataset (a folder or a CARMEN log).
inline Trajectory LoadTrajectory(const std::string& path) {
  struct stat st;
  const bool dir = stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
  if (!dir && !IsCarmenLogPath(path)) return ReadTum(path);
  const auto ds = OpenDataset(path);
  if (!ds->has_poses()) Fail(path + " has no trusted poses");
  Trajectory t;
  for (int k = 0; k < ds->size(); ++k) t.push_back({ds->stamp(k), ds->T_map_sensor(k)});
  return t;
}

}  // namespace gridloc::cli
