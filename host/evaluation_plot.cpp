// PNG plot of evaluation errors along the route (Guo Fig. 8 style) with OpenCV: one panel per
// quantity, axes, ticks and labels drawn with cv::putText.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "gridloc/error.hpp"
#include "gridloc/evaluation.hpp"

namespace gridloc {
namespace {

// A "nice" tick step (1, 2 or 5 times a power of ten) giving about `n` ticks over `range`.
double NiceStep(double range, int n) {
  const double raw = range / std::max(1, n);
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  const double m = raw / p;
  return (m < 1.5 ? 1.0 : m < 3.5 ? 2.0 : m < 7.5 ? 5.0 : 10.0) * p;
}

std::string Label(double v, double step) {
  char buf[32];
  const int decimals = step >= 1.0 ? 0 : static_cast<int>(std::ceil(-std::log10(step) - 1e-9));
  std::snprintf(buf, sizeof(buf), "%.*f", decimals, std::abs(v) < step * 1e-6 ? 0.0 : v);
  return buf;
}

void DrawPanel(cv::Mat& img, const cv::Rect& area, const std::string& title,
               const std::vector<double>& xs, const std::vector<double>& ys,
               const std::string& xlabel, const cv::Scalar& colour) {
  const int left = 80, right = 20, top = 28, bottom = 42;
  const cv::Rect plot(area.x + left, area.y + top, area.width - left - right,
                      area.height - top - bottom);
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  const cv::Scalar black(0, 0, 0), grid(220, 220, 220);

  double x0 = *std::min_element(xs.begin(), xs.end()), x1 = *std::max_element(xs.begin(), xs.end());
  if (!(x1 > x0)) x1 = x0 + 1.0;
  double y0 = std::min(0.0, *std::min_element(ys.begin(), ys.end()));
  double y1 = std::max(0.0, *std::max_element(ys.begin(), ys.end()));
  // At least 1 mm / 0.001 deg of range: rounding noise of a perfect estimate is not magnified
  // into a full-height signal with unreadable tick labels.
  if (!(y1 - y0 > 2e-3)) {
    const double mid = 0.5 * (y0 + y1);
    y0 = std::min(y0, mid - 1e-3);
    y1 = std::max(y1, mid + 1e-3);
  }
  const double pad = 0.05 * (y1 - y0);
  y0 -= y0 < 0.0 ? pad : 0.0;
  y1 += pad;
  const auto px = [&](double x) {
    return plot.x + static_cast<int>(std::lround((x - x0) / (x1 - x0) * (plot.width - 1)));
  };
  const auto py = [&](double y) {
    return plot.y + plot.height - 1 -
           static_cast<int>(std::lround((y - y0) / (y1 - y0) * (plot.height - 1)));
  };

  // Ticks, grid lines and labels.
  const double xs_step = NiceStep(x1 - x0, 8), ys_step = NiceStep(y1 - y0, 4);
  for (double t = std::ceil(x0 / xs_step) * xs_step; t <= x1 + 1e-9 * xs_step; t += xs_step) {
    const int x = px(t);
    cv::line(img, {x, plot.y}, {x, plot.y + plot.height - 1}, grid, 1);
    cv::line(img, {x, plot.y + plot.height - 1}, {x, plot.y + plot.height + 4}, black, 1);
    const std::string s = Label(t, xs_step);
    int base = 0;
    const cv::Size sz = cv::getTextSize(s, font, 0.4, 1, &base);
    cv::putText(img, s, {x - sz.width / 2, plot.y + plot.height + 18}, font, 0.4, black, 1,
                cv::LINE_AA);
  }
  for (double t = std::ceil(y0 / ys_step) * ys_step; t <= y1 + 1e-9 * ys_step; t += ys_step) {
    const int y = py(t);
    cv::line(img, {plot.x, y}, {plot.x + plot.width - 1, y}, grid, 1);
    cv::line(img, {plot.x - 4, y}, {plot.x, y}, black, 1);
    const std::string s = Label(t, ys_step);
    int base = 0;
    const cv::Size sz = cv::getTextSize(s, font, 0.4, 1, &base);
    cv::putText(img, s, {plot.x - 8 - sz.width, y + sz.height / 2}, font, 0.4, black, 1,
                cv::LINE_AA);
  }
  if (y0 < 0.0 && y1 > 0.0)
    cv::line(img, {plot.x, py(0.0)}, {plot.x + plot.width - 1, py(0.0)}, {120, 120, 120}, 1);

  std::vector<cv::Point> pts;
  for (size_t i = 0; i < xs.size(); ++i) pts.emplace_back(px(xs[i]), py(ys[i]));
  if (pts.size() == 1)
    cv::circle(img, pts[0], 2, colour, cv::FILLED);
  else
    cv::polylines(img, pts, false, colour, 1, cv::LINE_AA);
  cv::rectangle(img, plot, black, 1);

  cv::putText(img, title, {plot.x, area.y + 19}, font, 0.5, black, 1, cv::LINE_AA);
  int base = 0;
  const cv::Size sz = cv::getTextSize(xlabel, font, 0.4, 1, &base);
  cv::putText(img, xlabel, {plot.x + plot.width - sz.width, area.y + area.height - 6}, font, 0.4,
              black, 1, cv::LINE_AA);
}

}  // namespace

void WriteErrorPlot(const EvaluationResult& result, const std::string& path,
                    const ErrorPlotOptions& options) {
  if (result.frames.empty())
    throw Error(ErrorCode::kInvalidArgument, "error plot: the evaluation has no frames");
  if (options.width < 200 || options.panel_height < 100 || options.width > 20000 ||
      options.panel_height > 5000)
    throw Error(ErrorCode::kInvalidArgument,
                "error plot: width must be in [200, 20000] and panel_height in [100, 5000]");
  std::vector<double> x, tr, lat, lon, yaw;
  for (const FrameError& e : result.frames) {
    x.push_back(options.x_is_distance ? e.distance_m : e.index);
    tr.push_back(e.translation_m);
    lat.push_back(e.lateral_m);
    lon.push_back(e.longitudinal_m);
    yaw.push_back(e.yaw_deg);
  }
  const std::string xlabel = options.x_is_distance ? "distance travelled [m]" : "frame";
  const int w = options.width, h = options.panel_height;
  cv::Mat img(4 * h, w, CV_8UC3, cv::Scalar(255, 255, 255));
  DrawPanel(img, {0, 0, w, h}, "translation error [m]", x, tr, xlabel, {40, 40, 200});
  DrawPanel(img, {0, h, w, h}, "lateral error [m] (+ left of the truth heading)", x, lat, xlabel,
            {160, 80, 0});
  DrawPanel(img, {0, 2 * h, w, h}, "longitudinal error [m] (+ ahead)", x, lon, xlabel, {0, 140, 0});
  DrawPanel(img, {0, 3 * h, w, h}, "heading error [deg]", x, yaw, xlabel, {140, 0, 140});
  bool ok = false;
  try {
    ok = cv::imwrite(path, img);
  } catch (const cv::Exception& e) {
    throw Error(ErrorCode::kIo, "cannot write " + path + ": " + e.what());
  }
  if (!ok) throw Error(ErrorCode::kIo, "cannot write " + path);
}

}  // namespace gridloc
