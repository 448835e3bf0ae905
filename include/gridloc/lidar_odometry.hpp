// LiDAR odometry by Fourier-Mellin registration of consecutive scans (Rohde §IV-B): each scan's
// weighted points within a radius become a coarse image around the sensor (ImageFromCloud), which
// is registered against the previous scan's image (FmtRegister: rotation, then translation, no
// motion model); the increments compose into a trajectory. A registration whose correlation
// peak is too low, or whose increment is implausibly large, is rejected and the caller's
// fallback increment (wheel odometry, or zero) is used instead.
#pragma once

#include <string>

#include "gridloc/dataset.hpp"
#include "gridloc/spectral.hpp"
#include "gridloc/types.hpp"
#include "gridloc/weighting.hpp"

namespace gridloc {

class Engine;

struct LidarOdometryOptions {
  double resolution = 0.3;  // metres per pixel (Rohde: 0.3 m)
  int image_size = 256;     // pixels per side, a power of two (256 at 0.3 m: +-38.4 m)
  double max_range = 30.0;  // points farther from the sensor (in the plane) are left out
  // Each point's weight times (r / max_range)^range_exponent, r its distance from the sensor in
  // the plane. A wall's points lie r dtheta apart along it (r^2 dtheta / d along a wall parallel
  // to the path at distance d), so an image of the weights fades with the distance from the
  // sensor, and that fading moves with the sensor: it correlates best unmoved, and pulled the
  // registrations towards no motion. On the small simulated run (600 steps of 0.1 s, `gridloc
  // odometry` against the truth, bilinear splats), exponent 0 / 0.5 / 1 / 1.5 / 2: the steps
  // along the path -0.0146 / -0.0026 / +0.0043 / +0.0045 / +0.0012 m off on average (std 0.028 /
  // 0.022 / 0.018 / 0.017 / 0.019 m), across it 0.014 / 0.010 / 0.006 / 0.008 / 0.011 m std,
  // and 8 / 9 / 0 / 0 / 0 registrations a step off (1.5-1.7 m for 0.8 m, between walls along
  // the path). On the 45 KITTI pairs exponent 1 takes the median error from 0.014 to 0.010 m and
  // the peaks of unrelated scans from 0.13-0.32 to 0.08-0.12. 0: the weights as they are.
  double range_exponent = 1.0;
  // The points splatted by a Gaussian of splat_sigma pixels (ImageFromCloud), 0: bilinearly. A
  // bilinear splat's response is separable, so the magnitude spectra carry an axis-aligned
  // pattern that does not turn with the scene and pulled the rotation towards zero: turns were
  // registered 1.1 % short (small run), 0.5 % (large run). With the range weighting, splats of
  // 0 / 0.5 / 0.7 / 1.0 px on the small run: turns 1.1 / 0.8 / 0.0 / 3.0 % short, drift 2.31 /
  // 1.73 / 0.59 / 16 % (1.56 % unweighted and bilinear; at 1 px the splat's band, 0.16 cycles
  // per pixel, meets the correlation's low-pass and the rotations fail). On the large run (10.3
  // km) exponent 1 with 0.7 px against neither: drift 2.83 against 3.36 %, pair errors median
  // 0.010 against 0.017 m, steps more than 0.1 m off 127 against 453 of 14 390, turns 0.1 %
  // against 0.5 % short; the drift left is single steps turned > 0.5 deg off (97, in the fields).
  double splat_sigma = 0.7;
  // Rejection: a registration is degraded when the translation correlation's peak is below
  // min_peak, or the increment exceeds max_step_m / max_step_yaw (the FMT tells theta from
  // theta + pi by a correlation test that can fail; a flipped or wild match is a huge step). Peaks
  // measured: at least 0.74 for consecutive KITTI scans, 0.08 to 0.11 for scans of different
  // KITTI sequences (tests/integration/test_kitti_odometry.cpp; 0.66 and 0.13 to 0.32 with the
  // images unweighted and bilinear, range_exponent and splat_sigma 0).
  double min_peak = 0.4;
  double max_step_m = 5.0;    // per scan (180 km/h at 10 Hz)
  double max_step_yaw = 0.5;  // radians per scan
  // The registration. Its low-pass is 0.15 cycles per pixel: 0.5 cycles per metre at 0.3 m, the
  // cut-off that PhaseCorrelationOptions' default 0.05 gives on 0.1 m grids (on generated street
  // pairs, with FmtOptions' other defaults, it cut the worst error from 0.12 m / 0.29 deg at 0.05
  // to 0.015 m / 0.15 deg). No Hann window: the points within max_range already fill a disc
  // inside the image, and the window's axis-aligned spectrum does not rotate with the content,
  // pulling the polar peak towards zero rotation. The rotation is the polar correlation's sub-pixel
  // peak over 1024 angles, unrefined: the translation-peak refinement biased straight stretches by
  // +0.2 deg per scan. On the small simulated run (435 m) the heading error at the end is 21 deg
  // with the FmtOptions defaults (and this low-pass), 1.2 deg with these.
  FmtOptions fmt = [] {
    FmtOptions f;
    f.correlation.lowpass_sigma = 0.15;
    f.correlation.apodize = false;
    f.angles = 1024;
    f.refine_steps = 0;
    return f;
  }();
};

// The planar motion from the previous scan to this one, in the previous sensor frame (x forward,
// y left, yaw counter-clockwise): the current sensor pose is prev * (dx, dy, dyaw).
struct OdometryStep {
  double stamp = 0.0;
  bool first = false;     // the first scan: no previous image, no increment
  bool degraded = false;  // the registration was rejected; `increment` is the fallback
  std::string reason;     // why degraded
  Pose2 increment;        // used for the trajectory
  Pose2 registered;       // what the registration gave (also when rejected)
  Registration registration;
  int points = 0;   // weighted points within max_range
  Pose2 pose;       // the composed sensor pose after this scan
  double ms = 0.0;  // weighting, image and registration
};

class LidarOdometry {
 public:
  // Throws Error(kInvalidArgument) for a non-power-of-two or out-of-range image size, a
  // non-positive resolution, range or step bound, a range_exponent or splat_sigma outside [0, 4],
  // or a negative min_peak.
  LidarOdometry(const Engine& engine, const WeightingOptions& weighting,
                const LidarOdometryOptions& options = {}, const Pose2& start = {});

  // Weights the scan, images it and registers it against the previous one. `fallback` is the
  // increment used when the registration is rejected (e.g. wheel odometry over the interval).
  // Throws Error (from the weighting) for invalid scans, and Error(kInvalidInput) for a scan
  // without a weighted point within max_range, or a non-finite fallback.
  OdometryStep Process(const Scan& scan, const Pose2& fallback = {});
  // The same for a cloud weighted already (sensor frame) at `stamp`; `ms` leaves the weighting out.
  OdometryStep Process(const WeightedCloud& cloud, double stamp, const Pose2& fallback = {});

  // The image of a weighted cloud (sensor frame) as Process makes it: points within max_range,
  // the sensor at pixel (image_size / 2, image_size / 2), x right, y up.
  Image MakeImage(const WeightedCloud& cloud, int* points = nullptr) const;
  // The increment (previous sensor frame) that a registration of the current image (moving)
  // against the previous one (reference) means.
  Pose2 IncrementFrom(const Registration& registration) const;

  const Pose2& pose() const { return pose_; }
  int scans() const { return scans_; }
  const LidarOdometryOptions& options() const { return options_; }

 private:
  const Engine& engine_;
  WeightingOptions weighting_;
  LidarOdometryOptions options_;
  GridGeometry geometry_;
  Image previous_;
  Pose2 pose_;
  int scans_ = 0;
};

}  // namespace gridloc
