// gridloc::Error: the one exception type the library throws (code, message, and for OpenCL
// failures the status and the program build log).
#pragma once

#include <stdexcept>
#include <string>

namespace gridloc {

enum class ErrorCode {
  kInvalidArgument,  // bad options or input values (NaN points, wrong sizes, ...)
  kInvalidInput,     // an input that cannot be processed (empty scan, unknown beams, ...)
  kIo,               // a file that is missing, truncated or malformed
  kOpenCl,           // an OpenCL call failed; opencl_status() holds the status
  kUnavailable,      // a requested backend or device does not exist
};

const char* ErrorCodeName(ErrorCode code);

class Error : public std::runtime_error {
 public:
  Error(ErrorCode code, const std::string& message, int opencl_status = 0,
        std::string build_log = {});

  ErrorCode code() const { return code_; }
  // The OpenCL status (CL_*) for kOpenCl errors, else 0.
  int opencl_status() const { return opencl_status_; }
  // The compiler output when building an OpenCL program failed, else empty.
  const std::string& build_log() const { return build_log_; }

 private:
  ErrorCode code_;
  int opencl_status_;
  std::string build_log_;
};

}  // namespace gridloc
