// PNG rendering of grids with OpenCV.
#include "gridloc/render.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "gridloc/error.hpp"

namespace gridloc {

void WriteGridPng(const Grid& grid, const std::string& path) {
  const GridGeometry& g = grid.geometry();
  cv::Mat img(g.height, g.width, CV_8UC1);
  for (int iy = 0; iy < g.height; ++iy) {
    uint8_t* row = img.ptr<uint8_t>(g.height - 1 - iy);  // +y up
    for (int ix = 0; ix < g.width; ++ix)
      row[ix] = static_cast<uint8_t>(255 - grid.value()[static_cast<size_t>(iy) * g.width + ix]);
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
