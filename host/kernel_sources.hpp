// The OpenCL kernel sources embedded at build time by cmake/embed_kernels.cmake.
#pragma once

#include <string>
#include <vector>

namespace gridloc::ocl {

struct KernelSource {
  const char* name;    // file name without .cl, e.g. "weight_points"
  const char* source;  // text with kernels/common includes inlined
  const char* sha256;  // of `source`
};

const std::vector<KernelSource>& EmbeddedKernelSources();

}  // namespace gridloc::ocl
