// gridloc::Error.
#include "gridloc/error.hpp"

namespace gridloc {

const char* ErrorCodeName(ErrorCode code) {
  switch (code) {
    case ErrorCode::kInvalidArgument:
      return "invalid argument";
    case ErrorCode::kInvalidInput:
      return "invalid input";
    case ErrorCode::kIo:
      return "I/O error";
    case ErrorCode::kOpenCl:
      return "OpenCL error";
    case ErrorCode::kUnavailable:
      return "unavailable";
  }
  return "error";
}

Error::Error(ErrorCode code, const std::string& message, int opencl_status, std::string build_log)
    : std::runtime_error(message),
      code_(code),
      opencl_status_(opencl_status),
      build_log_(std::move(build_log)) {}

}  // namespace gridloc
