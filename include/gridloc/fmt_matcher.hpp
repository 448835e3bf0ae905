// Map matching by Fourier-Mellin registration (Rohde §IV-A): the current scan's weighted points,
// placed at the predicted pose, become an image on the map's lattice; the submap around the
// prediction, masked to the disc the scan can see, is the reference; FmtRegister gives the
// rotation and translation that correct the prediction, and the shape of the correlation peak
// gives the match's covariance.
#pragma once

#include <Eigen/Core>
#include <cmath>

#include "gridloc/dataset.hpp"
#include "gridloc/grid.hpp"
#include "gridloc/map_manager.hpp"
#include "gridloc/spectral.hpp"

namespace gridloc {

class Engine;

struct FmtMatchOptions {
  // The images: image_size pixels per side at the map's resolution, centred on the prediction
  // (512 at 0.1 m: +-25.6 m). Points farther than max_range_m from the sensor are left out.
  int image_size = 512;
  double max_range_m = 25.0;
  // The prediction's error bound: the translation peak is sought within +-max_shift_m, the
  // rotation within fmt.max_rotation (0 for either: anywhere, by the polar step).
  double max_shift_m = 1.5;
  // The map image: the cell value M (kValue) or the weight sum; limited to the disc of
  // max_range_m around the prediction, with a raised-cosine border taper_m wide, so that the
  // reference holds what a scan from there can see (an overlap-aware correlation: structure
  // beyond the scan's reach would correlate with nothing, and its spectrum would blur the
  // rotation peak).
  GridChannel map_channel = GridChannel::kWeight;
  double taper_m = 3.0;
  // The scan is drawn (DrawCloud) at every rotation the registration tries, with a Gaussian
  // splat of splat_sigma cells (FmtRegister's RotatedImageFn): resampled from one image, the
  // rotation stayed near the prediction's (on the large simulated run, from predictions 0.3 deg
  // off in heading, the matches corrected 0.13 deg of it), and in a field with 20-180 points per
  // scan its heading drifted 2.4 deg off with the prediction, reported as tracking at 0.5-0.76 m
  // off. Drawn bilinearly instead, each rotation's image differs by its points' sub-cell
  // positions and the translation peak's height is noisy across rotations: the small run's
  // heading median was 0.025 deg against 0.018 deg with 0.7 (0.020 deg at 0.4, 0.019 at 1.0).
  // Where the registration runs on halved images (the default), the scan is drawn at half size
  // instead, in cells of twice the size with the splat widened by the halving's variance
  // (FmtRegister's drawn halves), and at full size once per match for POMF's scale: on the large
  // simulated run's first 1 500 frames the same errors to 1e-4 m and 1e-4 deg in 0.85-0.9 of
  // the FMT stage's time (bench/RESULTS.md).
  double splat_sigma = 0.7;
  // The registration (see gridloc/spectral.hpp). No Hann window: both images are discs already
  // (the window's fixed, axis-aligned spectrum would pull the rotation towards 0). Measured on
  // the small simulated run (tests/integration/test_fmt_matching.cpp, 30 frames, predictions up
  // to 0.5 m and 1 deg off): SPOMF on cell values M, low-pass 0.05: median error 0.057 m /
  // 0.112 deg; SPOMF on weight sums: 0.018 m / 0.051 deg; POMF on weight sums, low-pass 0.1:
  // 0.009 m / 0.026 deg (p90 0.018 m / 0.10 deg). The polar step (any rotation) locked onto the
  // 90 deg symmetry of the street grid in 10 of 30 frames, hence the bounded rotation, and
  // without a bounded shift 3 of 30 matches jumped to repeated facades 11-27 m away.
  FmtOptions fmt = [] {
    FmtOptions f;
    f.correlation.apodize = false;
    f.correlation.cross_power = CrossPower::kPomf;
    f.correlation.lowpass_sigma = 0.1;
    // The low-pass cut at 0.24 cycles per pixel (2.4 sigma) lets the correlation surfaces be
    // decimated (PhaseCorrelationOptions::decimate_surface): on the first 2 000 frames of the
    // large simulated run the FMT stage took 14.2 instead of 24.4 ms at the median, for a median
    // error of 0.0102 m / 0.0165 deg against 0.0100 m / 0.0162 deg with the Gaussian's whole
    // band (bench/RESULTS.md).
    f.correlation.lowpass_cutoff = 0.24;
    f.angles = 1024;
    f.max_rotation = 1.0 * M_PI / 180.0;
    f.rotation_step = 0.25 * M_PI / 180.0;
    f.refine_steps = 2;
    return f;
  }();
  // Covariance from the peak shape: the position covariance is
  //   position_scale * res^2 * (-H / peak)^-1 / psr^2
  // with H the translation peak's second differences (eigenvalues of -H / peak floored at
  // min_curvature per px^2), and the heading variance
  //   heading_scale * (-peak / rotation_curvature) / psr^2;
  // plus min_sigma_m^2 / min_sigma_rad^2: a tenth of a 0.1 m cell and about a quarter of the
  // rotation step of 1 024 angles (0.176 deg); at 0.005 m / 0.005 deg the small run's matches
  // had heading errors of 0.11-0.18 deg at sigmas of 0.008-0.012 deg (NEES p90 142).
  double position_scale = 1.0;
  double heading_scale = 1.0;
  double min_curvature = 1e-3;
  double min_sigma_m = 0.01;
  double min_sigma_rad = 0.05 * M_PI / 180.0;
  // The scan's structure: a match of N weighted points (FmtMatch::points) is no better than
  // points_sigma_m / N^0.75 per axis and points_sigma_rad / N in heading, added in quadrature to
  // the peak-shape terms above. The peak shape alone made the sparsest matches the most
  // confident (a thin image has a sharp, lonely peak: its PSR rose from 46 at >= 1 600 points
  // to 255 below 50). On the large simulated run 17 % of the matches were then off by more than
  // 3 sigma, and 95 % of those below 50 points (median error 0.22 m / 0.72 deg at a sigma of
  // 0.005 m / 0.006 deg). The median errors there follow 2.3 m / N^0.75 and 15 deg / N. With
  // these values and the floors above, 0.7 % of the positions and 0.2 % of the headings lie
  // beyond 3 sigma (a 2D Gaussian: 1.1 %; bench/RESULTS.md). 0 leaves the term out.
  double points_sigma_m = 3.0;
  double points_sigma_rad = 30.0 * M_PI / 180.0;
};

struct FmtMatch {
  Pose2 pose;                                                // the matched sensor pose (map frame)
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Identity();  // (x, y, yaw), map frame
  Registration registration;  // of the scan image (moving) against the map image (reference)
  int points = 0;             // weighted points within max_range_m
  double map_mass = 0.0;      // sum of the masked map image
};

// The scan's structure term of a registration of `points` weighted points (FmtMatchOptions::
// points_sigma_m and points_sigma_rad; the localizer correlates this term of fmt's matches, and
// its LiDAR odometry takes the same law):
// sigma_m / N^0.75 per axis and sigma_rad / N in heading, N at least 1.
struct StructureSigma {
  double m = 0.0;    // metres per axis
  double rad = 0.0;  // heading
};
StructureSigma ScanStructureSigma(int points, double sigma_m, double sigma_rad);

// The corrected pose from a registration of a scan image rendered at `prediction` against the
// map image of `geometry` (see MatchFmt). Exposed for tests.
Pose2 PoseFromRegistration(const Registration& registration, const Pose2& prediction,
                           const GridGeometry& geometry);
// The image window of MatchFmt: image_size cells on the lattice of `lattice`, centred on (x, y).
GridGeometry FmtWindow(const GridGeometry& lattice, double x, double y, int image_size);

// Registers the weighted cloud (sensor frame) placed at `prediction` against `submap` (any
// lattice-aligned grid around the prediction; cells outside it count as empty). Throws
// Error(kInvalidArgument) for bad options or a non-finite prediction, and Error(kInvalidInput)
// when the cloud has no point within max_range_m or the masked map image is empty (nothing to
// match: the caller reports a degraded frame).
FmtMatch MatchFmt(const Engine& engine, const WeightedCloud& cloud, const Grid& submap,
                  const Pose2& prediction, const FmtMatchOptions& options = {});
// The same on a submap's cell values and weight sums (MapManager::SubmapCellValues with weight
// sums: what the localizer keeps of a submap for fmt and fused, 5 bytes per cell instead of a
// Grid's 21); the weight channel needs its weight sums.
FmtMatch MatchFmt(const Engine& engine, const WeightedCloud& cloud, const SubmapValues& submap,
                  const Pose2& prediction, const FmtMatchOptions& options = {});

}  // namespace gridloc
