// Backend choice: names and parsing (auto | opencl | cpu); per-kernel time accumulation.
#include "host/backend.hpp"

#include <algorithm>

#include "gridloc/engine.hpp"
#include "gridloc/error.hpp"

namespace gridloc {

BackendChoice ParseBackendChoice(const std::string& name) {
  if (name == "auto" || name.empty()) return BackendChoice::kAuto;
  if (name == "opencl") return BackendChoice::kOpenCl;
  if (name == "cpu") return BackendChoice::kCpu;
  throw Error(ErrorCode::kInvalidArgument, "unknown backend '" + name + "' (auto|opencl|cpu)");
}

const char* BackendChoiceName(BackendChoice choice) {
  switch (choice) {
    case BackendChoice::kAuto:
      return "auto";
    case BackendChoice::kOpenCl:
      return "opencl";
    case BackendChoice::kCpu:
      return "cpu";
  }
  return "?";
}

namespace internal {

void AddKernelTime(std::vector<KernelTime>* totals, const std::string& kernel, int launches,
                   double ms) {
  auto it = std::find_if(totals->begin(), totals->end(),
                         [&](const KernelTime& k) { return k.kernel == kernel; });
  if (it == totals->end()) it = totals->insert(totals->end(), KernelTime{kernel, 0, 0.0});
  it->launches += launches;
  it->ms += ms;
}

}  // namespace internal

}  // namespace gridloc
