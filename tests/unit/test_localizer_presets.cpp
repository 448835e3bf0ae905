// LocalizerOptions per dataset kind: CARMEN 2D laser logs get the lower acceptance threshold,
// every other kind the defaults unchanged.
#include <gtest/gtest.h>

#include <string>

#include "gridloc/error.hpp"
#include "gridloc/localizer_presets.hpp"

namespace gridloc {
namespace {

// A dataset that is only a kind.
class KindDataset : public Dataset {
 public:
  explicit KindDataset(std::string kind) : kind_(std::move(kind)) {}
  std::string kind() const override { return kind_; }
  const std::string& path() const override { return kind_; }
  int size() const override { return 0; }
  double stamp(int) const override { return 0.0; }
  Scan ReadScan(int) const override { throw Error(ErrorCode::kIo, "no scans"); }
  bool has_poses() const override { return false; }
  Eigen::Isometry3d T_map_sensor(int) const override {
    throw Error(ErrorCode::kInvalidInput, "no poses");
  }
  WeightingOptions DefaultWeighting() const override { return {}; }

 private:
  std::string kind_;
};

TEST(LocalizerPresets, OnlyCarmenLogsDiffer) {
  const LocalizerOptions defaults;
  for (const char* kind : {"sim", "kitti"}) {
    const LocalizerOptions o = LocalizerOptionsFor(KindDataset(kind));
    EXPECT_EQ(o.min_measurement, defaults.min_measurement) << kind;
    EXPECT_EQ(o.sensor_range_m, defaults.sensor_range_m) << kind;
    EXPECT_EQ(o.lost_after, defaults.lost_after) << kind;
    EXPECT_EQ(o.max_peak_ratio, defaults.max_peak_ratio) << kind;
  }
  const LocalizerOptions carmen = LocalizerOptionsFor(KindDataset("carmen"));
  EXPECT_EQ(carmen.min_measurement, kPlanarLaserMinMeasurement);
  EXPECT_LT(carmen.min_measurement, defaults.min_measurement);
  EXPECT_EQ(carmen.sensor_range_m, defaults.sensor_range_m);
  EXPECT_EQ(carmen.lost_after, defaults.lost_after);
  EXPECT_EQ(carmen.max_linear_window_m, defaults.max_linear_window_m);
}

}  // namespace
}  // namespace gridloc
