// Reader of CARMEN 2D laser logs (.log/.clf, plain, gzip or bzip2): the parsed log (FLASER scans,
// ODOM records) and the Dataset over it (kind "carmen"), one scan per FLASER record.
#pragma once

#include <Eigen/Geometry>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "gridloc/dataset.hpp"
#include "gridloc/types.hpp"
#include "gridloc/weighting.hpp"

namespace gridloc {

// One FLASER record: `FLASER num_readings [range_readings] x y theta odom_x odom_y odom_theta
// ipc_timestamp ipc_hostname logger_timestamp`.
struct CarmenLaserRecord {
  int line = 0;               // 1-based line in the (decompressed) log
  std::vector<float> ranges;  // metres; beam i points at CarmenBeamAngle(i, ranges.size())
  // Pose of the laser in the log's world frame (metres, radians): SLAM-corrected in a corrected
  // log, else odometry (plus the laser's mounting offset).
  Pose2 laser_pose;
  Pose2 odom_pose;                // the robot's odometry pose, world frame of the odometry
  double ipc_timestamp = 0.0;     // seconds (UNIX time), as written
  double logger_timestamp = 0.0;  // seconds since the logger started, as written
  // Seconds: ipc_timestamp repaired and made non-decreasing (see CarmenLog); the scan index
  // k when the log has no clock.
  double stamp = 0.0;
};

// One ODOM record: `ODOM x y theta tv rv accel ipc_timestamp ipc_hostname logger_timestamp`.
struct CarmenOdomRecord {
  int line = 0;
  Pose2 pose;          // odometry frame: metres, radians
  double tv = 0.0;     // translational velocity, m/s
  double rv = 0.0;     // rotational velocity, rad/s
  double accel = 0.0;  // m/s^2
  double ipc_timestamp = 0.0;
  double logger_timestamp = 0.0;
  double stamp = 0.0;  // as CarmenLaserRecord::stamp (0 without a clock)
};

// A whole CARMEN log in memory.
//
// Lines: FLASER and ODOM records are parsed and checked (every field present, finite numbers,
// 1 <= num_readings <= kMaxReadings, nothing after logger_timestamp). PARAM lines are kept in
// `params` (name -> value, last one wins) and counted; comment lines (`#`) and empty lines are
// counted and skipped. Every other message (NEFF, SYNC, RLASER, TRUEPOS, ROBOTLASER1,
// RAWLASER1, ...) is skipped and counted by name in `skipped`; a line whose first word is not a
// message name (upper-case letters, digits, '_', '-') is an error. Any malformed line is Error(kIo)
// naming the file, the 1-based line and what is wrong.
//
// Time: stamps are the ipc_timestamp (the publisher's clock when the message was sent; logger
// timestamps come from the receiving logger and lag it by the transport). Each message type is
// checked on its own, in file order:
//   * Some logs (intel.clf) wrote the microseconds without zero padding and were later
//     reformatted to six decimals, e.g. 577.994310 for 577.099431. Where a stamp steps back,
//     the records before it are re-read that way (dropping trailing zeros of the decimals)
//     when that puts the whole run in order after a record that is in order as written;
//     `stamps_repaired` counts them, ipc_timestamp keeps the written value.
//   * A step back of up to kMaxBackwardStep seconds that remains (intel.clf: one scan 0.70 s
//     early) is tolerated, counted in `stamps_out_of_order` and clamped (stamp = the largest
//     stamp so far); a larger one is Error(kIo) naming both lines.
//   * A log whose FLASER ipc_timestamps are all 0 has no clock (the corrected Freiburg log: its
//     ODOM stamps are filler such as 3.65796e-86): then nothing is checked, scan k gets stamp k
//     (seconds, a placeholder that keeps stamps increasing) and ODOM stamps are 0.
struct CarmenLog {
  static constexpr int kMaxReadings = 65536;
  static constexpr double kMaxBackwardStep = 1.0;  // seconds

  std::string path;
  std::vector<CarmenLaserRecord> lasers;  // FLASER, in file order
  std::vector<CarmenOdomRecord> odom;     // ODOM, in file order
  std::map<std::string, std::string> params;
  std::map<std::string, int> skipped;  // message name -> lines skipped
  int param_lines = 0;
  int comment_lines = 0;
  int lines = 0;  // lines read, empty ones included

  bool has_clock = true;        // false when every FLASER ipc_timestamp is 0
  int stamps_repaired = 0;      // unpadded-microsecond stamps repaired (FLASER and ODOM)
  int stamps_out_of_order = 0;  // small steps back tolerated and clamped
  // Whether the FLASER laser poses are a SLAM-corrected trajectory (trusted): the file name
  // contains "corrected" (the Radish convention, as freiburg-campus-corrected.log) or the log
  // holds NEFF records (the effective sample size GMapping writes into the logs it corrects).
  // Otherwise they are odometry. May be overridden before building a CarmenDataset.
  bool poses_corrected = false;
  // Readings at or above this are not returns (metres). SICK LMS logs (any reading >= 81.83)
  // mark no echo, dazzle etc. with the reserved values 81.83..81.91 (8183..8191 cm): 81.825.
  // Otherwise the largest reading when at least 1% of readings (and at least 100) have it (a
  // sensor that reports its maximum for no return), else infinity (every positive reading is a
  // return).
  float no_return_m = 0.0f;

  // Reads a log: plain text, gzip or bzip2, told apart by their first bytes (not by extension).
  // Throws Error(kIo) for a missing file, a corrupt or truncated compressed stream, a malformed
  // line, time going backwards, or a log without FLASER records.
  static CarmenLog Read(const std::string& path);
  // Parses log text held in memory; `name` stands in for the path in messages and in the
  // corrected-poses rule.
  static CarmenLog Parse(const std::string& text, const std::string& name);
};

// Bearing of beam i of n in the laser frame, radians, counter-clockwise from x (forward): the
// scan runs from the right (-pi/2) to the left. Even n (180, 360): the sensor's 1 or 0.5 deg
// step from -90 deg, the last beam short of +90 (-90 + i * 180 / n deg); odd n (181, 361): both
// ends measured (-90 + i * 180 / (n - 1) deg). The same convention as CARMEN's own guess for
// FLASER messages, and the data agree: on freiburg-campus-corrected (n = 360) the mean
// nearest-neighbour distance between scans 1-5 apart that turned by more than 15 deg, in the
// corrected poses, is 0.1547 m with 180/n (NN under 1 m; median 0.1201 m) against 0.1562 m
// with 180/(n-1) (median 0.1224 m) and 0.1552 m centred (-89.75 deg first); of the steps
// 0.495..0.505 deg and starts -90.5..-89.5 deg tried, 0.500 deg from -90.00 deg fits best.
// Consecutive scans alone barely tell them apart (0.6248 vs 0.6256 m mean over all points), as
// both scans share the error. The indoor logs (odometry poses only) cannot tell them apart.
double CarmenBeamAngle(int i, int n);

// True for names that look like CARMEN logs: ending in .log or .clf, optionally followed by .gz
// or .bz2 (case-insensitive). OpenDataset dispatches on this; the content decides the format.
bool IsCarmenLogPath(const std::string& path);

// A CARMEN log as a Dataset: scan k is FLASER record k.
class CarmenDataset : public Dataset {
 public:
  // Throws Error(kInvalidInput) for a log without FLASER records.
  explicit CarmenDataset(CarmenLog log);

  std::string kind() const override { return "carmen"; }
  const std::string& path() const override { return log_.path; }
  int size() const override { return static_cast<int>(log_.lasers.size()); }
  double stamp(int k) const override;
  // Scan k in the laser frame (x forward, y left, z = 0): one point per reading r with
  // 0 < r < no_return_m, at CarmenBeamAngle, in beam order; intensity 0, ring field all 0.
  // Error(kInvalidArgument) for k out of range.
  Scan ReadScan(int k) const override;
  // The log's poses_corrected.
  bool has_poses() const override { return log_.poses_corrected; }
  // Laser pose k (x, y, theta; z = 0) in the corrected map frame; Error(kInvalidInput) for a
  // log whose poses are odometry.
  Eigen::Isometry3d T_map_sensor(int k) const override;
  // Planar beam with the ring field, every return vertical (all_points_vertical; no ring
  // compression, no normals), range 0.1 m .. no_return_m (81.825 m for SICK logs; the largest
  // reading + 1 m when no_return_m is infinite), and 4 azimuth bins per beam step over 360 deg
  // (2880 for 0.5 deg beams), so neighbouring beams never share a range-image column.
  WeightingOptions DefaultWeighting() const override;
  // From ODOM records: distance_m = path length of the odometry poses (sum of |dp|, so it never
  // decreases; fr079 logs tv < 0 where its poses do not move back), speed_mps = tv. Empty when
  // the log has no ODOM records, no clock, or corrected poses (a corrected log's ODOM poses are
  // re-anchored to the corrected pose at every scan: not wheel odometry).
  const std::vector<OdometrySample>& odometry() const override { return odometry_; }

  // FLASER laser pose k as written (odometry in raw logs): metres, radians. Error(kInvalidArgument)
  // for k out of range.
  Pose2 laser_pose(int k) const;
  const CarmenLog& log() const { return log_; }

 private:
  const CarmenLaserRecord& Record(int k) const;

  CarmenLog log_;
  std::vector<OdometrySample> odometry_;
  std::map<int, std::vector<std::pair<float, float>>> directions_;  // n -> (cos, sin) per beam
  float max_reading_ = 0.0f;
  int max_readings_ = 0;
};

// CarmenLog::Read(path) as a Dataset.
std::unique_ptr<Dataset> OpenCarmenLog(const std::string& path);

}  // namespace gridloc
