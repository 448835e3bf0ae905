// `gridloc localize`: runs a whole log against a tiled map with the chosen localizer (Guo's ML
// tracker, Rohde's FMT pipeline or both fused), writes the trajectory (TUM, optionally KITTI)
// and the report of the contract.
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "cli_util.hpp"
#include "commands.hpp"
#include "gridloc/gridloc.hpp"

namespace {

using gridloc::cli::Fail;
using gridloc::cli::OnOff;
using gridloc::cli::ParseArgs;

const char* kLocalizeUsage =
    "usage: gridloc localize --dataset D --map MAP --method ml|fmt|fused --out TRAJ --report "
    "R.json "
    "[options]\n"
    "\n"
    "Tracks the vehicle through every scan of D on the tiled map MAP: motion model from wheel\n"
    "odometry and IMU yaw rate (Guo eqs. 6-8), then per scan the method's map match. Writes the\n"
    "trajectory (TUM) and a JSON report; with ground truth in D the report has the accuracy keys.\n"
    "\n"
    "  --dataset D          simulated run, KITTI sequence or CARMEN log\n"
    "  --map MAP            tiled map (gridloc map build)\n"
    "  --method M           ml: maximum-likelihood candidate matching against the submap's\n"
    "                       likelihood field (Guo eqs. 9-10; the default)\n"
    "                       fmt: Fourier-Mellin map matching, CUSUM integrity checks against\n"
    "                       the odometry, Kalman fusion with the prediction and GPS (Rohde IV)\n"
    "                       fused: fmt's match refined by ML scoring, checked and fused as fmt\n"
    "  --lidar-odometry on|off  fmt, fused: fuse scan-to-scan FMT odometry (Rohde IV-B) with\n"
    "                       the wheel odometry and IMU into the prediction; default off\n"
    "  --lidar-range-exponent E  the LiDAR odometry's points weighted by (r / 30 m)^E, r their\n"
    "                       range: 1 keeps the registrations from being pulled short (see\n"
    "                       LidarOdometryOptions::range_exponent); default 0\n"
    "  --lidar-splat-sigma S  the LiDAR odometry's points splatted by a Gaussian of S pixels:\n"
    "                       0.7 keeps turns from being registered short; default 0 (bilinear)\n"
    "  --integrity on|off   fmt, fused: off fuses every match (no outlier rejection); default on\n"
    "  --stated-noise auto|on|off  the odometry and gyro noise D states (sensor.txt; a\n"
    "                       simulated run states its simulator's) in place of the motion\n"
    "                       model's and the localizer's defaults, and its IMU rates taken as D\n"
    "                       says they are (gridloc::UseStatedNoise); auto (the default): where\n"
    "                       D states any\n"
    "  --pipeline on|off|auto  read and weight the next scan on a worker while this one is\n"
    "                       matched (same frames); auto (default): on for fmt and fused, and\n"
    "                       for ml on more than 2 hardware threads (on 2 it buys ml 11-18 %\n"
    "                       more frames/s for half as much latency again)\n"
    "  --background-submaps on|sliced|off|auto  build the next submap on a worker thread\n"
    "                       ahead of the vehicle; sliced: ahead, a slice per frame on the\n"
    "                       frames' own threads (its cells, then a quarter of its field's\n"
    "                       rows each); off builds it in the frame that needs it; auto\n"
    "                       (default): on for fmt and fused, and for ml on more than 2\n"
    "                       hardware threads, else sliced\n"
    "  --tracking-search exhaustive|bnb  ml: score every candidate of the adaptive 3-sigma\n"
    "                       window (exhaustive, default), or search the fixed +-1.5 m x +-3 deg\n"
    "                       window exactly by branch and bound over the submap's max pyramid\n"
    "  --rate X             take scan k no earlier than (its stamp - the first's) / X after\n"
    "                       the start: X = 1 as the LiDAR delivers them, 5 at five times\n"
    "                       that (the latencies of a sensor stream, the workers in the\n"
    "                       gaps); default 0: every scan as soon as the last is done\n"
    "  --inject-faults \"RATE MIN_M MAX_M [SEED]\"  fmt, fused: replace this share of the map\n"
    "                       matches by wrong poses MIN_M..MAX_M off (tests the integrity check)\n"
    "  --outages \"EVERY LENGTH\"  feed LENGTH scans of every EVERY (from frame A + EVERY on)\n"
    "                       without a point: outages of the map matches, dead-reckoned (the\n"
    "                       frame log's sigma against the truth says how well); the pipeline off\n"
    "  --odometry-outages \"EVERY LENGTH\"  leave out the wheel odometry's samples for LENGTH\n"
    "                       seconds of every EVERY (from frame A's stamp + EVERY on): the motion\n"
    "                       model extrapolates the last speed (with --lidar-odometry the scans\n"
    "                       carry the distance)\n"
    "  --out TRAJ           estimated trajectory, TUM format\n"
    "  --kitti-out FILE     the same as KITTI poses\n"
    "  --frame-log FILE.csv one line per frame: status, points, candidates, the stage times and\n"
    "                       the pose's reported 1-sigma (position major axis, heading); fmt,\n"
    "                       fused: the map match (pose, points, refused), its integrity\n"
    "                       residual and CUSUM statistic (m)\n"
    "  --report R.json      report\n"
    "  --frames A:B         scans A <= k < B\n"
    "  --init \"x y yaw\"     initial pose in the map frame (m, m, rad); without it the\n"
    "                       dataset's GPS: branch-and-bound search around each fix (Guo\n"
    "                       IV-A) until one is accepted; frames before that are not written\n"
    "  --init-sigma \"sxy syaw\"  its uncertainty (default \"0.5 0.05\")\n"
    "  --synthetic-odometry \"SCALE_ERR BIAS_DEG_S [SEED]\"  odometry and IMU derived from D's\n"
    "                       trusted poses instead of D's own streams (for logs without them),\n"
    "                       e.g. \"0.01 0.2 1\": 1 % distance scale error, 0.2 deg/s gyro bias,\n"
    "                       white noise as gridloc/synthetic_odometry.hpp (seed default 1)\n"
    "  --backend B          auto | opencl | cpu;  --device SPEC\n"
    "  --routing R          auto: on an OpenCL device of CPU type the stages run on the C++\n"
    "                       twins (faster there); device: every stage on the device\n";

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const size_t i =
      std::min(v.size() - 1, static_cast<size_t>(std::ceil(q * v.size())) - (q > 0 ? 1 : 0));
  return v[i];
}

// --synthetic-odometry "SCALE_ERR BIAS_DEG_S [SEED]": the motion model over streams derived from
// the dataset's trusted poses (gridloc/synthetic_odometry.hpp).
gridloc::MotionModel SyntheticMotion(const gridloc::Dataset& ds, const std::string& spec) {
  gridloc::SyntheticOdometryOptions o;
  double bias_deg_s = 0.0;
  unsigned long long seed = o.seed;
  char tail = 0;
  const int n = std::sscanf(spec.c_str(), "%lf %lf %llu %c", &o.distance_scale_error, &bias_deg_s,
                            &seed, &tail);
  if ((n != 2 && n != 3) || !std::isfinite(o.distance_scale_error) || !std::isfinite(bias_deg_s))
    Fail("--synthetic-odometry must be \"SCALE_ERR BIAS_DEG_S [SEED]\", e.g. \"0.01 0.2 1\"");
  o.gyro_bias_rad_s = bias_deg_s * M_PI / 180.0;
  o.seed = seed;
  const gridloc::SyntheticOdometry s = gridloc::SynthesizeOdometry(ds, o);
  std::printf(
      "synthetic odometry from %d trusted-pose steps (%.1f m, %d reversed): scale error "
      "%g, gyro bias %g deg/s, seed %llu\n",
      s.steps, s.path_length_m, s.reversed_steps, o.distance_scale_error, bias_deg_s, seed);
  return gridloc::MotionModel(s.odometry, s.imu);
}

}  // namespace

int RunLocalize(int argc, char** argv) {
  auto args = ParseArgs(argc, argv, 2,
                        {"dataset",
                         "map",
                         "method",
                         "out",
                         "kitti-out",
                         "frame-log",
                         "report",
                         "frames",
                         "init",
                         "init-sigma",
                         "backend",
                         "device",
                         "synthetic-odometry",
                         "integrity",
                         "lidar-odometry",
                         "lidar-range-exponent",
                         "lidar-splat-sigma",
                         "inject-faults",
                         "outages",
                         "odometry-outages",
                         "background-submaps",
                         "tracking-search",
                         "routing",
                         "pipeline",
                         "stated-noise",
                         "rate"});
  if (args.count("help")) {
    std::fputs(kLocalizeUsage, stdout);
    return 0;
  }
  for (const char* k : {"dataset", "map", "out", "report"})
    if (!args.count(k)) Fail(std::string("localize: --") + k + " is required (see --help)");
  const std::string method = args.count("method") ? args["method"] : "ml";
  if (method != "ml" && method != "fmt" && method != "fused")
    Fail("localize: unknown method '" + method + "' (ml|fmt|fused)");
  gridloc::MatchFaults faults;
  if (args.count("inject-faults")) {
    unsigned long long seed = faults.seed;
    char tail = 0;
    const int n = std::sscanf(args["inject-faults"].c_str(), "%lf %lf %lf %llu %c", &faults.rate,
                              &faults.min_m, &faults.max_m, &seed, &tail);
    if ((n != 3 && n != 4) || !(faults.rate >= 0 && faults.rate <= 1) || !(faults.min_m >= 0) ||
        !(faults.max_m >= faults.min_m) || !std::isfinite(faults.max_m))
      Fail(
          "--inject-faults must be \"RATE MIN_M MAX_M [SEED]\" with 0 <= RATE <= 1, "
          "0 <= MIN_M <= MAX_M");
    faults.seed = seed;
    if (method == "ml") Fail("--inject-faults applies to --method fmt and fused");
  }
  gridloc::Pose2 init;
  if (args.count("init") &&
      (std::sscanf(args["init"].c_str(), "%lf %lf %lf", &init.x, &init.y, &init.yaw) != 3 ||
       !std::isfinite(init.x) || !std::isfinite(init.y) || !std::isfinite(init.yaw)))
    Fail("--init must be three numbers \"x y yaw\"");
  double sxy = 0.5, syaw = 0.05;
  if (args.count("init-sigma") &&
      (std::sscanf(args["init-sigma"].c_str(), "%lf %lf", &sxy, &syaw) != 2 || !(sxy > 0) ||
       !(syaw > 0)))
    Fail("--init-sigma must be two positive numbers \"sxy syaw\"");
  int first, last;
  gridloc::cli::ParseFrames(args, &first, &last);
  double rate = 0.0;
  if (args.count("rate")) {
    char tail = 0;
    if (std::sscanf(args["rate"].c_str(), "%lf %c", &rate, &tail) != 1 || !(rate >= 0.0) ||
        !std::isfinite(rate))
      Fail("--rate must be a number >= 0 (0: as fast as possible)");
  }

  int outage_every = 0, outage_length = 0;
  if (args.count("outages")) {
    char tail = 0;
    if (std::sscanf(args["outages"].c_str(), "%d %d %c", &outage_every, &outage_length, &tail) !=
            2 ||
        !(outage_length > 0 && outage_length < outage_every))
      Fail("--outages must be \"EVERY LENGTH\" with 0 < LENGTH < EVERY (frames)");
  }

  double odometry_every = 0.0, odometry_length = 0.0;
  if (args.count("odometry-outages")) {
    char tail = 0;
    if (std::sscanf(args["odometry-outages"].c_str(), "%lf %lf %c", &odometry_every,
                    &odometry_length, &tail) != 2 ||
        !(odometry_length > 0.0 && odometry_length < odometry_every &&
          std::isfinite(odometry_every)))
      Fail("--odometry-outages must be \"EVERY LENGTH\" with 0 < LENGTH < EVERY (seconds)");
  }

  const auto ds = gridloc::OpenDataset(args["dataset"]);
  if (last < 0 || last > ds->size()) last = ds->size();
  if (first >= last) Fail("--frames: the dataset has " + std::to_string(ds->size()) + " scans");
  gridloc::Engine engine(gridloc::EngineOptions{args["backend"], args["device"], args["routing"]});
  gridloc::MapManager maps(gridloc::MapStore::Open(args["map"]));
  std::vector<gridloc::OdometrySample> odometry = ds->odometry();
  if (odometry_every > 0.0) {
    const double t0 = ds->stamp(first);
    odometry.erase(std::remove_if(odometry.begin(), odometry.end(),
                                  [&](const gridloc::OdometrySample& o) {
                                    const double since = o.stamp - t0 - odometry_every;
                                    return since >= 0.0 &&
                                           std::fmod(since, odometry_every) < odometry_length;
                                  }),
                   odometry.end());
  }
  gridloc::LocalizerOptions options = gridloc::LocalizerOptionsFor(*ds);
  gridloc::MotionModelOptions motion_options;
  const std::string stated = args.count("stated-noise") ? args["stated-noise"] : "auto";
  if (stated != "auto" && stated != "on" && stated != "off")
    Fail("--stated-noise must be auto, on or off");
  const bool stated_noise =
      stated == "on" || (stated == "auto" && gridloc::StatesAny(ds->sensor_noise()));
  if (stated_noise) gridloc::UseStatedNoise(*ds, &motion_options, &options);
  gridloc::MotionModel motion(odometry, ds->imu(), motion_options);
  if (args.count("synthetic-odometry")) motion = SyntheticMotion(*ds, args["synthetic-odometry"]);
  options.method = gridloc::ParseLocalizerMethod(method);
  options.check_integrity = OnOff(args, "integrity", true);
  options.fuse_lidar_odometry = OnOff(args, "lidar-odometry", false);
  gridloc::cli::ParseLidarImageFlags(args, "lidar-", &options.lidar_odometry);
  if (args.count("background-submaps"))
    options.background_submaps = gridloc::ParseBackgroundSubmaps(args["background-submaps"]);
  if (args.count("tracking-search"))
    options.tracking_search = gridloc::ParseTrackingSearch(args["tracking-search"]);
  // The pipeline reads and weighs every scan ahead; an outage's scans are not to be matched.
  const bool pipelined =
      gridloc::UsesFramePipeline(args.count("pipeline")
                                     ? gridloc::ParseFramePipelineChoice(args["pipeline"])
                                     : gridloc::FramePipelineChoice::kAuto,
                                 options.method, std::thread::hardware_concurrency()) &&
      outage_every == 0;
  options.faults = faults;
  gridloc::Localizer loc(engine, maps, ds->DefaultWeighting(), motion, options);
  if (args.count("init")) {
    loc.Reset(init, ds->stamp(first), sxy, syaw);
    loc.UseGps(ds->gps());  // for relocalization when lost
  } else {
    if (ds->gps().empty())
      Fail("localize: the dataset has no GPS; give the initial pose with --init \"x y yaw\"");
    loc.StartFromGps(ds->gps());
  }
  std::printf("backend: %s (%s)\ndataset: %s (%s, scans %d:%d), map %s, method %s%s\n",
              engine.backend_name().c_str(), engine.routing_summary().c_str(), ds->path().c_str(),
              ds->kind().c_str(), first, last, args["map"].c_str(), method.c_str(),
              options.check_integrity ? "" : " (no integrity check)");

  gridloc::Trajectory estimate;
  std::vector<double> ms, weight_ms, submap_ms, score_ms, fmt_ms;
  int lost = 0, degraded = 0, initializing = 0, attempts = 0;
  // Map matches (fmt, fused): refused ones, and of the injected faults how many were refused.
  int rejected = 0, injected = 0, injected_rejected = 0, good = 0, good_rejected = 0;
  int gps_fused = 0, lidar_fused = 0, lidar_refused = 0;
  std::map<std::string, std::vector<double>> kernel_ms;  // per kernel, per frame that ran it
  double init_ms = 0.0;
  const auto start = std::chrono::steady_clock::now();
  auto last_print = start;
  // The frame pipeline: scan k + 1 read and weighted on a worker (with its own engine, the
  // weighting stage's backend) while scan k is matched; off: one scan after the other. Same
  // frames either way (gridloc::UsesFramePipeline says when it pays).
  std::unique_ptr<gridloc::FramePipeline> pipeline;
  if (pipelined)
    pipeline = std::make_unique<gridloc::FramePipeline>(
        *ds, loc,
        gridloc::EngineOptions{engine.stage_backend_kind(gridloc::Stage::kWeighting),
                               args["device"], "device"},
        first, last);
  std::FILE* frame_log = nullptr;
  if (args.count("frame-log")) {
    frame_log = std::fopen(args["frame-log"].c_str(), "w");
    if (frame_log == nullptr) Fail("localize: cannot write " + args["frame-log"]);
    std::fprintf(
        frame_log,
        "frame,stamp,status,points,candidates,search_nodes,field_rebuilt,weight_ms,"
        "submap_ms,score_ms,"
        "fmt_ms,total_ms,kernel_ms,sigma_m,sigma_deg,match_x,match_y,match_yaw,match_points,"
        "match_refused,residual_m,cusum_m,gyro_bias_deg_s,odometry_scale\n");
  }
  for (int k = first; k < last; ++k) {
    if (rate > 0.0)
      std::this_thread::sleep_until(
          start + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                      std::chrono::duration<double>((ds->stamp(k) - ds->stamp(first)) / rate)));
    gridloc::FrameResult r;
    const int since = k - first - outage_every;
    if (outage_every > 0 && since >= 0 && since % outage_every < outage_length) {
      gridloc::WeightedScan none;
      none.stamp = ds->stamp(k);
      r = loc.Process(none);
    } else if (pipeline) {
      pipeline->Next(&r);
    } else {
      gridloc::Scan scan = ds->ReadScan(k);
      scan.stamp = ds->stamp(k);
      r = loc.Process(scan);
    }
    lost += r.status == gridloc::TrackStatus::kLost;
    degraded += r.status == gridloc::TrackStatus::kDegraded;
    attempts += r.init_attempted;
    gps_fused += r.gps_fused;
    lidar_fused += r.lidar_odometry_fused;
    lidar_refused += r.lidar_odometry_refused;
    if (method == "ml") {
      rejected += r.status == gridloc::TrackStatus::kDegraded;
    } else if (r.fmt.points > 0) {  // a map match was made
      rejected += r.match_rejected;
      (r.fault_injected ? injected : good) += 1;
      (r.fault_injected ? injected_rejected : good_rejected) += r.match_rejected;
    }
    if (frame_log) {
      double kernel_ms = 0.0;
      for (const gridloc::KernelTime& t : r.kernels) kernel_ms += t.ms;
      // The pose's reported 1-sigma: along the position covariance's major axis, and in heading.
      const Eigen::Matrix2d pos = 0.5 * (r.covariance.topLeftCorner<2, 2>() +
                                         r.covariance.topLeftCorner<2, 2>().transpose());
      const double sigma_m = std::sqrt(
          std::max(Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(pos, Eigen::EigenvaluesOnly)
                       .eigenvalues()
                       .maxCoeff(),
                   0.0));
      const double sigma_deg = std::sqrt(std::max(r.covariance(2, 2), 0.0)) * 180.0 / M_PI;
      std::fprintf(frame_log,
                   "%d,%.6f,%s,%lld,%lld,%lld,%d,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.4f,%.4f,", k,
                   r.stamp, gridloc::TrackStatusName(r.status), static_cast<long long>(r.points),
                   static_cast<long long>(r.candidates), static_cast<long long>(r.search_nodes),
                   r.field_rebuilt ? 1 : 0, r.weight_ms, r.submap_ms, r.score_ms, r.fmt_ms,
                   r.total_ms, kernel_ms, sigma_m, sigma_deg);
      if (r.fmt.points > 0)  // the map match of fmt or fused, and its integrity check
        std::fprintf(frame_log, "%.4f,%.4f,%.6f,%d,%d,%.4f,%.4f,", r.fmt.pose.x, r.fmt.pose.y,
                     r.fmt.pose.yaw, r.fmt.points, r.match_rejected ? 1 : 0, r.integrity.residual_m,
                     r.integrity.g_m);
      else
        std::fprintf(frame_log, ",,,0,,,,");
      std::fprintf(frame_log, "%.5f,%.6f\n", loc.yaw_rate_bias() * 180.0 / M_PI,
                   loc.odometry_scale());
    }
    if (r.init_attempted) init_ms += r.total_ms;
    if (r.status == gridloc::TrackStatus::kInitializing) {
      ++initializing;  // no pose yet: not in the trajectory
    } else {
      ms.push_back(r.total_ms);
      weight_ms.push_back(r.weight_ms);
      submap_ms.push_back(r.submap_ms);
      score_ms.push_back(r.score_ms);
      fmt_ms.push_back(r.fmt_ms);
      for (const gridloc::KernelTime& t : r.kernels) kernel_ms[t.kernel].push_back(t.ms);
    }
    const auto now = std::chrono::steady_clock::now();
    if (now - last_print > std::chrono::milliseconds(500) || k + 1 == last) {
      last_print = now;
      std::fprintf(stderr, "\rlocalize: %d/%d frames, %s   ", k - first + 1, last - first,
                   gridloc::TrackStatusName(r.status));
    }
    if (r.init_attempted)
      std::fprintf(
          stderr,
          "\rlocalize: frame %d: initialization %s in %.0f ms (submap + pyramid %.0f, "
          "search %.0f: %lld nodes, %lld of %lld candidates, %d headings, %lld points)%s%s\n",
          k, r.status == gridloc::TrackStatus::kTracking ? "accepted" : "refused", r.total_ms,
          r.submap_ms, r.score_ms, static_cast<long long>(r.init.nodes_scored),
          static_cast<long long>(r.init.leaves_scored), static_cast<long long>(r.init.exhaustive),
          r.init.num_angles, static_cast<long long>(r.init.points), r.reason.empty() ? "" : ": ",
          r.reason.c_str());
    if (r.status == gridloc::TrackStatus::kInitializing) continue;
    gridloc::StampedPose p;
    p.stamp = r.stamp;
    p.T.linear() = Eigen::AngleAxisd(r.pose.yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    p.T.translation() = Eigen::Vector3d(r.pose.x, r.pose.y, 0.0);
    estimate.push_back(p);
  }
  std::fprintf(stderr, "\n");
  if (frame_log && std::fclose(frame_log) != 0) Fail("localize: writing the frame log failed");
  gridloc::WriteTum(estimate, args["out"]);
  if (args.count("kitti-out")) gridloc::WriteKittiPoses(estimate, args["kitti-out"]);

  gridloc::JsonReport report;
  if (ds->has_poses()) {
    gridloc::Trajectory truth;
    for (int k = first; k < last; ++k) truth.push_back({ds->stamp(k), ds->T_map_sensor(k)});
    if (estimate.empty()) Fail("localize: never initialized, no pose to evaluate");
    const gridloc::EvaluationResult e = gridloc::Evaluate(estimate, truth, {});
    gridloc::AddEvaluationKeys(e, &report);
    std::printf(
        "translation error: mean %.3f m, median %.3f m, RMSE %.3f m; lateral mean %.3f m, "
        "longitudinal mean %.3f m; rotation mean %.3f deg; %lld frames over 0.5 m\n",
        e.translation_mean_m, e.translation_median_m, e.translation_rmse_m, e.lateral_mean_m,
        e.longitudinal_mean_m, e.rotation_mean_deg, static_cast<long long>(e.frames_over_0_5m));
  } else {
    report.Set("frames", static_cast<int64_t>(estimate.size()));
  }
  report.Set("initializing_frames", initializing);
  report.Set("init_attempts", attempts);
  report.Set("init_ms_total", init_ms);
  report.Set("lost_frames", lost);
  report.Set("degraded_frames", degraded);
  report.Set("rejected_matches", rejected);
  if (method != "ml") {
    report.Set("gps_fixes_fused", gps_fused);
    if (options.fuse_lidar_odometry) {
      report.Set("lidar_odometry_fused", lidar_fused);
      report.Set("lidar_odometry_refused", lidar_refused);
    }
    report.Set("matches_good", good);
    report.Set("matches_good_rejected", good_rejected);
    if (args.count("inject-faults")) {
      report.Set("faults_injected", injected);
      report.Set("faults_rejected", injected_rejected);
    }
  }
  report.Set("ms_per_frame_median", Percentile(ms, 0.5));
  report.Set("ms_per_frame_p99", Percentile(ms, 0.99));
  report.Set("ms_per_frame_max", Percentile(ms, 1.0));
  // Per-stage median and p99 over the frames with a pose (wall time, ms).
  for (const auto& [name, v] : {std::pair{"weight", &weight_ms}, std::pair{"submap", &submap_ms},
                                std::pair{"score", &score_ms}, std::pair{"fmt", &fmt_ms}}) {
    report.Set(std::string(name) + "_ms_median", Percentile(*v, 0.5));
    report.Set(std::string(name) + "_ms_p99", Percentile(*v, 0.99));
  }
  // Per kernel, the median and p99 of its device time over the frames that ran it.
  for (const auto& [kernel, v] : kernel_ms) {
    report.Set("kernel_" + kernel + "_ms_median", Percentile(v, 0.5));
    report.Set("kernel_" + kernel + "_ms_p99", Percentile(v, 0.99));
  }
  report.Set("submaps_built", loc.fields_built());
  report.Set("submaps_started_in_background", loc.background_builds());
  report.Set("background_submaps", gridloc::BackgroundSubmapsName(loc.submap_building()));
  report.Set("tracking_search", gridloc::TrackingSearchName(options.tracking_search));
  report.Set("backend", engine.backend_kind());
  report.Set("scoring_backend", engine.stage_backend_kind(gridloc::Stage::kScoring));
  report.Set("routing", engine.routing_summary());
  report.Set("pipeline", pipeline ? "on" : "off");
  report.Set("stated_noise", stated_noise ? "on" : "off");
  report.Set("rate", rate);
  report.Set("method", method);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  report.Set("wall_s", s);  // reading the scans included
  report.Set("frames_per_s", estimate.size() / s);
  report.Write(args["report"]);
  if (options.fuse_lidar_odometry && method != "ml")
    std::printf("lidar odometry: %d frames fused, %d registrations refused by the gate\n",
                lidar_fused, lidar_refused);
  std::printf(
      "frames: %zu with a pose in %.1f s (%.1f frames/s), %d initializing (%d attempts, %.0f "
      "ms), %d degraded, %d lost; ms per frame median %.1f, p99 %.1f\nwrote %s and %s\n",
      estimate.size(), s, estimate.size() / s, initializing, attempts, init_ms, degraded, lost,
      Percentile(ms, 0.5), Percentile(ms, 0.99), args["out"].c_str(), args["report"].c_str());
  return 0;
}
