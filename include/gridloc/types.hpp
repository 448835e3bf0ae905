// Value types shared by the whole API: scans and weighted point clouds.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace gridloc {

// One LiDAR return, metres in the sensor frame (x forward, y left, z up).
struct PointXYZI {
  float x = 0, y = 0, z = 0;
  float intensity = 0;
};

// One sweep of a multi-beam LiDAR (or a 2D scanner as a single beam).
struct Scan {
  double stamp = 0.0;             // seconds
  std::vector<PointXYZI> points;  // in the sensor's native order
  std::vector<uint16_t> ring;     // beam index per point (the sensor's numbering), or empty
};

// A point with a feature weight: (x, y, z) in metres (frame as produced), w > 0.
struct WeightedPoint {
  float x, y, z, w;
};

// How the beam of each point was found (see WeightingOptions::ring_source).
enum class RingSource { kAuto, kRingField, kAzimuthWrap, kElevation };
const char* RingSourceName(RingSource source);

// What point weighting did with a scan. Every input point is accounted for:
// input = invalid + out_of_range + unassigned + collisions + cells_occupied.
struct WeightingStats {
  int64_t input_points = 0;
  int64_t invalid_points = 0;     // non-finite coordinates (only when skipping them is allowed)
  int64_t out_of_range = 0;       // closer than min_range or beyond max_range
  int64_t unassigned = 0;         // no beam could be assigned
  int64_t collisions = 0;         // lost their range-image cell to a nearer point
  int64_t cells_occupied = 0;     // range-image cells holding a point
  int64_t ring_features = 0;      // Guo ring-compression features
  int64_t vertical_features = 0;  // Rohde vertical-surface points
  int64_t weighted_points = 0;    // points with w > 0 (union of both)
  RingSource ring_source = RingSource::kAuto;  // the method actually used
  int rows = 0;                                // range-image rows (beams)
  int azimuth_bins = 0;
};

// The weighted points of one scan, in the scan's sensor frame, ordered by range-image cell
// (row by ascending elevation, then azimuth from -pi).
struct WeightedCloud {
  double stamp = 0.0;
  std::vector<WeightedPoint> points;
  WeightingStats stats;
  double TotalWeight() const;
};

// One kernel's launches and time over a frame (or since the last Engine::TakeKernelTimes):
// device time from the OpenCL queue's profiling events, or the wall time of the CPU twin.
struct KernelTime {
  std::string kernel;  // "gl_weight_points", ..., "vkfft"
  int launches = 0;
  double ms = 0.0;
};

}  // namespace gridloc
