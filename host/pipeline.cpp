// gridloc::FramePipeline: the read + weight stage of frame k + 1 on a worker thread beside the
// match of frame k (DESIGN.md "Scheduler").
#include "gridloc/pipeline.hpp"

#include <omp.h>

#include <string>

#include "gridloc/error.hpp"

namespace gridloc {

FramePipelineChoice ParseFramePipelineChoice(const std::string& name) {
  if (name == "auto") return FramePipelineChoice::kAuto;
  if (name == "on") return FramePipelineChoice::kOn;
  if (name == "off") return FramePipelineChoice::kOff;
  throw Error(ErrorCode::kInvalidArgument,
              "unknown frame pipeline choice '" + name + "' (on | off | auto)");
}

bool UsesFramePipeline(FramePipelineChoice choice, LocalizerMethod method,
                       unsigned hardware_threads) {
  if (choice != FramePipelineChoice::kAuto) return choice == FramePipelineChoice::kOn;
  return method != LocalizerMethod::kMl || hardware_threads > 2;
}

FramePipeline::FramePipeline(const Dataset& dataset, Localizer& localizer,
                             const EngineOptions& weighting_engine, int first, int last)
    : dataset_(dataset),
      localizer_(localizer),
      engine_(weighting_engine),
      next_(first),
      last_(last) {
  if (first < 0 || last > dataset.size() || first >= last)
    throw Error(ErrorCode::kInvalidArgument,
                "frame pipeline: frames " + std::to_string(first) + ":" + std::to_string(last) +
                    " outside the dataset's " + std::to_string(dataset.size()) + " scans");
  Start(first);
}

FramePipeline::~FramePipeline() {
  if (ahead_.valid()) ahead_.wait();
}

void FramePipeline::Start(int k) {
  ahead_ = std::async(std::launch::async, [this, k] {
    // One OpenMP thread for the CPU twins here: the match beside it has the others.
    omp_set_num_threads(1);
    Scan scan = dataset_.ReadScan(k);
    scan.stamp = dataset_.stamp(k);
    return WeighScan(engine_, scan, localizer_.weighting());
  });
}

bool FramePipeline::Next(FrameResult* r) {
  if (next_ >= last_ || !ahead_.valid()) return false;
  WeightedScan scan;
  try {
    scan = ahead_.get();
  } catch (...) {
    next_ = last_;  // a failed read or weighting ends the run
    throw;
  }
  if (++next_ < last_) Start(next_);
  *r = localizer_.Process(scan);
  return true;
}

}  // namespace gridloc
