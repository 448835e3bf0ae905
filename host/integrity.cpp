// CUSUM and the map-match integrity monitor (Rohde §IV-C, eqs. 4-6).
#include "gridloc/integrity.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "gridloc/error.hpp"

namespace gridloc {
namespace {

void Require(bool ok, const std::string& message) {
  if (!ok) throw Error(ErrorCode::kInvalidArgument, "integrity: " + message);
}

bool NonNegative(double v) { return v >= 0.0 && std::isfinite(v); }

}  // namespace

const char* IntegrityVerdictName(IntegrityVerdict verdict) {
  switch (verdict) {
    case IntegrityVerdict::kAccepted:
      return "accepted";
    case IntegrityVerdict::kFirst:
      return "first";
    case IntegrityVerdict::kLowQuality:
      return "low quality";
    case IntegrityVerdict::kPositionAlarm:
      return "position alarm";
    case IntegrityVerdict::kHeadingAlarm:
      return "heading alarm";
  }
  return "?";
}

CusumTest::CusumTest(double h) : h_(h) {
  Require(h > 0.0 && std::isfinite(h), "CUSUM threshold h must be > 0");
}

double CusumTest::Peek(double s, double delta) const {
  Require(NonNegative(s) && NonNegative(delta), "CUSUM residual and drift must be finite, >= 0");
  return std::max(0.0, g_ + s - delta);  // Rohde eq. (5)
}

bool CusumTest::Add(double s, double delta, int64_t sample) {
  g_ = Peek(s, delta);
  if (g_ == 0.0) change_ = sample;
  const bool alarm = g_ > h_;  // Rohde eq. (6)
  if (alarm) alarm_ = sample;
  return alarm;
}

void CusumTest::Reset(int64_t sample) {
  g_ = 0.0;
  change_ = sample;
}

IntegrityMonitor::IntegrityMonitor(const IntegrityOptions& o)
    : options_(o), position_(o.h_m), heading_(o.h_rad) {
  Require(NonNegative(o.min_quality) && NonNegative(o.delta_m) && NonNegative(o.delta_rad) &&
              NonNegative(o.full_quality) && NonNegative(o.odometry_sigmas),
          "options must be finite and >= 0");
  Require(o.min_delta_fraction > 0.0 && o.min_delta_fraction <= 1.0,
          "min_delta_fraction must be in (0, 1]");
}

void IntegrityMonitor::Reset() {
  has_reference_ = false;
  position_.Reset(checked_);
  heading_.Reset(checked_);
}

void IntegrityMonitor::Reanchor(const Pose2& z, double stamp) {
  Require(std::isfinite(z.x) && std::isfinite(z.y) && std::isfinite(z.yaw) && std::isfinite(stamp),
          "non-finite reference match or stamp");
  has_reference_ = true;
  reference_ = z;
  reference_stamp_ = stamp;
  position_.Reset(checked_);
  heading_.Reset(checked_);
}

IntegrityCheck IntegrityMonitor::Check(const Pose2& z, double stamp, double quality,
                                       const Pose2& odometry, double odometry_sigma_m,
                                       double odometry_sigma_rad) {
  Require(std::isfinite(z.x) && std::isfinite(z.y) && std::isfinite(z.yaw) &&
              std::isfinite(stamp) && std::isfinite(quality),
          "non-finite match, stamp or quality");
  Require(std::isfinite(odometry.x) && std::isfinite(odometry.y) && std::isfinite(odometry.yaw) &&
              NonNegative(odometry_sigma_m) && NonNegative(odometry_sigma_rad),
          "non-finite odometry increment or negative sigma");
  const int64_t k = checked_++;
  IntegrityCheck c;
  c.sample = k;
  std::ostringstream why;
  why.precision(3);
  if (quality < options_.min_quality) {
    ++refused_;
    c.verdict = IntegrityVerdict::kLowQuality;
    why << "correlation " << quality << " < " << options_.min_quality;
    c.reason = why.str();
    return c;
  }
  if (!has_reference_) {
    c.verdict = IntegrityVerdict::kFirst;
    has_reference_ = true;
    reference_ = z;
    reference_stamp_ = stamp;
    position_.Reset(k);
    heading_.Reset(k);
    return c;
  }
  // Rohde eq. (4), with the match increment in the reference's frame.
  const Pose2 dz = RelativePlanar(reference_, z);
  c.residual_m = std::hypot(dz.x - odometry.x, dz.y - odometry.y);
  c.residual_rad = std::fabs(std::remainder(dz.yaw - odometry.yaw, 2.0 * M_PI));
  const double f = options_.full_quality > 0.0 ? std::clamp(quality / options_.full_quality,
                                                            options_.min_delta_fraction, 1.0)
                                               : 1.0;
  c.delta_m = f * options_.delta_m + options_.odometry_sigmas * odometry_sigma_m;
  c.delta_rad = f * options_.delta_rad + options_.odometry_sigmas * odometry_sigma_rad;
  c.g_m = position_.Peek(c.residual_m, c.delta_m);
  c.g_rad = heading_.Peek(c.residual_rad, c.delta_rad);
  if (c.g_m > position_.threshold() || c.g_rad > heading_.threshold()) {
    ++refused_;
    // A refused match changes neither the reference nor the statistics.
    const bool pos = c.g_m > position_.threshold();
    c.verdict = pos ? IntegrityVerdict::kPositionAlarm : IntegrityVerdict::kHeadingAlarm;
    c.change_sample = pos ? position_.change_sample() : heading_.change_sample();
    if (pos)
      why << "CUSUM position alarm: residual " << c.residual_m << " m, g " << c.g_m << " > "
          << position_.threshold();
    else
      why << "CUSUM heading alarm: residual " << c.residual_rad * 180.0 / M_PI << " deg, g "
          << c.g_rad * 180.0 / M_PI << " deg > " << heading_.threshold() * 180.0 / M_PI;
    c.reason = why.str();
    return c;
  }
  position_.Add(c.residual_m, c.delta_m, k);
  heading_.Add(c.residual_rad, c.delta_rad, k);
  reference_ = z;
  reference_stamp_ = stamp;
  c.verdict = IntegrityVerdict::kAccepted;
  return c;
}

}  // namespace gridloc
