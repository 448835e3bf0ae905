// Wall-clock stage timings of the host algorithms (milliseconds since a steady-clock instant).
#pragma once

#include <chrono>

namespace gridloc::internal {

using Clock = std::chrono::steady_clock;

inline double MsSince(Clock::time_point t) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
}

}  // namespace gridloc::internal
