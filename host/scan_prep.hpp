// Host work around the weighting kernels, shared by both backends: validation, beam (row)
// assignment, the kernel parameter block, and compaction of the dense per-cell output.
#pragma once

#include "gridloc/weighting.hpp"
#include "host/backend.hpp"

namespace gridloc::internal {

// Validates the scan and options and builds the kernel inputs. Throws Error on invalid input.
PreparedScan PrepareScan(const Scan& scan, const WeightingOptions& options);

// Range-image row of each point from the chosen ring source (-1 where none); `used` receives the
// method actually applied. Rows are ranks of ascending elevation.
std::vector<int32_t> AssignRows(const Scan& scan, const WeightingOptions& options,
                                RingSource* used);

// Rings of a scan stored ring by ring (KITTI): a new ring starts where the azimuth passes from
// below zero to zero or above by a small step, after the ring has crossed the rear (+-pi).
// Returns the ring of each point in storage order and the number of rings.
std::vector<int32_t> RingsFromAzimuthWrap(const Scan& scan, int* num_rings);

// The weighted points (w > 0) in cell order, with the statistics completed.
WeightedCloud CompactWeights(const PreparedScan& in, const DenseWeights& dense);

}  // namespace gridloc::internal
