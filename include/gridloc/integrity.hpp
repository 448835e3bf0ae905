// Integrity monitoring of map matches (Rohde §IV-C, eqs. 4-6; Gustafsson 2000): the increment
// between consecutive accepted map matches is compared with the odometry increment over the same
// interval; a CUSUM test on the residual alarms on a sudden jump or a creeping disagreement, and a
// correlation gate refuses weak matches. A refused match is not fused; the result says why.
#pragma once

#include <cmath>
#include <cstdint>
#include <string>

#include "gridloc/dataset.hpp"

namespace gridloc {

// One-sided CUSUM (Rohde eq. 5): g_k = max(0, g_{k-1} + s_k - delta_k); alarm when g_k > h.
// The change time is the last sample at which g was 0 (where the change began), the alarm time
// the sample at which g crossed h.
class CusumTest {
 public:
  // Throws Error(kInvalidArgument) for h <= 0 or non-finite values.
  explicit CusumTest(double h);

  // Adds residual s >= 0 with drift delta >= 0; true on alarm. The statistic is not changed by
  // an alarm (see Reset). Throws Error(kInvalidArgument) for a negative or non-finite s or delta.
  bool Add(double s, double delta, int64_t sample);
  // g_k as it would be after Add(s, delta), without adding.
  double Peek(double s, double delta) const;
  void Reset(int64_t sample);

  double statistic() const { return g_; }
  double threshold() const { return h_; }
  int64_t change_sample() const { return change_; }
  int64_t alarm_sample() const { return alarm_; }  // -1 before the first alarm

 private:
  double h_;
  double g_ = 0.0;
  int64_t change_ = 0;
  int64_t alarm_ = -1;
};

struct IntegrityOptions {
  // Correlation gate: a match whose quality (the FMT translation peak, Rohde's correlation
  // coefficient; or the ML measurement of eq. 10) is below this is refused outright.
  // Calibration in gridloc/localizer.hpp (LocalizerOptions::integrity).
  double min_quality = 0.0;
  // Residual s_k (Rohde eq. 4) of the position, metres, and of the heading, radians, each with
  // its CUSUM: drift delta (the residual a good match may have) and threshold h.
  double delta_m = 0.05;
  double h_m = 0.2;
  double delta_rad = 0.2 * M_PI / 180.0;
  double h_rad = 1.0 * M_PI / 180.0;
  // The drift is lowered for weak matches: delta_k = delta * clamp(quality / full_quality, f, 1)
  // with f = min_delta_fraction (Rohde: "delta is lowered when the correlation is low").
  double full_quality = 0.0;  // 0: never lowered
  double min_delta_fraction = 0.5;
  // The odometry's own uncertainty over the interval widens the drift: delta_k also gets
  // odometry_sigmas times the increment's standard deviation, so that a long gap between
  // accepted matches (larger odometry error) does not alarm by itself.
  double odometry_sigmas = 3.0;
};

// Why a match was refused, or kAccepted.
enum class IntegrityVerdict { kAccepted, kFirst, kLowQuality, kPositionAlarm, kHeadingAlarm };
const char* IntegrityVerdictName(IntegrityVerdict verdict);

struct IntegrityCheck {
  IntegrityVerdict verdict = IntegrityVerdict::kAccepted;
  bool accepted() const {
    return verdict == IntegrityVerdict::kAccepted || verdict == IntegrityVerdict::kFirst;
  }
  std::string reason;         // empty when accepted
  double residual_m = 0.0;    // s_k of the position
  double residual_rad = 0.0;  // s_k of the heading
  double g_m = 0.0;           // CUSUM statistics after this match (before any reset)
  double g_rad = 0.0;
  double delta_m = 0.0;  // the drifts used
  double delta_rad = 0.0;
  // Check indices (0 = the first Check since construction): this one, and on an alarm the last
  // one at which the alarming statistic was 0 (where the disagreement began).
  int64_t sample = 0;
  int64_t change_sample = -1;
  // Accepted against a reference its caller re-anchored the monitor on (Reanchor), not the last
  // accepted match (Localizer: a lost track's match that agrees with the previous refused one).
  bool reanchored = false;
};

// The monitor of one track. Each match z_k (map frame) is checked against the last accepted one
// z_j and the odometry increment u from t_j to t_k (in the frame of the pose at t_j):
//   s_k = |(z_k (-) z_j) - u|, position and heading separately,
// where (-) is the relative pose in z_j's frame (Rohde eq. 4 written for poses). A refused match
// leaves z_j and the statistics as they were, so that one wrong match does not poison the next
// comparison; an accepted one advances z_j.
class IntegrityMonitor {
 public:
  // Throws Error(kInvalidArgument) for negative or non-finite options or non-positive
  // thresholds.
  explicit IntegrityMonitor(const IntegrityOptions& options = {});

  // Forgets the reference match: the next match is accepted as kFirst (unless below the gate).
  void Reset();
  // Makes `z` at `stamp` the reference with the statistics at 0, as if it had been accepted
  // first (the caller has its own reason to trust it; Localizer: a lost track's refused match
  // that the next one agrees with). Not counted as a check.
  void Reanchor(const Pose2& z, double stamp);
  // Checks the match `z` at `stamp` with the quality described above; `odometry` is the increment
  // from the last accepted match's stamp to `stamp` (x, y, yaw), `odometry_sigma_m` and
  // `odometry_sigma_rad` its standard deviations. An accepted match becomes the reference.
  IntegrityCheck Check(const Pose2& z, double stamp, double quality, const Pose2& odometry,
                       double odometry_sigma_m, double odometry_sigma_rad);

  bool has_reference() const { return has_reference_; }
  const Pose2& reference() const { return reference_; }
  double reference_stamp() const { return reference_stamp_; }
  const IntegrityOptions& options() const { return options_; }
  int64_t checked() const { return checked_; }
  int64_t refused() const { return refused_; }

 private:
  IntegrityOptions options_;
  CusumTest position_;
  CusumTest heading_;
  bool has_reference_ = false;
  Pose2 reference_;
  double reference_stamp_ = 0.0;
  int64_t checked_ = 0;
  int64_t refused_ = 0;
};

}  // namespace gridloc
