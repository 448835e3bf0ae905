// Trajectory evaluation: timestamp association with the truth, per-frame errors in the truth's
// heading frame, aggregates, and the hand-written JSON report.
#include "gridloc/evaluation.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>

#include "gridloc/error.hpp"

namespace gridloc {
namespace {

constexpr double kPi = 3.14159265358979323846;

double Yaw(const Eigen::Isometry3d& T) { return std::atan2(T.linear()(1, 0), T.linear()(0, 0)); }

// Wraps an angle (radians) to (-pi, pi].
double Wrap(double a) {
  a = std::remainder(a, 2.0 * kPi);
  return a <= -kPi ? a + 2.0 * kPi : a;
}

bool Finite(const StampedPose& p) { return std::isfinite(p.stamp) && p.T.matrix().allFinite(); }

// A truth pose in the plane at some time.
struct PlanarPose {
  double x = 0.0, y = 0.0, yaw = 0.0, distance = 0.0, time_offset = 0.0;
};

struct Stats {
  double mean = 0.0, std = 0.0, rmse = 0.0, max = 0.0;
};

Stats Summarize(const std::vector<double>& v) {
  Stats s;
  double sum = 0.0, sq = 0.0;
  for (double x : v) {
    sum += x;
    sq += x * x;
    s.max = std::max(s.max, std::abs(x));
  }
  const double n = static_cast<double>(v.size());
  s.mean = sum / n;
  double var = 0.0;
  for (double x : v) var += (x - s.mean) * (x - s.mean);
  s.std = std::sqrt(var / n);
  s.rmse = std::sqrt(sq / n);
  return s;
}

double Median(std::vector<double> v) {
  const size_t m = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + m, v.end());
  if (v.size() % 2 == 1) return v[m];
  const double hi = v[m];
  return 0.5 * (hi + *std::max_element(v.begin(), v.begin() + m));
}

std::vector<double> Abs(std::vector<double> v) {
  for (double& x : v) x = std::abs(x);
  return v;
}

std::string Escape(const std::string& s) {
  std::string out = "\"";
  for (const char c : s) {
    switch (c) {
      case '"':
        out += "\\\"";
        break;
      case '\\':
        out += "\\\\";
        break;
      case '\n':
        out += "\\n";
        break;
      case '\t':
        out += "\\t";
        break;
      case '\r':
        out += "\\r";
        break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof(buf), "\\u%04x", static_cast<unsigned>(c));
          out += buf;
        } else {
          out += c;
        }
    }
  }
  return out + "\"";
}

}  // namespace

EvaluationResult Evaluate(const Trajectory& estimate, const Trajectory& truth,
                          const EvaluationOptions& options) {
  if (estimate.empty()) throw Error(ErrorCode::kInvalidArgument, "evaluate: the estimate is empty");
  if (truth.empty()) throw Error(ErrorCode::kInvalidArgument, "evaluate: the truth is empty");
  if (!(options.tolerance_s >= 0.0) || !std::isfinite(options.tolerance_s) ||
      !(options.max_gap_s > 0.0))
    throw Error(ErrorCode::kInvalidArgument,
                "evaluate: tolerance_s must be >= 0 and max_gap_s > 0");
  for (size_t i = 0; i < truth.size(); ++i) {
    if (!Finite(truth[i]))
      throw Error(ErrorCode::kInvalidArgument,
                  "evaluate: truth pose " + std::to_string(i) + " is not finite");
    if (i > 0 && truth[i].stamp < truth[i - 1].stamp)
      throw Error(ErrorCode::kInvalidArgument,
                  "evaluate: truth stamps go backwards at pose " + std::to_string(i));
  }
  for (size_t i = 0; i < estimate.size(); ++i)
    if (!Finite(estimate[i]))
      throw Error(ErrorCode::kInvalidArgument,
                  "evaluate: estimated pose " + std::to_string(i) + " is not finite");

  // Distance travelled along the truth at each truth pose.
  std::vector<double> dist(truth.size(), 0.0);
  for (size_t i = 1; i < truth.size(); ++i)
    dist[i] =
        dist[i - 1] + (truth[i].T.translation() - truth[i - 1].T.translation()).head<2>().norm();
  const auto at = [&](size_t i, double offset) {
    const Eigen::Vector3d t = truth[i].T.translation();
    return PlanarPose{t.x(), t.y(), Yaw(truth[i].T), dist[i], offset};
  };

  // The truth at stamp t, or false when there is none.
  const auto lookup = [&](double t, PlanarPose* out) {
    const auto it = std::lower_bound(truth.begin(), truth.end(), t,
                                     [](const StampedPose& p, double s) { return p.stamp < s; });
    const size_t hi = static_cast<size_t>(it - truth.begin());  // first stamp >= t
    // Nearest candidate.
    size_t best = hi < truth.size() ? hi : truth.size() - 1;
    if (hi > 0 && (hi == truth.size() || t - truth[hi - 1].stamp <= truth[hi].stamp - t))
      best = hi - 1;
    const double offset = truth[best].stamp - t;
    if (options.association == EvaluationOptions::Association::kInterpolate && hi > 0 &&
        hi < truth.size()) {
      const StampedPose& a = truth[hi - 1];
      const StampedPose& b = truth[hi];
      const double gap = b.stamp - a.stamp;
      if (gap <= options.max_gap_s) {
        const double f = gap > 0.0 ? (t - a.stamp) / gap : 0.0;
        const PlanarPose pa = at(hi - 1, 0.0), pb = at(hi, 0.0);
        out->x = pa.x + f * (pb.x - pa.x);
        out->y = pa.y + f * (pb.y - pa.y);
        out->yaw = Wrap(pa.yaw + f * Wrap(pb.yaw - pa.yaw));
        out->distance = pa.distance + f * (pb.distance - pa.distance);
        out->time_offset = 0.0;
        return true;
      }
    }
    if (hi < truth.size() && truth[hi].stamp == t) {
      *out = at(hi, 0.0);
      return true;
    }
    if (std::abs(offset) > options.tolerance_s) return false;
    *out = at(best, offset);
    return true;
  };

  EvaluationResult r;
  r.estimate_poses = static_cast<int>(estimate.size());
  for (size_t k = 0; k < estimate.size(); ++k) {
    PlanarPose g;
    if (!lookup(estimate[k].stamp, &g)) {
      r.unmatched.push_back(static_cast<int>(k));
      r.unmatched_stamps.push_back(estimate[k].stamp);
      continue;
    }
    const Eigen::Vector3d t = estimate[k].T.translation();
    const double ex = t.x() - g.x, ey = t.y() - g.y;
    const double c = std::cos(g.yaw), s = std::sin(g.yaw);
    FrameError e;
    e.index = static_cast<int>(k);
    e.stamp = estimate[k].stamp;
    e.time_offset_s = g.time_offset;
    e.distance_m = g.distance;
    e.translation_m = std::hypot(ex, ey);
    e.longitudinal_m = c * ex + s * ey;
    e.lateral_m = -s * ex + c * ey;
    e.yaw_deg = Wrap(Yaw(estimate[k].T) - g.yaw) * 180.0 / kPi;
    r.frames.push_back(e);
  }
  if (r.frames.empty())
    throw Error(ErrorCode::kInvalidInput,
                "evaluate: no estimated pose overlaps the truth in time (estimate " +
                    JsonNumber(estimate.front().stamp) + ".." + JsonNumber(estimate.back().stamp) +
                    " s, truth " + JsonNumber(truth.front().stamp) + ".." +
                    JsonNumber(truth.back().stamp) + " s)");

  std::vector<double> tr, rot, lat, lon;
  double dmin = r.frames.front().distance_m, dmax = dmin;
  for (const FrameError& e : r.frames) {
    tr.push_back(e.translation_m);
    rot.push_back(e.yaw_deg);
    lat.push_back(e.lateral_m);
    lon.push_back(e.longitudinal_m);
    if (e.translation_m > 0.5) ++r.frames_over_0_5m;
    dmin = std::min(dmin, e.distance_m);
    dmax = std::max(dmax, e.distance_m);
  }
  r.path_length_m = dmax - dmin;
  const Stats st = Summarize(tr);
  r.translation_mean_m = st.mean;
  r.translation_std_m = st.std;
  r.translation_rmse_m = st.rmse;
  r.translation_max_m = st.max;
  r.translation_median_m = Median(tr);

  const Stats ra = Summarize(Abs(rot)), rs = Summarize(rot);
  r.rotation_mean_deg = ra.mean;
  r.rotation_std_deg = ra.std;
  r.rotation_rmse_deg = ra.rmse;
  r.rotation_max_deg = ra.max;
  r.rotation_median_deg = Median(Abs(rot));
  r.rotation_signed_mean_deg = rs.mean;
  r.rotation_signed_std_deg = rs.std;

  const Stats la = Summarize(Abs(lat)), ls = Summarize(lat);
  r.lateral_mean_m = la.mean;
  r.lateral_std_m = la.std;
  r.lateral_rmse_m = la.rmse;
  r.lateral_signed_mean_m = ls.mean;
  r.lateral_signed_std_m = ls.std;

  const Stats oa = Summarize(Abs(lon)), os = Summarize(lon);
  r.longitudinal_mean_m = oa.mean;
  r.longitudinal_std_m = oa.std;
  r.longitudinal_rmse_m = oa.rmse;
  r.longitudinal_signed_mean_m = os.mean;
  r.longitudinal_signed_std_m = os.std;
  return r;
}

std::string JsonNumber(double value) {
  if (!std::isfinite(value)) return "null";
  if (value == 0.0) return "0";  // also -0
  char buf[64];
  const auto res = std::to_chars(buf, buf + sizeof(buf), value);
  return std::string(buf, res.ptr);
}

void JsonReport::SetRaw(const std::string& key, std::string json) {
  for (auto& e : entries_)
    if (e.first == key) {
      e.second = std::move(json);
      return;
    }
  entries_.emplace_back(key, std::move(json));
}

void JsonReport::Set(const std::string& key, double value) { SetRaw(key, JsonNumber(value)); }
void JsonReport::SetInteger(const std::string& key, int64_t value) {
  SetRaw(key, std::to_string(value));
}
void JsonReport::Set(const std::string& key, const std::string& value) {
  SetRaw(key, Escape(value));
}
void JsonReport::Set(const std::string& key, bool value) { SetRaw(key, value ? "true" : "false"); }
void JsonReport::SetNull(const std::string& key) { SetRaw(key, "null"); }
void JsonReport::SetArray(const std::string& key, const std::vector<double>& values) {
  std::string s = "[";
  for (size_t i = 0; i < values.size(); ++i) s += (i ? ", " : "") + JsonNumber(values[i]);
  SetRaw(key, s + "]");
}

std::string JsonReport::ToString() const {
  std::string s = "{";
  for (size_t i = 0; i < entries_.size(); ++i)
    s += (i ? ",\n  " : "\n  ") + Escape(entries_[i].first) + ": " + entries_[i].second;
  return s + (entries_.empty() ? "}\n" : "\n}\n");
}

void JsonReport::Write(const std::string& path) const {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) throw Error(ErrorCode::kIo, "cannot write report " + path);
  f << ToString();
  f.flush();
  if (!f) throw Error(ErrorCode::kIo, "failed writing report " + path);
}

void AddEvaluationKeys(const EvaluationResult& r, JsonReport* report) {
  JsonReport& j = *report;
  j.Set("frames", static_cast<int>(r.frames.size()));
  j.Set("translation_mean_m", r.translation_mean_m);
  j.Set("translation_std_m", r.translation_std_m);
  j.Set("translation_median_m", r.translation_median_m);
  j.Set("translation_rmse_m", r.translation_rmse_m);
  j.Set("rotation_mean_deg", r.rotation_mean_deg);
  j.Set("lateral_mean_m", r.lateral_mean_m);
  j.Set("lateral_std_m", r.lateral_std_m);
  j.Set("longitudinal_mean_m", r.longitudinal_mean_m);
  j.Set("longitudinal_std_m", r.longitudinal_std_m);
  j.Set("frames_over_0_5m", r.frames_over_0_5m);
  // Extras.
  j.Set("estimate_poses", r.estimate_poses);
  j.Set("unmatched_frames", static_cast<int>(r.unmatched.size()));
  j.Set("translation_max_m", r.translation_max_m);
  j.Set("rotation_std_deg", r.rotation_std_deg);
  j.Set("rotation_median_deg", r.rotation_median_deg);
  j.Set("rotation_rmse_deg", r.rotation_rmse_deg);
  j.Set("rotation_max_deg", r.rotation_max_deg);
  j.Set("rotation_signed_mean_deg", r.rotation_signed_mean_deg);
  j.Set("rotation_signed_std_deg", r.rotation_signed_std_deg);
  j.Set("lateral_rmse_m", r.lateral_rmse_m);
  j.Set("lateral_signed_mean_m", r.lateral_signed_mean_m);
  j.Set("lateral_signed_std_m", r.lateral_signed_std_m);
  j.Set("longitudinal_rmse_m", r.longitudinal_rmse_m);
  j.Set("longitudinal_signed_mean_m", r.longitudinal_signed_mean_m);
  j.Set("longitudinal_signed_std_m", r.longitudinal_signed_std_m);
  j.Set("path_length_m", r.path_length_m);
  j.SetArray("unmatched_stamps", r.unmatched_stamps);
}

}  // namespace gridloc
