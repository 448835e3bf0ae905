// Backend choice: names and parsing (auto | opencl | cpu).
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

}  // namespace gridloc
