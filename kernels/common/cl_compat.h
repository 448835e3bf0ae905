/* Lets kernels/common headers compile both as OpenCL C and as C++ (the CPU twins include them).
 * Fixed-width types, address-space qualifiers and the few builtins the per-item helpers use. */
#ifndef GRIDLOC_KERNELS_COMMON_CL_COMPAT_H_
#define GRIDLOC_KERNELS_COMMON_CL_COMPAT_H_

#ifdef __OPENCL_VERSION__
typedef ushort gl_ushort;
typedef int gl_int;
typedef uint gl_uint;
typedef long gl_long;
typedef ulong gl_ulong;
#define GL_GLOBAL __global
#define GL_CONSTANT __constant
#define GL_INLINE inline
#define GL_FLOORF(x) floor(x)
#define GL_SQRTF(x) sqrt(x)
#define GL_FABSF(x) fabs(x)
#define GL_RINTF(x) rint(x)
#else
#include <cmath>
#include <cstdint>
typedef uint16_t gl_ushort;
typedef int32_t gl_int;
typedef uint32_t gl_uint;
typedef int64_t gl_long;
typedef uint64_t gl_ulong;
#define GL_GLOBAL
#define GL_CONSTANT
#define GL_INLINE inline
#define GL_FLOORF(x) std::floor(static_cast<float>(x))
#define GL_SQRTF(x) std::sqrt(static_cast<float>(x))
#define GL_FABSF(x) std::fabs(static_cast<float>(x))
#define GL_RINTF(x) std::rint(static_cast<float>(x))
#endif

#endif /* GRIDLOC_KERNELS_COMMON_CL_COMPAT_H_ */
