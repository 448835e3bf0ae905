// gridloc::FramePipeline: the host scheduler's frame pipeline. Scan k + 1 is read and weighted
// on a worker thread, with its own Engine (its own OpenCL queue on the same device, or its own
// CPU twins), while the Localizer matches scan k; the Localizer builds the next submap ahead of
// both, on its worker or a slice per frame (LocalizerOptions::background_submaps). Results come
// out in frame order, identical to Localizer::Process on each scan in turn.
#pragma once

#include <future>
#include <memory>
#include <string>

#include "gridloc/dataset.hpp"
#include "gridloc/engine.hpp"
#include "gridloc/localizer.hpp"

namespace gridloc {

// Whether a run reads and weighs scan k + 1 on a FramePipeline while scan k is matched.
enum class FramePipelineChoice {
  kAuto,  // kOn for fmt and fused, and for ml on more than 2 hardware threads; else kOff
  kOn,
  kOff,
};
// "on" | "off" | "auto"; throws Error(kInvalidArgument) for anything else.
FramePipelineChoice ParseFramePipelineChoice(const std::string& name);
// The choice with kAuto resolved for `method` on `hardware_threads` (0: unknown, taken as 1).
// The pipeline buys throughput where the frame has serial host work for the weighting's worker
// to fill, and costs latency where the match's kernels already use every core: the worker's
// weighting then runs on one thread beside them. On the large simulated run (2-core Xeon VM, CPU
// twins, 2026-12-21, alternated pairs): fmt, frames 0:1500, 33.9-37.3 frames/s with it against
// 30.5-32.3 without, at the same latency (median 29.3-32.5 against 28.8-30.0 ms); ml, the whole
// run, 168.6-180.3 against 143.4-162.4 frames/s, but a latency median of 8.1-8.7 against
// 5.4-5.6 ms and a p99 of 18.3-19.2 against 13.0-13.4 ms. A vehicle's 10 Hz LiDAR needs the
// latency, not frames beyond its rate, so ml on 2 hardware threads runs without it. With more
// cores the worker has one of its own.
bool UsesFramePipeline(FramePipelineChoice choice, LocalizerMethod method,
                       unsigned hardware_threads);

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
