// gridloc::FramePipeline: the host scheduler's frame pipeline. Scan k + 1 is read and weighted
// on a worker thread, with its own Engine (its own OpenCL queue on the same device, or its own
// CPU twins), while the Localizer matches scan k; the Localizer's background worker builds the
// submap ahead of both (LocalizerOptions::background_submaps). Results come out in frame order,
// identical to Localizer::Process on each scan in turn.
#pragma once

#include <future>
#include <memory>

#include "gridloc/dataset.hpp"
#include "gridloc/engine.hpp"
#include "gridloc/localizer.hpp"

namespace gridloc {

class FramePipeline {
 public:
  // Scans first <= k < last of `dataset` (stamped dataset.stamp(k)) through `localizer`; the
  // weighting stage gets an Engine made with `weighting_engine`. The dataset and the localizer
  // must outlive the pipeline. Throws Error(kInvalidArgument) for an empty or invalid range.
  FramePipeline(const Dataset& dataset, Localizer& localizer, const EngineOptions& weighting_engine,
                int first, int last);
  ~FramePipeline();  // waits for the scan in flight
  FramePipeline(const FramePipeline&) = delete;
  FramePipeline& operator=(const FramePipeline&) = delete;

  // The next frame's result in *r; r->total_ms is the localizer's time plus the weighting's
  // (r->weight_ms, which ran ahead, beside the previous frame). False after the last frame.
  // Rethrows, at that frame, what reading or weighting its scan threw; the pipeline then stops.
  bool Next(FrameResult* r);
  // The frame Next returns next.
  int next_frame() const { return next_; }

 private:
  void Start(int k);

  const Dataset& dataset_;
  Localizer& localizer_;
  Engine engine_;  // the weighting stage's
  int next_, last_;
  std::future<WeightedScan> ahead_;
};

}  // namespace gridloc
