// Wheel odometry and IMU yaw rate synthesized from trusted poses: each step between scans as an
// arc (plus in-place turns for the part no arc explains), the configured errors drawn per step,
// and sample streams laid out so that MotionModel integrates them back to the poses.
#include "gridloc/synthetic_odometry.hpp"

#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>
#include <string>

#include "gridloc/error.hpp"
#include "gridloc/motion_model.hpp"

namespace gridloc {
namespace {

// Share of a step's time each in-place turn takes when the chord is off the arc's mid-heading.
constexpr double kTurnShare = 0.1;
// Chords shorter than this (m) count as standing still: no direction, no alignment turn.
constexpr double kStandstill = 1e-9;
// Chords this close (rad) to the arc's mid-heading need no alignment turns.
constexpr double kAligned = 1e-9;
// The sample just before a change of yaw rate lies this share of a sub-step before it.
constexpr double kRampShare = 1e-6;

double Sinc(double x) { return std::fabs(x) < 1e-6 ? 1.0 - x * x / 6.0 : std::sin(x) / x; }

// One piece of constant speed and yaw rate: the measured distance and yaw change over [t0, t1].
struct Phase {
  double t0 = 0.0, t1 = 0.0;
  double distance = 0.0;  // m, errors included
  double yaw = 0.0;       // rad, errors included
};

void CheckOptions(const SyntheticOdometryOptions& o) {
  auto require = [](bool ok, const std::string& what) {
    if (!ok) throw Error(ErrorCode::kInvalidArgument, "SynthesizeOdometry: " + what);
  };
  require(std::isfinite(o.distance_scale_error) && o.distance_scale_error > -1.0,
          "distance_scale_error must be finite and > -1");
  require(std::isfinite(o.distance_noise_m_per_sqrt_m) && o.distance_noise_m_per_sqrt_m >= 0.0,
          "distance_noise_m_per_sqrt_m must be finite and >= 0");
  require(std::isfinite(o.gyro_bias_rad_s), "gyro_bias_rad_s must be finite");
  require(std::isfinite(o.gyro_noise_rad_per_sqrt_s) && o.gyro_noise_rad_per_sqrt_s >= 0.0,
          "gyro_noise_rad_per_sqrt_s must be finite and >= 0");
  require(std::isfinite(o.max_sample_spacing_s) && o.max_sample_spacing_s > 0.0,
          "max_sample_spacing_s must be finite and > 0");
}

[[noreturn]] void BadInput(const std::string& what) {
  throw Error(ErrorCode::kInvalidInput, "SynthesizeOdometry: " + what);
}

}  // namespace

SyntheticOdometry SynthesizeOdometry(const std::vector<double>& stamps,
                                     const std::vector<Pose2>& poses,
                                     const SyntheticOdometryOptions& options) {
  CheckOptions(options);
  if (stamps.size() != poses.size())
    BadInput(std::to_string(stamps.size()) + " stamps for " + std::to_string(poses.size()) +
             " poses");
  if (poses.size() < 2) BadInput("needs at least 2 poses, got " + std::to_string(poses.size()));
  for (size_t k = 0; k < poses.size(); ++k) {
    if (!std::isfinite(stamps[k]) || !std::isfinite(poses[k].x) || !std::isfinite(poses[k].y) ||
        !std::isfinite(poses[k].yaw))
      BadInput("non-finite pose or stamp at scan " + std::to_string(k));
    if (k > 0 && stamps[k] < stamps[k - 1]) {
      std::ostringstream m;
      m.precision(9);
      m << "stamps decrease at scan " << k << " (" << stamps[k - 1] << " s, then " << stamps[k]
        << " s)";
      BadInput(m.str());
    }
  }

  SyntheticOdometry out;
  // The scans used: the first of every run of equal stamps.
  std::vector<size_t> keys{0};
  for (size_t k = 1; k < poses.size(); ++k) {
    if (stamps[k] > stamps[keys.back()]) {
      keys.push_back(k);
    } else {
      ++out.merged_scans;
    }
  }
  if (keys.size() < 2) BadInput("every scan has the same stamp: no time to move in");

  // The steps as phases, with the errors drawn per step.
  std::mt19937_64 rng(options.seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<Phase> phases;
  for (size_t i = 0; i + 1 < keys.size(); ++i) {
    const Pose2& a = poses[keys[i]];
    const Pose2& b = poses[keys[i + 1]];
    const double t0 = stamps[keys[i]], t1 = stamps[keys[i + 1]], dt = t1 - t0;
    const double dyaw = WrapAngle(b.yaw - a.yaw);
    const double dx = b.x - a.x, dy = b.y - a.y, chord = std::hypot(dx, dy);
    const double mid = a.yaw + 0.5 * dyaw;
    double length = 0.0, align = 0.0;
    if (chord > kStandstill) {
      const bool reverse = dx * std::cos(mid) + dy * std::sin(mid) < 0.0;
      length = (reverse ? -chord : chord) / Sinc(0.5 * dyaw);
      align = WrapAngle(std::atan2(dy, dx) - mid - (reverse ? M_PI : 0.0));
      if (std::fabs(align) < kAligned) align = 0.0;
      out.reversed_steps += reverse;
    }
    out.path_length_m += std::fabs(length);
    out.max_alignment_rad = std::max(out.max_alignment_rad, std::fabs(align));
    ++out.steps;

    // Errors: drawn for every step (also standing still), so the streams of one seed do not
    // depend on where the vehicle stood.
    const double z_distance = normal(rng), z_gyro = normal(rng);
    const double distance =
        length * (1.0 + options.distance_scale_error) +
        options.distance_noise_m_per_sqrt_m * std::sqrt(std::fabs(length)) * z_distance;
    const double gyro_rate =
        options.gyro_bias_rad_s + options.gyro_noise_rad_per_sqrt_s / std::sqrt(dt) * z_gyro;

    if (align != 0.0) {
      const double ta = t0 + kTurnShare * dt, tb = t1 - kTurnShare * dt;
      phases.push_back({t0, ta, 0.0, align + gyro_rate * (ta - t0)});
      phases.push_back({ta, tb, distance, dyaw + gyro_rate * (tb - ta)});
      phases.push_back({tb, t1, 0.0, -align + gyro_rate * (t1 - tb)});
    } else {
      phases.push_back({t0, t1, distance, dyaw + gyro_rate * dt});
    }
  }

  // Sub-steps per phase, and the yaw rates from the last phase back: the rate of phase p holds
  // from its start to its ramp sample at t1 - ramp, then ramps linearly to the next phase's rate
  // at t1, so w (T - ramp) + ramp (w + w_next) / 2 = yaw.
  const size_t np = phases.size();
  std::vector<int> substeps(np);
  std::vector<double> ramp(np), rate(np);
  for (size_t p = 0; p < np; ++p) {
    const double T = phases[p].t1 - phases[p].t0;
    substeps[p] = std::max(1, static_cast<int>(std::ceil(T / options.max_sample_spacing_s - 1e-9)));
    // At least 16 units in the last place of the stamp (UNIX-time stamps have ~0.2 us), and the
    // width as the stamps represent it, which the rates below must integrate.
    const double t1 = phases[p].t1;
    const double ulp = std::nextafter(t1, HUGE_VAL) - t1;
    ramp[p] = t1 - (t1 - std::max(kRampShare * T / substeps[p], 16.0 * ulp));
  }
  for (size_t p = np; p-- > 0;) {
    const double T = phases[p].t1 - phases[p].t0;
    rate[p] = p + 1 == np ? phases[p].yaw / T
                          : (phases[p].yaw - 0.5 * ramp[p] * rate[p + 1]) / (T - 0.5 * ramp[p]);
  }

  double distance = 0.0;
  for (size_t p = 0; p < np; ++p) {
    const Phase& ph = phases[p];
    const double T = ph.t1 - ph.t0, speed = ph.distance / T;
    const int n = substeps[p];
    for (int j = 0; j < n; ++j) {
      const double t = j == 0 ? ph.t0 : ph.t0 + T * j / n;
      out.odometry.push_back({t, distance + ph.distance * j / n, speed});
      out.imu.push_back({t, rate[p]});
    }
    distance += ph.distance;
    if (p + 1 < np) out.imu.push_back({ph.t1 - ramp[p], rate[p]});
  }
  const Phase& last = phases.back();
  out.odometry.push_back({last.t1, distance, last.distance / (last.t1 - last.t0)});
  out.imu.push_back({last.t1, rate.back()});
  return out;
}

SyntheticOdometry SynthesizeOdometry(const Dataset& dataset,
                                     const SyntheticOdometryOptions& options) {
  if (!dataset.has_poses())
    throw Error(ErrorCode::kInvalidInput, "SynthesizeOdometry: dataset " + dataset.path() +
                                              " has no trusted poses to derive odometry from");
  if (dataset.size() < 2)
    throw Error(ErrorCode::kInvalidInput, "SynthesizeOdometry: dataset " + dataset.path() +
                                              " has " + std::to_string(dataset.size()) +
                                              " scans; odometry needs at least 2");
  std::vector<double> stamps(dataset.size());
  std::vector<Pose2> poses(dataset.size());
  for (int k = 0; k < dataset.size(); ++k) {
    const Eigen::Isometry3d T = dataset.T_map_sensor(k);
    const Eigen::Matrix3d R = T.rotation();
    stamps[k] = dataset.stamp(k);
    poses[k] = Pose2{T.translation().x(), T.translation().y(), std::atan2(R(1, 0), R(0, 0))};
  }
  return SynthesizeOdometry(stamps, poses, options);
}

}  // namespace gridloc
