// Wheel odometry and IMU yaw rate synthesized from a dataset's trusted poses, with configured
// errors (scale error and white noise of the distance, bias and white noise of the gyro), for
// logs that have poses but no motion sensors (the corrected Freiburg CARMEN log) or for
// controlled experiments. The streams are laid out so that MotionModel reproduces every pose
// increment between scans exactly when the errors are zero.
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

#include "gridloc/dataset.hpp"

namespace gridloc {

// Errors of the synthesized sensors. Per step between consecutive scans (true signed arc length
// L, true yaw change dtheta, duration dt):
//   odometry distance = L (1 + distance_scale_error) + N(0, distance_noise_m_per_sqrt_m^2 |L|)
//   integrated yaw    = dtheta + gyro_bias_rad_s dt + N(0, gyro_noise_rad_per_sqrt_s^2 dt)
// The scale error and the bias are constant over the log; the white noise is drawn per step from
// std::mt19937_64(seed), so the same options give the same streams.
struct SyntheticOdometryOptions {
  double distance_scale_error = 0.01;           // 1 %: the encoders over-count by this fraction
  double distance_noise_m_per_sqrt_m = 0.005;   // 5 mm of white noise over 1 m (var 2.5e-5 m^2/m)
  double gyro_bias_rad_s = 0.2 * M_PI / 180.0;  // 0.2 deg/s: a calibrated MEMS gyro
  double gyro_noise_rad_per_sqrt_s = 0.02 * M_PI / 180.0;  // angle random walk, 0.02 deg/sqrt(s)
  // Samples of both streams are at most this far apart (s). MotionModel treats a gap longer
  // than MotionModelOptions::max_sample_gap_s (0.25 s by default) as missing data, and the
  // Freiburg log's placeholder clock puts scans 1 s apart.
  double max_sample_spacing_s = 0.1;
  uint64_t seed = 1;
};

struct SyntheticOdometry {
  std::vector<OdometrySample> odometry;  // cumulative signed distance from the first scan
  std::vector<ImuSample> imu;            // yaw rate (rad/s), bias and noise included
  double path_length_m = 0.0;            // sum of |L| over the steps (true, without errors)
  int steps = 0;                         // steps between scans with distinct stamps
  int reversed_steps = 0;                // steps driven backwards (negative distance)
  int merged_scans = 0;                  // scans skipped for sharing the previous scan's stamp
  // The largest heading correction (rad) of a step the arc does not explain (see below).
  double max_alignment_rad = 0.0;
};

// Synthesizes both streams from planar poses (map frame: metres, radians) at `stamps` (seconds,
// non-decreasing; one pose per stamp).
//
// Each step between consecutive scans becomes an arc of constant speed and yaw rate: the yaw
// change dtheta = WrapAngle(yaw1 - yaw0), and the chord from position 0 to 1 of length c taken
// as the arc's chord, so the signed arc length is L = +-c / sinc(dtheta / 2). The sign is that
// of the displacement projected on the arc's mid-heading yaw0 + dtheta / 2: negative when the
// vehicle reverses. Where the chord does not point along that mid-heading (by the angle a: a
// sideways part of the step that no arc explains, such as SLAM corrections or a sensor mounted
// off the axle turning on the spot), the step becomes three phases: an in-place turn by a over
// the first 10 % of its time, the arc, and an in-place turn by -a over the last 10 %; the
// distance does not change during the turns. Integrating the streams with MotionModel (which
// interpolates both linearly and integrates the yaw rate by trapezoids) then gives every pose
// increment between scans: the yaw change up to rounding, the position to well under a
// micrometre (a few micrometres per step with UNIX-time stamps). The yaw rate has an extra
// sample just before each change of rate (a millionth of a sub-step, or 16 units in the last
// place of the stamp, before it), and each rate is set so that the ramp between the two samples
// is part of its integral. Between samples the path is the arc, so the streams can also be queried
// between scans. Scans sharing the previous scan's stamp are skipped (no motion can happen in zero
// time); their poses are not used.
//
// Throws Error(kInvalidInput) for fewer than 2 poses, sizes that differ, non-finite poses or
// stamps, stamps that decrease, or all stamps equal; Error(kInvalidArgument) for options out of
// range (negative noise, a scale error <= -1, a spacing that is not > 0, non-finite values).
SyntheticOdometry SynthesizeOdometry(const std::vector<double>& stamps,
                                     const std::vector<Pose2>& poses,
                                     const SyntheticOdometryOptions& options = {});

// The same from a dataset's trusted poses T_map_sensor(k) (x, y and the yaw of the rotation about
// z) at stamp(k), over every scan. Throws Error(kInvalidInput) for a dataset without trusted
// poses or with fewer than 2 scans, and whatever the overload above throws.
SyntheticOdometry SynthesizeOdometry(const Dataset& dataset,
                                     const SyntheticOdometryOptions& options = {});

}  // namespace gridloc
