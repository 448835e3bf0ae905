// PNG rendering of grids, tiled maps and trajectories with OpenCV.
#include "gridloc/render.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "gridloc/error.hpp"
#include "gridloc/map_store.hpp"

namespace gridloc {
namespace {

// An image of a lattice region: each pixel is the maximum value of `factor` x `factor` cells.
class Canvas {
 public:
  Canvas(const GridGeometry& region, int max_pixels) : region_(region) {
    const int longest = std::max(region.width, region.height);
    const int limit = std::max(1, max_pixels);
    factor_ = std::max(1, (longest + limit - 1) / limit);
    w_ = (region.width + factor_ - 1) / factor_;
    h_ = (region.height + factor_ - 1) / factor_;
    grey_ = cv::Mat(h_, w_, CV_8UC1, cv::Scalar(0));
  }

  // Draws the values of a grid on the same lattice (cells outside the region are ignored).
  void Add(const Grid& grid) {
    const GridGeometry& g = grid.geometry();
    const long ox = std::lround((g.origin_x - region_.origin_x) / region_.resolution);
    const long oy = std::lround((g.origin_y - region_.origin_y) / region_.resolution);
    for (int iy = 0; iy < g.height; ++iy) {
      const long ry = oy + iy;
      if (ry < 0 || ry >= region_.height) continue;
      uint8_t* row = grey_.ptr<uint8_t>(h_ - 1 - static_cast<int>(ry / factor_));  // +y up
      const uint8_t* v = &grid.value()[static_cast<size_t>(iy) * g.width];
      for (int ix = 0; ix < g.width; ++ix) {
        const long rx = ox + ix;
        if (rx < 0 || rx >= region_.width || v[ix] == 0) continue;
        uint8_t& px = row[rx / factor_];
        px = std::max(px, v[ix]);
      }
    }
  }

  void Write(const std::string& path, const std::vector<TrajectoryOverlay>& overlays) const {
    cv::Mat img;
    cv::cvtColor(255 - grey_, img, cv::COLOR_GRAY2BGR);
    const double px_per_m = 1.0 / (region_.resolution * factor_);
    for (const TrajectoryOverlay& o : overlays) {
      if (o.trajectory == nullptr || o.trajectory->empty()) continue;
      std::vector<cv::Point> pts;
      for (const StampedPose& p : *o.trajectory) {
        const Eigen::Vector3d t = p.T.translation();
        pts.emplace_back(static_cast<int>(std::lround((t.x() - region_.origin_x) * px_per_m)),
                         static_cast<int>(std::lround(h_ - (t.y() - region_.origin_y) * px_per_m)));
      }
      cv::polylines(img, pts, false, cv::Scalar(o.b, o.g, o.r), std::max(1, o.thickness),
                    cv::LINE_8);
    }
    bool ok = false;
    try {
      ok = cv::imwrite(path, img);
    } catch (const cv::Exception& e) {
      throw Error(ErrorCode::kIo, "cannot write " + path + ": " + e.what());
    }
    if (!ok) throw Error(ErrorCode::kIo, "cannot write " + path);
  }

 private:
  GridGeometry region_;
  int factor_ = 1, w_ = 0, h_ = 0;
  cv::Mat grey_;
};

}  // namespace

void WriteGridPng(const Grid& grid, const std::string& path,
                  const std::vector<TrajectoryOverlay>& overlays, const RenderOptions& options) {
  Canvas canvas(grid.geometry(), options.max_pixels);
  canvas.Add(grid);
  canvas.Write(path, overlays);
}

MapRenderStats WriteMapPng(const MapStore& store, const GridGeometry& region,
                           const std::string& path, const std::vector<TrajectoryOverlay>& overlays,
                           const RenderOptions& options) {
  MapRenderStats stats;
  Canvas canvas(region, options.max_pixels);
  const TiledMap lattice(store.georef(), store.options());
  const double x1 = region.origin_x + region.width * region.resolution;
  const double y1 = region.origin_y + region.height * region.resolution;
  for (const TileKey& key : lattice.TilesOverlapping(region.origin_x, region.origin_y, x1, y1)) {
    if (!store.Contains(key)) continue;
    try {
      canvas.Add(store.LoadTile(key));  // one tile in memory at a time
      ++stats.tiles_drawn;
    } catch (const Error& e) {
      ++stats.tiles_failed;
      stats.failures.push_back(e.what());
    }
  }
  canvas.Write(path, overlays);
  return stats;
}

}  // namespace gridloc
