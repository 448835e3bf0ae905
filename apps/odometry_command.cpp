// `gridloc odometry`: LiDAR odometry without a map (Rohde §IV-B): every scan registered against
// the previous one by Fourier-Mellin (gridloc/lidar_odometry.hpp), the increments composed into
// a trajectory (TUM) and the report of the contract, with pair and drift errors against the
// dataset's trusted poses when it has them.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "cli_util.hpp"
#include "commands.hpp"
#include "gridloc/gridloc.hpp"

namespace {

using gridloc::cli::Fail;
using gridloc::cli::ParseArgs;

const char* kOdometryUsage =
    "usage: gridloc odometry --dataset D --out TRAJ --report R.json [options]\n"
    "\n"
    "LiDAR odometry without a map (Rohde IV-B): each scan's weighted points within 30 m become a\n"
    "0.3 m image around the sensor, registered against the previous scan's image by Fourier-\n"
    "Mellin (rotation, then translation). A registration with a correlation peak below 0.4, a\n"
    "step over 5 m or a turn over 0.5 rad is rejected; the wheel odometry and IMU increment is\n"
    "used instead (no motion where the dataset has neither). The trajectory starts at the first\n"
    "trusted pose (or the origin). With trusted poses the report has the error keys.\n"
    "\n"
    "  --dataset D          simulated run, KITTI sequence or CARMEN log\n"
    "  --out TRAJ           estimated sensor trajectory, TUM format\n"
    "  --report R.json      report\n"
    "  --frames A:B         scans A <= k < B\n"
    "  --range-exponent E   points weighted by (r / 30 m)^E, r their range: keeps the\n"
    "                       registrations from being pulled short (see\n"
    "                       LidarOdometryOptions::range_exponent); default 1, 0: unweighted\n"
    "  --splat-sigma S      points splatted by a Gaussian of S pixels: keeps the turns from\n"
    "                       being registered short (LidarOdometryOptions::splat_sigma); default\n"
    "                       0.7, 0: bilinear\n"
    "  --backend B          auto | opencl | cpu;  --device SPEC\n";

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

gridloc::Pose2 PlanarPose(const Eigen::Isometry3d& T) {
  return {T.translation().x(), T.translation().y(), std::atan2(T(1, 0), T(0, 0))};
}

gridloc::StampedPose Stamped(double stamp, const gridloc::Pose2& p) {
  gridloc::StampedPose s;
  s.stamp = stamp;
  s.T.linear() = Eigen::AngleAxisd(p.yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  s.T.translation() = Eigen::Vector3d(p.x, p.y, 0.0);
  return s;
}

}  // namespace

int RunOdometry(int argc, char** argv) {
  auto args = ParseArgs(
      argc, argv, 2,
      {"dataset", "out", "report", "frames", "range-exponent", "splat-sigma", "backend", "device"});
  if (args.count("help")) {
    std::fputs(kOdometryUsage, stdout);
    return 0;
  }
  for (const char* k : {"dataset", "out", "report"})
    if (!args.count(k)) Fail(std::string("odometry: --") + k + " is required (see --help)");
  int first, last;
  gridloc::cli::ParseFrames(args, &first, &last);
  const auto ds = gridloc::OpenDataset(args["dataset"]);
  if (last < 0 || last > ds->size()) last = ds->size();
  if (first + 1 >= last)
    Fail("odometry: needs at least two scans, got " + std::to_string(std::max(0, last - first)) +
         " (the dataset has " + std::to_string(ds->size()) + ")");
  gridloc::Engine engine(gridloc::EngineOptions{args["backend"], args["device"], ""});
  const bool truth = ds->has_poses();
  const gridloc::Pose2 start = truth ? PlanarPose(ds->T_map_sensor(first)) : gridloc::Pose2{};
  gridloc::LidarOdometryOptions lo;
  gridloc::cli::ParseLidarImageFlags(args, "", &lo);
  gridloc::LidarOdometry odo(engine, ds->DefaultWeighting(), lo, start);
  // The fallback for rejected registrations: wheel odometry and IMU in the vehicle frame, taken
  // as the sensor frame (x forward); zero where the dataset has neither stream.
  const gridloc::MotionModel motion(ds->odometry(), ds->imu());
  std::printf("backend: %s\ndataset: %s (%s, scans %d:%d), fallback %s\n",
              engine.backend_name().c_str(), ds->path().c_str(), ds->kind().c_str(), first, last,
              ds->odometry().empty() ? "zero increment" : "wheel odometry + IMU");

  gridloc::Trajectory estimate;
  std::vector<double> ms, peaks, et, er;
  double path = 0.0, est_path = 0.0;
  int degraded = 0;
  gridloc::Pose2 prev_truth = start;
  const auto t0 = std::chrono::steady_clock::now();
  auto last_print = t0;
  for (int k = first; k < last; ++k) {
    gridloc::Scan scan = ds->ReadScan(k);
    scan.stamp = ds->stamp(k);
    gridloc::Pose2 fallback;
    if (k > first) {
      const gridloc::MotionIncrement m = motion.Increment(ds->stamp(k - 1), ds->stamp(k));
      fallback = {m.dx, m.dy, m.dyaw};
    }
    const gridloc::OdometryStep step = odo.Process(scan, fallback);
    ms.push_back(step.ms);
    estimate.push_back(Stamped(scan.stamp, step.pose));
    if (!step.first) {
      peaks.push_back(step.registration.peak);
      degraded += step.degraded;
      est_path += std::hypot(step.increment.x, step.increment.y);
      if (step.degraded)
        std::fprintf(stderr, "\rodometry: scan %d rejected (%s)\n", k, step.reason.c_str());
      if (truth) {
        const gridloc::Pose2 now = PlanarPose(ds->T_map_sensor(k));
        const gridloc::Pose2 want = gridloc::RelativePlanar(prev_truth, now);
        path += std::hypot(want.x, want.y);
        et.push_back(std::hypot(step.increment.x - want.x, step.increment.y - want.y));
        er.push_back(std::fabs(std::remainder(step.increment.yaw - want.yaw, 2 * M_PI)) * 180 /
                     M_PI);
        prev_truth = now;
      }
    }
    const auto now = std::chrono::steady_clock::now();
    if (now - last_print > std::chrono::milliseconds(500) || k + 1 == last) {
      last_print = now;
      const double s = std::chrono::duration<double>(now - t0).count();
      std::fprintf(stderr, "\rodometry: %d/%d scans (%.1f/s), %d rejected   ", k - first + 1,
                   last - first, s > 0 ? (k - first + 1) / s : 0.0, degraded);
    }
  }
  std::fprintf(stderr, "\n");
  gridloc::WriteTum(estimate, args["out"]);

  const int pairs = last - first - 1;
  gridloc::JsonReport report;
  report.Set("frames", last - first);
  report.Set("pairs", pairs);
  report.Set("path_length_m", truth ? path : est_path);
  if (truth) {
    const gridloc::Pose2 end = PlanarPose(ds->T_map_sensor(last - 1));
    const double endpoint = std::hypot(odo.pose().x - end.x, odo.pose().y - end.y);
    report.Set("pair_translation_error_median_m", Median(et));
    report.Set("pair_rotation_error_median_deg", Median(er));
    report.Set("endpoint_error_m", endpoint);
    report.Set("drift_percent", path > 0 ? 100.0 * endpoint / path : 0.0);
    std::printf(
        "path %.1f m: pair errors median %.3f m, %.3f deg; endpoint error %.2f m, drift %.2f %%\n",
        path, Median(et), Median(er), endpoint, path > 0 ? 100.0 * endpoint / path : 0.0);
  }
  report.Set("estimated_path_length_m", est_path);
  report.Set("rejected_pairs", degraded);
  report.Set("peak_median", Median(peaks));
  report.Set("ms_per_frame_median", Median(ms));
  report.Set("backend", engine.backend_kind());
  report.Write(args["report"]);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf(
      "scans: %d in %.1f s (%.1f/s), %d of %d pairs rejected, peak median %.3f, ms per frame "
      "median %.1f\nwrote %s and %s\n",
      last - first, s, (last - first) / s, degraded, pairs, Median(peaks), Median(ms),
      args["out"].c_str(), args["report"].c_str());
  return 0;
}
