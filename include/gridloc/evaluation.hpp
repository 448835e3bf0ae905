// Trajectory evaluation against ground truth (ALGORITHMS.md "Evaluation"): timestamp association,
// per-frame translation / lateral / longitudinal / heading errors, aggregates, JSON report, plots.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "gridloc/trajectory.hpp"

namespace gridloc {

struct EvaluationOptions {
  enum class Association {
    // Truth interpolated at the estimate's stamp: linearly in x, y and (along the shorter arc)
    // yaw between the two truth poses around it, when they are at most `max_gap_s` apart. An
    // estimate stamp outside the truth's time span, or inside a longer gap, matches the nearest
    // truth pose only if that is within `tolerance_s`.
    kInterpolate,
    // The nearest truth stamp, when it is within `tolerance_s`.
    kNearest,
  };
  Association association = Association::kInterpolate;
  double tolerance_s = 0.02;  // >= 0
  double max_gap_s = 1.0;     // > 0; interpolation only between truth poses this close in time
};

// The errors of one estimated pose. Only the horizontal part is evaluated: positions are (x, y)
// of the map frame and headings the yaw of the pose's x axis (atan2(R10, R00)).
struct FrameError {
  int index = 0;               // position in the estimate trajectory
  double stamp = 0.0;          // the estimate's stamp (s)
  double time_offset_s = 0.0;  // truth stamp used - estimate stamp (0 when interpolated)
  double distance_m = 0.0;     // distance travelled along the truth up to this frame
  double translation_m = 0.0;  // |p_est - p_truth| in the plane
  // The error vector p_est - p_truth in the ground-truth heading frame: x along the heading
  // (longitudinal, + = ahead), y to its left (lateral, + = left).
  double longitudinal_m = 0.0;
  double lateral_m = 0.0;
  double yaw_deg = 0.0;  // yaw_est - yaw_truth wrapped to (-180, 180]
};

// Aggregates over the matched frames. "mean" is the mean of absolute values (the contract's
// convention) and "std" the population standard deviation of the same absolute values; the
// "signed" fields are the mean / std of the signed errors (a bias shows there).
struct EvaluationResult {
  std::vector<FrameError> frames;        // the matched frames, in estimate order
  int estimate_poses = 0;                // poses in the estimate
  std::vector<int> unmatched;            // estimate indices without a truth pose
  std::vector<double> unmatched_stamps;  // their stamps

  double translation_mean_m = 0.0, translation_std_m = 0.0, translation_median_m = 0.0;
  double translation_rmse_m = 0.0, translation_max_m = 0.0;
  double rotation_mean_deg = 0.0, rotation_std_deg = 0.0, rotation_median_deg = 0.0;
  double rotation_rmse_deg = 0.0, rotation_max_deg = 0.0;
  double rotation_signed_mean_deg = 0.0, rotation_signed_std_deg = 0.0;
  double lateral_mean_m = 0.0, lateral_std_m = 0.0, lateral_rmse_m = 0.0;
  double lateral_signed_mean_m = 0.0, lateral_signed_std_m = 0.0;
  double longitudinal_mean_m = 0.0, longitudinal_std_m = 0.0, longitudinal_rmse_m = 0.0;
  double longitudinal_signed_mean_m = 0.0, longitudinal_signed_std_m = 0.0;
  int frames_over_0_5m = 0;    // matched frames with translation error > 0.5 m
  double path_length_m = 0.0;  // truth distance between the first and last matched frame
};

// Associates every estimated pose with the truth (see EvaluationOptions) and computes the errors.
// Throws Error(kInvalidArgument) for an empty estimate or truth, truth stamps going backwards,
// non-finite stamps or poses, or bad options, and Error(kInvalidInput) when no estimated pose
// matches the truth in time (no overlap).
EvaluationResult Evaluate(const Trajectory& estimate, const Trajectory& truth,
                          const EvaluationOptions& options = {});

// A flat JSON object written by hand: keys in insertion order (a repeated key replaces the
// value), numbers in the shortest form that reads back to the same double, non-finite numbers
// written as null (JSON has no NaN), strings escaped.
class JsonReport {
 public:
  void Set(const std::string& key, double value);
  void Set(const std::string& key, int value) { SetInteger(key, value); }
  void Set(const std::string& key, int64_t value) { SetInteger(key, value); }
  void Set(const std::string& key, const std::string& value);
  void Set(const std::string& key, const char* value) { Set(key, std::string(value)); }
  void Set(const std::string& key, bool value);
  void SetNull(const std::string& key);
  void SetArray(const std::string& key, const std::vector<double>& values);

  std::string ToString() const;  // pretty-printed, one key per line, ends with a newline
  // Throws Error(kIo) when the file cannot be written.
  void Write(const std::string& path) const;

 private:
  void SetInteger(const std::string& key, int64_t value);
  void SetRaw(const std::string& key, std::string json);
  std::vector<std::pair<std::string, std::string>> entries_;  // key, JSON text of the value
};

// JSON text of a number as JsonReport writes it ("null" when not finite).
std::string JsonNumber(double value);

// The contract's report keys (DESIGN.md "Command-line contract": frames, translation_mean_m,
// ..., frames_over_0_5m) plus the extras: unmatched_frames, estimate_poses, the signed means /
// stds, rmse / median / max of rotation, path_length_m and the unmatched stamps (array).
void AddEvaluationKeys(const EvaluationResult& result, JsonReport* report);

struct ErrorPlotOptions {
  bool x_is_distance = true;  // x axis: distance travelled (m), else frame index
  int width = 1200;           // pixels
  int panel_height = 240;     // pixels per panel; the image is width x 4 * panel_height
};

// Errors along the route as a PNG like Guo Fig. 8: four stacked panels (translation, lateral,
// longitudinal, heading), each with axes, ticks, tick labels and a title. Throws
// Error(kInvalidArgument) for a result without frames or a size under 200 x 100 pixels per
// panel, Error(kIo) when the file cannot be written.
void WriteErrorPlot(const EvaluationResult& result, const std::string& path,
                    const ErrorPlotOptions& options = {});

}  // namespace gridloc
