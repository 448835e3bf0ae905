// PNG rendering of grids and trajectories with OpenCV.
#include "gridloc/render.hpp"

#include <algorithm>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "gridloc/error.hpp"

namespace gridloc {

void WriteGridPng(const Grid& grid, const std::string& path,
                  const std::vector<TrajectoryOverlay>& overlays, const RenderOptions& options) {
  const GridGeometry& g = grid.geometry();
  const int longest = std::max(g.width, g.height);
  const int factor = std::max(
      1, (longest + std::max(1, options.max_pixels) - 1) / std::max(1, options.max_pixels));
  const int w = (g.width + factor - 1) / factor, h = (g.height + factor - 1) / factor;
  cv::Mat grey(h, w, CV_8UC1, cv::Scalar(0));
  for (int iy = 0; iy < g.height; ++iy) {
    uint8_t* row = grey.ptr<uint8_t>(h - 1 - iy / factor);  // +y up
    const uint8_t* v = &grid.value()[static_cast<size_t>(iy) * g.width];
    for (int ix = 0; ix < g.width; ++ix) row[ix / factor] = std::max(row[ix / factor], v[ix]);
  }
  cv::Mat img;
  cv::cvtColor(255 - grey, img, cv::COLOR_GRAY2BGR);
  const double px_per_m = 1.0 / (g.resolution * factor);
  for (const TrajectoryOverlay& o : overlays) {
    if (o.trajectory == nullptr || o.trajectory->size() < 1) continue;
    std::vector<cv::Point> pts;
    for (const StampedPose& p : *o.trajectory) {
      const Eigen::Vector3d t = p.T.translation();
      pts.emplace_back(static_cast<int>(std::lround((t.x() - g.origin_x) * px_per_m)),
                       static_cast<int>(std::lround(h - (t.y() - g.origin_y) * px_per_m)));
    }
    cv::polylines(img, pts, false, cv::Scalar(o.b, o.g, o.r), std::max(1, o.thickness), cv::LINE_8);
  }
  bool ok = false;
  try {
    ok = cv::imwrite(path, img);
  } catch (const cv::Exception& e) {
    throw Error(ErrorCode::kIo, "cannot write " + path + ": " + e.what());
  }
  if (!ok) throw Error(ErrorCode::kIo, "cannot write " + path);
}

}  // namespace gridloc
